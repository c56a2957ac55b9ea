"""The membrane tensile test from its scenario (issue 6, item 1, `tensile`; item 4: the
modulus against the lattice theory of the membrane issue)."""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from dem_core.cli import main
from dem_plugins.boundary.membrane_lattice import flat_lattice, lattice_modulus

ROOT = Path(__file__).resolve().parents[1]


def test_tensile_modulus_matches_the_lattice_theory(tmp_path, capsys):
    out = tmp_path / "t"
    assert main([str(ROOT / "scenarios" / "tensile.yaml"), "--no-progress", "--out", str(out),
                 "--set", "protocol.params.increments=2"]) == 0
    assert "youngs_modulus" in capsys.readouterr().out
    with h5py.File(out / "results.h5") as f:
        r = f["results"]
        assert r["youngs_modulus"].attrs["units"] == "Pa"
        E = float(r["youngs_modulus"][()])
        strain, stress = r["strain"][()], r["stress"][()]
        assert r["converged"][()] == 1
    # theory: E_2D of the lattice (shear springs included) over the thickness, times the
    # lattice's effective width (N - 1/2) s over the nominal 22 mm (the half-shifted rows
    # leave half a spacing empty at one edge; see test_membrane_lattice)
    t, w = 0.0025, 0.022
    lat = flat_lattice(0.075, w, t)
    e2d, _ = lattice_modulus(3.4e8, 2.4e8, t / 2)
    N, s = lat.per_ring, lat.spacing_circumferential
    expect = e2d / t * (N - 0.5) * s / w
    assert E == pytest.approx(expect, rel=0.01)
    np.testing.assert_allclose(strain, [5e-4, 1e-3], rtol=1e-6)  # the increments applied
    np.testing.assert_allclose(stress / strain, E, rtol=5e-3)  # linear


def test_a_coarser_strip_for_the_same_sheet_keeps_its_tension_per_strain(tmp_path, capsys):
    """Particles twice as thick (5 mm) standing for the 2.5 mm sheet (sheet_thickness):
    the bonds scaled by (2.5/5)^2, the strip's modulus over the sheet's cross-section is
    the fine sheet's E_2D / 2.5 mm within 1 % (the lattice's own effective width taken as
    in the test above); without sheet_thickness the same particles make a sheet 4x as
    stiff in tension."""
    t, sheet, w = 0.005, 0.0025, 0.022
    e2d, _ = lattice_modulus(3.4e8, 2.4e8, sheet / 2)
    lat = flat_lattice(0.075, w, t)
    width = (lat.per_ring - 0.5) * lat.spacing_circumferential
    got = {}
    for name, extra in (("sheet", ["--set", f"boundaries.0.params.sheet_thickness={sheet}"]),
                        ("plain", [])):
        out = tmp_path / name
        assert main([str(ROOT / "scenarios" / "tensile.yaml"), "--no-progress", "--out", str(out),
                     "--set", "protocol.params.increments=2",
                     "--set", f"boundaries.0.params.thickness={t}"] + extra) == 0
        with h5py.File(out / "results.h5") as f:
            assert f["results/converged"][()] == 1
            got[name] = float(f["results/youngs_modulus"][()])
    assert got["sheet"] == pytest.approx(e2d / sheet * width / w, rel=0.01)
    # plain: the 5 mm particles' own bonds over their own 5 mm: E_2D x 4 / 2 = 2x the modulus
    assert got["plain"] * t == pytest.approx(4.0 * got["sheet"] * sheet, rel=0.01)
