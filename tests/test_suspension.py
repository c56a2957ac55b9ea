"""The membrane suspension test from its scenario (issue 6, items 1 and 4): the ten
displacements against the heavy elastica at the paper's parameters (the 100 mm strip
hangs far beyond small deflections) and against Euler-Bernoulli w = q x^2 (6 L^2 - 4 L x
+ x^2) / (24 EI) with stiff bonds.

The strip's bending stiffness (derived in the test, from the bond moments of Eq. 14-15):
a uniform curvature kappa about y turns two particles joined by a bond at angle phi to
x by kappa s cos(phi); its bending part is kappa s cos^2(phi), its twisting part kappa s
cos(phi) sin(phi).  The 2N - 1 diagonal bonds between two rows (phi = +-30 deg; the bonds
along a row see nothing) store (1/2) kappa^2 s^2 (9/16 k_b + 3/16 k_t) each over a row
spacing dz, with k_b = k_n bar pi R^4 / 4 and k_t = k_t bar pi R^4 / 2, so
EI = s^2 (2N - 1) (9/16 k_b + 3/16 k_t) / dz.  The transverse shear compliance from
k_t bar A is 4e-5 of the bending one over 100 mm, and is neglected."""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.integrate import solve_bvp

from dem_core.cli import main
from dem_plugins.boundary.membrane_lattice import flat_lattice, particle_density

ROOT = Path(__file__).resolve().parents[1]
T = 0.0025


def strip_properties(kn_bar, kt_bar, width=0.022, length=0.12):
    """(EI [N m^2], weight per length q [N/m]) of the lattice strip (module docstring)."""
    lat = flat_lattice(length, width, T)
    s, dz, N = lat.spacing_circumferential, lat.spacing_axial, lat.per_ring
    r = T / 2
    kb = kn_bar * math.pi * r**4 / 4
    kt = kt_bar * math.pi * r**4 / 2
    EI = s * s * (2 * N - 1) * (9 / 16 * kb + 3 / 16 * kt) / dz
    m = particle_density(941.0, s, T) * math.pi * T**3 / 6
    return EI, m * N / dz * 9.81


def heavy_elastica(x, L, q, EI, dz):
    """Vertical displacement at arc lengths x of a cantilever of length L hanging under
    its own weight q: EI theta'' = -V(s) cos theta, theta(0) = 0, theta'(L) = 0, with the
    weight where the lattice has it: each row carries its own cell of length dz, so the
    load spans (dz/2, L + dz/2) (the tip row's outer half cell as a point load at L;
    spreading the weight over (0, L) instead makes the tip 2 % = 4 dz / 3L too light)."""
    a = 0.5 * dz

    def fun(s, y):
        shear = q * (L - np.maximum(s, a)) + q * a
        return np.vstack([y[1], -shear / EI * np.cos(y[0]), -np.sin(y[0])])

    def bc(ya, yb):
        return np.array([ya[0], yb[1], ya[2]])

    s = np.linspace(0, L, 800)
    guess = np.zeros((3, s.size))
    guess[0] = 0.5 * s / L
    sol = solve_bvp(fun, bc, s, guess, tol=1e-8, max_nodes=200000)
    assert sol.success
    return sol.sol(x)[2]


def _run(tmp_path, *overrides):
    out = tmp_path / "s"
    args = [str(ROOT / "scenarios" / "suspension.yaml"), "--no-progress", "--out", str(out)]
    for o in overrides:
        args += ["--set", o]
    assert main(args) == 0
    with h5py.File(out / "results.h5") as f:
        r = f["results"]
        assert r["displacement"].attrs["units"] == "m"
        return r["position"][()], r["displacement"][()], float(r["free_length"][()])


DZ = flat_lattice(0.12, 0.022, T).spacing_axial


