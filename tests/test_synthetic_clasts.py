"""Synthetic crushed-rock meshes whose shape statistics are set (issue 4, item 6): the
measured EI, FI and Rg hit their targets in the paper's ranges; Rd is the geometric
corner radius over the inscribed radius (its measured value on textured surfaces is
texture-dominated: see dem_core.shapes.synthetic)."""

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
