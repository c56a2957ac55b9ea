"""Gradations (the paper's AREMA No. 3) and placement of clumps without overlap in a
container (issue 4, items 6-7)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from dem_core.shapes.gradation import Gradation, arema_no3, sample_sizes, sieve_curve
from dem_core.shapes.placement import place_clumps


def test_arema_no3_is_the_band_midpoints_with_a_50_mm_top_size():
    g = arema_no3()
    assert g.sizes[-1] == pytest.approx(0.05)
    assert g.passing_at(0.0254) == pytest.approx(0.075)  # 1": band 0-15 %
    assert g.passing_at(0.0381) == pytest.approx(0.525)  # 1 1/2": band 35-70 %
    assert g.passing_at(0.0127) == pytest.approx(0.025)  # 1/2": band 0-5 %
    assert arema_no3(0.025).sizes[-1] == pytest.approx(0.025)  # scaled gradations


@pytest.mark.parametrize("volume", [0.002, 0.02])
def test_sampled_sizes_follow_the_sieve_curve(volume):
    """A sample's mass passing each sieve is within 1 % (absolute) of the curve, and its
    volume overshoots the target by less than one largest clast."""
    g = arema_no3()
    d = sample_sizes(g, volume, seed=3)
    assert np.all(np.diff(d) <= 0)  # largest first
    assert d.min() >= g.sizes[0] and d.max() <= g.sizes[-1]
    v = np.pi * d**3 / 6
    assert volume <= v.sum() < volume + np.pi * g.sizes[-1] ** 3 / 6
    assert np.max(np.abs(sieve_curve(d, g) - np.asarray(g.passing))) < 0.01


@pytest.mark.parametrize("sizes, passing, words", [
    ((10.0, 50.0), (0.0, 1.0), "millimetres"),
    ((0.01, 0.05), (0.0, 100.0), "fractions"),
    ((0.05, 0.01), (0.0, 1.0), "increasing"),
])
def test_bad_gradations_say_what_to_fix(sizes, passing, words):
    with pytest.raises(ValueError, match=words):
        Gradation(sizes, passing)


def _template(n=12, seed=0, d_eq=0.03):
    """A stand-in template: overlapping pebbles inside a sphere of d_eq (only the fields
    placement reads)."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p *= (0.25 * d_eq * rng.uniform(0.2, 1.0, n) / np.linalg.norm(p, axis=1))[:, None]
    r = 0.5 * d_eq - np.linalg.norm(p, axis=1)
    return SimpleNamespace(position=p, radius=r, n_pebbles=n, equivalent_diameter=d_eq)



def _pebbles(templates, pl):
    out_x, out_r, owner = [], [], []
    for k, (t, s, x, q) in enumerate(zip(pl.template, pl.scale, pl.position, pl.orientation)):
        w, a, b, c = q
        R = np.array([[1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b)],
                      [2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a)],
                      [2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b)]])
        tm = templates[t]
        out_x.append(x + (tm.position * s) @ R.T)
        out_r.append(tm.radius * s)
        owner.append(np.full(tm.n_pebbles, k))
    return np.concatenate(out_x), np.concatenate(out_r), np.concatenate(owner)


@pytest.mark.parametrize("container", [
    {"shape": "box", "box_min": (0.0, 0.0, 0.0), "box_max": (0.2, 0.15, 0.25)},
    {"shape": "cylinder", "center": (0.01, -0.02), "radius": 0.1, "z_min": 0.0, "z_max": 0.2},
])
def test_placed_clumps_do_not_overlap_and_stay_inside(container):
    templates = [_template(12, 0), _template(20, 1, 0.025)]
    g = arema_no3(0.04)
    sizes = sample_sizes(g, 0.0015, seed=1)
    pl = place_clumps(templates, sizes, container, seed=4)
    assert pl.n_placed == len(sizes)
    x, r, owner = _pebbles(templates, pl)
    tree = cKDTree(x)
    pairs = np.array(sorted(tree.query_pairs(2 * r.max())))
    a, b = pairs[:, 0], pairs[:, 1]
    other = owner[a] != owner[b]
    gap = np.linalg.norm(x[a] - x[b], axis=1) - r[a] - r[b]
    assert np.all(gap[other] >= 0.0)  # no pebble of one clump overlaps another clump's
    assert np.any(gap[~other] < 0.0)  # (pebbles of one clump do overlap, as templates do)
    if container["shape"] == "box":
        assert np.all(x - r[:, None] >= np.asarray(container["box_min"]))
        assert np.all(x + r[:, None] <= np.asarray(container["box_max"]))
    else:
        rho = np.linalg.norm(x[:, :2] - np.asarray(container["center"]), axis=1)
        assert np.all(rho + r <= container["radius"])
        assert np.all(x[:, 2] - r >= container["z_min"]) and np.all(x[:, 2] + r <= container["z_max"])
    # seeded: the same placement again
    again = place_clumps(templates, sizes, container, seed=4)
    assert np.array_equal(again.position, pl.position)
    # the scale makes each clump the size asked for
    d_eq = np.array([templates[t].equivalent_diameter for t in pl.template])
    assert np.allclose(pl.scale * d_eq, sizes)


def test_placement_that_cannot_fit_stops_and_says_how_many():
    t = _template()
    pl = place_clumps([t], np.full(50, 0.03), {"shape": "box", "box_min": (0, 0, 0),
                                              "box_max": (0.06, 0.06, 0.06)}, attempts=200)
    assert 0 < pl.n_placed < 50 and pl.requested == 50
