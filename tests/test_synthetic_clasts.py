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
    # the default suite keeps the lowest Rd; these two go with the longer studies
    pytest.param(dict(EI=0.75, FI=0.6, Rd=0.4, Rg=0.05), 3, 'smooth', marks=pytest.mark.slow),
    pytest.param(dict(EI=0.9, FI=0.75, Rd=0.2, Rg=0.05), 8, 'smooth', marks=pytest.mark.slow),
    # the rougher ones take 10-50 s each (more search rounds): behind -m slow
    pytest.param(dict(EI=0.6, FI=0.5, Rd=0.3, Rg=0.08), 5, 'smooth', marks=pytest.mark.slow),
    pytest.param(dict(EI=0.75, FI=0.6, Rd=0.3, Rg=0.11), 3, 'smooth', marks=pytest.mark.slow),
    pytest.param(dict(EI=0.75, FI=0.6, Rd=0.35, Rg=0.14), 3, 'smooth', marks=pytest.mark.slow),
    pytest.param(dict(EI=0.9, FI=0.75, Rd=0.4, Rg=0.14), 8, 'smooth', marks=pytest.mark.slow),
    # sharp and deep: out of the smooth texture's reach, met by the peaked one (the low-Rd,
    # high-Rg corner of the paper's box, out of reach before the form's final stretch)
    pytest.param(dict(EI=0.75, FI=0.6, Rd=0.2, Rg=0.14), 3, 'peaked', marks=pytest.mark.slow),
    pytest.param(dict(EI=0.9, FI=0.75, Rd=0.25, Rg=0.14), 8, 'peaked', marks=pytest.mark.slow),
    pytest.param(dict(EI=0.6, FI=0.5, Rd=0.4, Rg=0.14), 5, 'peaked', marks=pytest.mark.slow),
    # and where both miss, their blend
    pytest.param(dict(EI=0.75, FI=0.6, Rd=0.2, Rg=0.11), 3, 'blend', marks=pytest.mark.slow),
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


@pytest.mark.slow  # 17 s; the textured targets above cover Rd in the default suite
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


@pytest.mark.slow
def test_unreachable_target_warns_with_the_measured_indices():
    """Rd 0.1 with Rg 0.14 is out of reach (below the paper's range: relief that sharp needs
    harmonics above degree 20, beyond Eq. 6's band; the closest mesh reads ~0.15): it comes
    back with its measured indices and a RuntimeWarning."""
    with pytest.warns(RuntimeWarning, match="synthetic clast"):
        mesh = synthetic_clast(0.75, 0.6, 0.1, 0.14, seed=3, rounds=1, texture_draws=1)
    ind = _measured(mesh)
    assert mesh.metadata["shape_indices"]["Rd"] == pytest.approx(ind["Rd"], abs=1e-9)
    assert mesh.metadata["shape_indices"]["Rg"] == pytest.approx(ind["Rg"], abs=1e-9)


def test_form_polish_stretches_a_clast_onto_its_form_targets():
    """The last step of the form (dem_core.shapes.synthetic._polish_form): stretching a
    textured clast along its measured I and S directions sets EI and FI (Eq. 1-4, as
    `elongation_flatness` measures them) from 0.04-0.05 off to within 1e-3, and keeps the
    mesh closed."""
    import trimesh

    from dem_core.shapes.indices import elongation_flatness
    from dem_core.shapes.synthetic import _polish_form

    clast = synthetic_clast(0.8, 0.6, 0.3, 0.1, seed=4, match="geometry")
    off = trimesh.Trimesh(clast.vertices * [1.0, 0.94, 1.06], clast.faces, process=False)
    before = elongation_flatness(off)
    assert max(abs(before["EI"] - 0.8), abs(before["FI"] - 0.6)) > 0.03
    polished = _polish_form(off, 0.8, 0.6)
    after = elongation_flatness(polished)
    assert after["EI"] == pytest.approx(0.8, abs=1e-3)
    assert after["FI"] == pytest.approx(0.6, abs=1e-3)
    assert polished.is_watertight and polished.volume > 0


def test_texture_draws_are_seeded_and_keep_the_form():
    """Another draw of the texture's coefficients (the generator's retry where every search
    misses) is another surface of the same form, the same on every call."""
    from dem_core.shapes.indices import elongation_flatness
    from dem_core.shapes.synthetic import _build_clast

    kw = dict(EI=0.75, FI=0.6, corner_ratio=0.3, amplitude=0.1, texture_degree=12.0,
              equivalent_diameter=0.04, seed=3, n_cuts=14, cut_depth=0.25, subdivisions=5,
              iterations=8)
    first, second, again = (_build_clast(**kw, texture_draw=d) for d in (0, 1, 1))
    assert np.array_equal(second.vertices, again.vertices)
    assert np.abs(second.vertices - first.vertices).max() > 1e-3 * 0.04
    for mesh in (first, second):
        form = elongation_flatness(mesh)
        assert form["EI"] == pytest.approx(0.75, abs=2e-3)
        assert form["FI"] == pytest.approx(0.6, abs=2e-3)


@pytest.mark.slow
def test_another_texture_draw_meets_what_the_first_misses():
    """EI 0.75, FI 0.6, Rd 0.3, Rg 0.14 (seed 3): every search misses on the first draw of
    the texture's coefficients (the smooth texture's slope cap holds Rg at ~0.12 where Rd is
    0.3, the peaked and blended ones jump across 0.3), the smooth search on the second draw
    meets it (~110 s)."""
    mesh = synthetic_clast(0.75, 0.6, 0.3, 0.14, seed=3)
    ind = _measured(mesh)
    assert ind["Rd"] == pytest.approx(0.3, abs=0.03)
    assert ind["Rg"] == pytest.approx(0.14, abs=0.01)
    assert ind["EI"] == pytest.approx(0.75, abs=0.01)
    assert ind["FI"] == pytest.approx(0.6, abs=0.01)
    assert mesh.metadata["synthetic"]["texture_draw"] == 1
