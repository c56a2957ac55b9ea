"""Synthetic crushed-rock meshes whose shape statistics are set (issue 4, item 6): the
measured EI, FI, Rg and Rd hit their targets in the paper's ranges (Rd within 0.03, the
others within 0.01), measured independently with the same functions as `demrun shapes`;
outside the reachable region (dem_core.shapes.synthetic) the generator says so."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dem_core.shapes.indices import shape_indices
from dem_core.shapes.synthetic import PAPER_RANGES, synthetic_clast


@pytest.mark.parametrize("target", [
    dict(EI=0.7, FI=0.55, Rd=0.3, Rg=0.08),
    dict(EI=0.9, FI=0.75, Rd=0.25, Rg=0.06),
    dict(EI=0.6, FI=0.5, Rd=0.35, Rg=0.12),
])
def test_measured_indices_hit_the_targets(target):
    mesh = synthetic_clast(**target, equivalent_diameter=0.04, seed=3)
    assert mesh.is_watertight and mesh.volume > 0
    d_eq = (6 * mesh.volume / np.pi) ** (1 / 3)
    assert d_eq == pytest.approx(0.04, rel=1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ind = shape_indices(mesh)  # measured independently of the generator's own record
    assert ind["EI"] == pytest.approx(target["EI"], abs=0.01)
    assert ind["FI"] == pytest.approx(target["FI"], abs=0.01)
    assert ind["Rg"] == pytest.approx(target["Rg"], abs=0.01)
    assert mesh.metadata["shape_indices"]["Rg"] == pytest.approx(ind["Rg"], abs=1e-9)


def test_measured_roundness_rises_with_the_corner_radius_on_smooth_clasts():
    rd = []
    for target in (0.1, 0.2, 0.3):
        m = synthetic_clast(0.75, 0.6, target, 0.0, seed=5, match="geometry")
        rd.append(shape_indices(m)["Rd"])
    assert rd[0] < rd[1] < rd[2]
    assert all(0.0 < v < 1.0 for v in rd)


def test_seeded_and_validated():
    a = synthetic_clast(0.8, 0.6, 0.3, 0.07, seed=9, match="geometry")
    b = synthetic_clast(0.8, 0.6, 0.3, 0.07, seed=9, match="geometry")
    assert np.array_equal(a.vertices, b.vertices)
    c = synthetic_clast(0.8, 0.6, 0.3, 0.07, seed=10, match="geometry")
    assert not np.array_equal(a.vertices, c.vertices)
    with pytest.raises(ValueError, match="FI"):
        synthetic_clast(0.6, 0.8, 0.3, 0.07)
    with pytest.raises(ValueError, match="Rd"):
        synthetic_clast(0.8, 0.6, 1.5, 0.07)
    assert PAPER_RANGES["Rg"] == (0.05, 0.14)


def _measured(mesh) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return shape_indices(mesh)


@pytest.mark.parametrize("target, seed, shape", [
    (dict(EI=0.75, FI=0.6, Rd=0.25, Rg=0.05), 3, 'smooth'),
    (dict(EI=0.75, FI=0.6, Rd=0.4, Rg=0.05), 3, 'smooth'),
    (dict(EI=0.9, FI=0.75, Rd=0.2, Rg=0.05), 8, 'smooth'),
    (dict(EI=0.6, FI=0.5, Rd=0.3, Rg=0.08), 5, 'smooth'),
    (dict(EI=0.75, FI=0.6, Rd=0.3, Rg=0.11), 3, 'smooth'),
    (dict(EI=0.75, FI=0.6, Rd=0.35, Rg=0.14), 3, 'smooth'),
    (dict(EI=0.9, FI=0.75, Rd=0.4, Rg=0.14), 8, 'smooth'),
    # sharp and deep: out of the smooth texture's reach, met by the peaked one
    (dict(EI=0.6, FI=0.5, Rd=0.2, Rg=0.11), 5, 'peaked'),
    (dict(EI=0.9, FI=0.75, Rd=0.3, Rg=0.14), 8, 'peaked'),
    # and where both miss, their blend
    (dict(EI=0.6, FI=0.5, Rd=0.4, Rg=0.14), 5, 'blend'),
])
def test_measured_roundness_hits_the_target_on_textured_clasts(target, seed, shape):
    """Pairs across the paper's ranges (Rd 0.2-0.4, Rg 0.05-0.14) inside the reachable
    region of dem_core.shapes.synthetic, texture on: the measured Rd within 0.03 and EI,
    FI, Rg within 0.01, without a warning."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mesh = synthetic_clast(**target, equivalent_diameter=0.04, seed=seed)
    assert not [w for w in caught if "synthetic clast" in str(w.message)]
    assert mesh.is_watertight and mesh.volume > 0
    ind = _measured(mesh)
    assert ind["Rd"] == pytest.approx(target["Rd"], abs=0.03)
    assert ind["Rg"] == pytest.approx(target["Rg"], abs=0.01)
    assert ind["EI"] == pytest.approx(target["EI"], abs=0.01)
    assert ind["FI"] == pytest.approx(target["FI"], abs=0.01)
    assert mesh.metadata["shape_indices"]["Rd"] == pytest.approx(ind["Rd"], abs=1e-9)
    assert mesh.metadata["synthetic"]["texture_amplitude"] > 0
    assert mesh.metadata["synthetic"]["texture_shape"] == shape