def test_a_short_strip_follows_the_heavy_elastica(tmp_path):
    """The paper's strip cut to 60 mm (40 mm free, q L^3 / EI ~ 0.7: the bending is
    already beyond the linear theory's few per cent) at the paper's bonds: the ten
    displacements within 2 % of the heavy elastica; the run reports it converged.  Relaxed
    to an unbalanced-force ratio of 1e-6, not the scenario's 1e-10 (72,400 steps instead
    of 142,400): the ten displacements agree with the 1e-10 ones to 1e-6 of their value
    (measured 2026-12-25: +1.37 % at the first point, +0.59 % at the tip, both ways)."""
    x, w, L = _run(tmp_path, "boundaries.0.params.length=0.06", "protocol.params.unbalanced_ratio=1e-6")
    EI, q = strip_properties(3.4e8, 2.4e8, length=0.06)
    assert 0.3 < q * L**3 / EI < 3
    np.testing.assert_allclose(w, heavy_elastica(x, L, q, EI, DZ), rtol=0.02)
    with h5py.File(tmp_path / "s" / "results.h5") as f:
        assert int(f["results/converged"][()]) == 1


def test_a_strip_that_cannot_relax_further_stops_as_stalled_and_says_so(tmp_path, capsys):
    """Asked for an unbalanced-force ratio below round-off, the strip stalls: the test ends
    after stall_steps without progress (not the stage's 3 million steps), converged 0, and
    the message says why and what to do."""
    _run(tmp_path, "boundaries.0.params.length=0.03", "protocol.params.points=5",
         "protocol.params.unbalanced_ratio=1e-30", "protocol.params.stall_steps=5000")
    printed = capsys.readouterr().out
    with h5py.File(tmp_path / "s" / "results.h5") as f:
        assert int(f["results/converged"][()]) == 0
        assert f["stages/steps"][0] < 100_000
        message = f["results/message"][()].decode()
    assert "stalled" in message and "unbalanced_ratio" in message and "stalled" in printed


@pytest.mark.slow
def test_suspension_follows_the_heavy_elastica_at_the_paper_parameters(tmp_path):
    """Measured on the project machine (2 min): deviations +0.5 % at the first point
    falling to +0.1 % at the tip (84 mm down on a 101 mm free length); bar 2 %."""
    x, w, L = _run(tmp_path)
    EI, q = strip_properties(3.4e8, 2.4e8)
    assert q * L**3 / EI > 10  # far beyond small deflections
    np.testing.assert_allclose(w, heavy_elastica(x, L, q, EI, DZ), rtol=0.02)
    eb = -q * x**2 * (6 * L**2 - 4 * L * x + x**2) / (24 * EI)
    assert abs(eb[-1]) > 2.5 * abs(w[-1])  # the linear theory would be far off


@pytest.mark.slow
def test_suspension_with_stiff_bonds_follows_euler_bernoulli(tmp_path):
    """Bonds 100 x stiffer: q L^3 / EI = 0.2, small deflections; the elastica of the same
    load then is Euler-Bernoulli to 1e-3.  Measured (10 min: the stiff strip relaxes
    slowly; stopped at 3e6 steps, unbalanced ratio 6e-10): +0.6 to +0.7 %; bar 2 %."""
    x, w, L = _run(tmp_path, "boundaries.0.params.normal_stiffness=3.4e10",
                   "boundaries.0.params.shear_stiffness=2.4e10")
    EI, q = strip_properties(3.4e10, 2.4e10)
    assert q * L**3 / EI < 0.5
    z = heavy_elastica(x, L, q, EI, DZ)
    # the linear theory with the same load placement (point loads per row)
    a = 0.5 * DZ
    eb = -(q * x**2 * (6 * L**2 - 4 * L * x + x**2) / (24 * EI)
           + (q * a) * x**2 * (3 * L - x) / (6 * EI))
    np.testing.assert_allclose(z, eb, rtol=5e-3)
    np.testing.assert_allclose(w, z, rtol=0.02)
