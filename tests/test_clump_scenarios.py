"""Clumps from template files in scenarios (issue 4, items 5 and 7): mass properties from
the clast mesh, placement without overlap to a target solid volume along a gradation,
the body frame of the core matching the template's, and a real stone at rest on a plate."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from scipy.spatial import cKDTree

from dem_core.cli import main
from dem_core.scenario import ScenarioError, check_file
from dem_core.scenario.run import build, run_stages
from dem_core.shapes.clump import bubble_pack, save_template
from dem_core.shapes.gradation import arema_no3, sieve_curve

ROOT = Path(__file__).resolve().parents[1]
STONE = ROOT / "scenarios" / "templates" / "low_res_AAA.clump.h5"
BOX = (0.04, 0.03, 0.02)  # [m]
RHO = 2710.0


@pytest.fixture(scope="module")
def box_template(tmp_path_factory):
    path = tmp_path_factory.mktemp("tpl") / "box.clump.h5"
    t = bubble_pack(trimesh.creation.box(extents=BOX), distance=100, ratio=0.3)
    save_template(t, path)
    return path, t


def _scene(template_path: Path, **clumps) -> dict:
    spec = {"kind": "clumps", "group": "clasts", "templates": [str(template_path)],
            "density": RHO, "seed": 2,
            "container": {"shape": "cylinder", "center": [0.0, 0.0], "radius": 0.08,
                          "z_min": 0.0, "z_max": 0.2}}
    spec.update(clumps)
    return {"name": "clumps", "groups": ["clasts", "steel"], "gravity": [0, 0, -9.81],
            "particles": [spec],
            "boundaries": [{"type": "rigid_wall", "params": {"shape": "plane", "point": [0, 0, 0],
                                                            "normal": [0, 0, 1], "group": "steel"}}],
            "contacts": [{"type": "linear_elastic", "params": {
                "effective_modulus": 1e8, "stiffness_ratio": 1.167, "friction_coefficient": 0.5}}],
            "stages": [{"name": "s", "steps": 10}]}


def _build(tmp_path, d):
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    sc, params = check_file(f)
    return build(sc, params, str(f))


def test_mass_and_inertia_come_from_the_clast_volume(box_template, tmp_path):
    path, t = box_template
    run = _build(tmp_path, _scene(path, count=12))
    st = run.sim.state
    a, b, c = sorted(BOX, reverse=True)
    m = RHO * a * b * c
    np.testing.assert_allclose(st.body_mass, m, rtol=1e-9)
    # the pebbles' union is not the clast: its mass would differ
    assert abs(t.union_volume - a * b * c) > 0.01 * a * b * c
    # principal moments of the box (ascending): m (b^2+c^2)/12 <= m (a^2+c^2)/12 <= m (a^2+b^2)/12
    expect = m / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    np.testing.assert_allclose(st.body_inertia, np.tile(expect, (12, 1)), rtol=1e-9)


def test_pebbles_sit_where_the_template_puts_them(box_template, tmp_path):
    path, t = box_template
    run = _build(tmp_path, _scene(path, count=8))
    st = run.sim.state
    for k in range(st.n_bodies):
        w, x, y, z = st.body_orientation[k]
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        sl = slice(st.body_start[k], st.body_start[k + 1])
        np.testing.assert_allclose(st.position[sl], st.body_position[k] + t.position @ R.T,
                                   atol=1e-12)
        np.testing.assert_allclose(st.radius[sl], t.radius, rtol=1e-12)


def test_gradation_fill_reaches_the_solid_volume_without_overlap(tmp_path):
    target = 1.0e-3  # [m^3] of clast
    run = _build(tmp_path, _scene(STONE, gradation="arema_no3", solid_volume=target))
    st = run.sim.state
    vol = st.body_mass / RHO  # clast volumes
    d = (6 * vol / math.pi) ** (1 / 3)
    g = arema_no3()
    assert target <= vol.sum() < target + math.pi * g.sizes[-1] ** 3 / 6
    assert np.max(np.abs(sieve_curve(d, g) - np.asarray(g.passing))) < 0.05
    # no two pebbles of different clumps overlap; every pebble inside the container
    x, r, body = st.position, st.radius, st.body
    pairs = np.array(sorted(cKDTree(x).query_pairs(2 * r.max())))
    i, j = pairs[:, 0], pairs[:, 1]
    gap = np.linalg.norm(x[i] - x[j], axis=1) - r[i] - r[j]
    assert np.all(gap[body[i] != body[j]] >= 0.0)
    assert np.all(np.linalg.norm(x[:, :2], axis=1) + r <= 0.08 * (1 + 1e-12))
    assert np.all(x[:, 2] - r >= 0.0) and np.all(x[:, 2] + r <= 0.2 * (1 + 1e-12))


def test_a_real_stone_comes_to_rest_carrying_its_weight(tmp_path):
    d = _scene(STONE, count=1, size=0.04)
    d["local_damping"] = 0.7
    d["particles"][0]["container"] = {"shape": "box", "box_min": [-0.05, -0.05, 0.0],
                                      "box_max": [0.05, 0.05, 0.06]}
    d["stages"] = [{"name": "rest", "steps": 400000, "unbalanced_force_ratio": 1e-7}]
    run = _build(tmp_path, d)
    res = run_stages(run, progress=False)
    sim = run.sim
    assert res[0]["stopped_by"] == "unbalanced_force_ratio"
    m = float(sim.state.body_mass[0])
    assert m == pytest.approx(RHO * math.pi * 0.04**3 / 6, rel=1e-9)  # scaled to d_eq 40 mm
    assert sim.wall_normal_force[0] == pytest.approx(m * 9.81, rel=1e-5)


def test_missing_or_foreign_template_files_are_named(tmp_path, capsys):
    d = _scene(tmp_path / "nope.clump.h5", count=3)
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--check"]) == 2
    err = capsys.readouterr().err
    assert "particles.0.templates.0" in err and "demrun clump" in err
    bad = tmp_path / "bad.clump.h5"
    bad.write_text("not hdf5")
    d = _scene(bad, count=3)
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--no-progress", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "particles.0.templates.0" in err and "not a clump template" in err


@pytest.mark.parametrize("edit, words", [
    ({"count": None, "solid_volume": None}, ["solid_volume", "count"]),
    ({"count": 5, "gradation": "arema_no3"}, ["mass distribution", "solid_volume"]),
    ({"count": 5, "size": 40.0}, ["size", "millimetres"]),
    ({"count": 5, "gradation": {"sizes": [0.01, 0.05], "passing": [0, 50]}, "solid_volume": 1e-3},
     ["fractions"]),
])
def test_bad_clump_specs_say_what_to_fix(edit, words, tmp_path, capsys):
    d = _scene(STONE)
    spec = d["particles"][0]
    for k, v in edit.items():
        if v is None:
            spec.pop(k, None)
        else:
            spec[k] = v
    if "gradation" in edit and "solid_volume" in edit:
        spec.pop("count", None)
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--check"]) == 2
    err = capsys.readouterr().err
    assert "particles.0" in err and all(w in err for w in words), err
    assert "Traceback" not in err


def test_a_placement_that_does_not_fit_is_refused_before_running(tmp_path, capsys):
    d = _scene(STONE, count=400, size=0.045)
    d["particles"][0]["attempts"] = 50
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--no-progress", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "found room" in err and "layers" in err
    assert not (tmp_path / "o").exists()