def test_measured_roundness_is_set_by_the_target_not_by_the_texture():
    """Same form, seed and Rg: the measured Rd follows the requested one (the former
    generator gave 0.34-0.39 for any input at this Rg), through the texture's centre
    degree (finer relief for the sharper clast)."""
    low = synthetic_clast(0.75, 0.6, 0.25, 0.08, seed=3)
    high = synthetic_clast(0.75, 0.6, 0.4, 0.08, seed=3)
    rd_low, rd_high = _measured(low)["Rd"], _measured(high)["Rd"]
    assert rd_low == pytest.approx(0.25, abs=0.03)
    assert rd_high == pytest.approx(0.4, abs=0.03)
    assert low.metadata["synthetic"]["texture_degree"] > high.metadata["synthetic"]["texture_degree"]


def test_untextured_clast_matches_rd_by_its_corner_radius():
    """Rg = 0: the corner radius is the knob instead (corners rounded to exactly Rd R_insc
    read rounder through the curvature window, so it must be corrected too)."""
    mesh = synthetic_clast(0.75, 0.6, 0.3, 0.0, seed=5)
    assert _measured(mesh)["Rd"] == pytest.approx(0.3, abs=0.03)
    assert mesh.metadata["synthetic"]["texture_amplitude"] == 0.0


def test_matching_is_seeded():
    a = synthetic_clast(0.75, 0.6, 0.4, 0.05, seed=3)
    b = synthetic_clast(0.75, 0.6, 0.4, 0.05, seed=3)
    assert np.array_equal(a.vertices, b.vertices)
    assert a.metadata == b.metadata


def test_unreachable_target_warns_with_the_measured_indices():
    """Rd 0.25 with Rg 0.14 is out of reach of the three textures (the smooth one's slope
    cap, the peaked one reads ~0.2 or ~0.3 there, the blend misses the form): the closest
    mesh comes back with its measured indices and a RuntimeWarning."""
    with pytest.warns(RuntimeWarning, match="synthetic clast"):
        mesh = synthetic_clast(0.75, 0.6, 0.25, 0.14, seed=3, rounds=1)
    ind = _measured(mesh)
    assert mesh.metadata["shape_indices"]["Rd"] == pytest.approx(ind["Rd"], abs=1e-9)
    assert mesh.metadata["shape_indices"]["Rg"] == pytest.approx(ind["Rg"], abs=1e-9)
