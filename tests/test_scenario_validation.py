"""Scenario files: every shipped one validates; broken ones give a clear error naming the
key (issue 3, items 1-2; in progress)."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from dem_core.cli import main
from dem_core.scenario import ScenarioError, apply_overrides, check_file, load_text, validate

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))
#: shipped scenarios whose short run takes more than a minute (the paper-scale specimen):
#: their reference statistics are checked under ``-m slow``
SLOW_SCENARIOS = {"triaxial_paper.yaml"}
BASE = yaml.safe_load((ROOT / "scenarios" / "two_sphere_impact.yaml").read_text())


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_shipped_scenarios_validate(path):
    sc, _ = check_file(path)
    assert sc.stages


def _broken(edit):
    d = copy.deepcopy(BASE)
    edit(d)
    return d


def _set(path, value):
    def edit(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return edit


def _delete(path):
    def edit(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        del node[path[-1]]
    return edit


# (id, edit, words the message must contain)
BROKEN = [
    ("unknown_top_key", _set(["gravityy"], [0, 0, -9.81]), ["gravityy", "unknown key", "gravity"]),
    ("unknown_stage_key", _set(["stages", 0, "stepz"], 5), ["stages.0.stepz", "unknown key", "steps"]),
    ("unknown_particle_key", _set(["particles", 0, "radious"], 0.01), ["particles.0.radious", "radius"]),
    ("wrong_type_radius", _set(["particles", 0, "radius"], "ten"), ["particles.0.radius", "number"]),
    ("radius_in_mm", _set(["particles", 0, "radius"], 10.0), ["particles.0.radius", "millimetres"]),
    ("density_in_g_cm3", _set(["particles", 0, "density"], 2.5), ["particles.0.density", "g/cm^3"]),
    ("negative_radius", _set(["particles", 0, "radius"], -0.01), ["particles.0.radius", "> 0"]),
    ("negative_friction", _set(["contacts", 0, "params", "friction_coefficient"], -0.1),
     ["contacts.0.params.friction_coefficient", "greater than or equal to 0"]),
    ("unknown_contact_plugin", _set(["contacts", 0, "type"], "linear_elastik"),
     ["contacts.0.type", "linear_elastic"]),
    ("unknown_boundary_plugin", _set(["boundaries"], [{"type": "rigid_wal", "params": {}}]),
     ["boundaries.0.type", "rigid_wall"]),
    ("empty_stage_list", _set(["stages"], []), ["stages", "at least 1"]),
    ("stage_without_limit", _set(["stages", 0], {"name": "x"}), ["stages.0", "'steps' or 'time'"]),
    ("unknown_group", _set(["particles", 0, "group"], "rocks"), ["rocks", "not declared"]),
    ("bad_particle_kind", _set(["particles", 0, "kind"], "hexagonal"), ["particles.0", "kind"]),
    ("missing_contacts", _delete(["contacts"]), ["contacts", "missing"]),
    ("missing_name", _delete(["name"]), ["name", "missing"]),
    ("time_step_text", _set(["time_step"], "fast"), ["time_step"]),
    ("contact_param_unknown", _set(["contacts", 0, "params", "youngs_modulus"], 1e9),
     ["contacts.0.params.youngs_modulus", "unknown key"]),
    ("both_stiffness_forms", _set(["contacts", 0, "params", "effective_modulus"], 1e9),
     ["contacts.0.params", "not both"]),
    ("velocities_count", _set(["particles", 0, "velocities"], [[0, 0, 0]]), ["velocities", "2 positions"]),
    ("damping_above_one", _set(["local_damping"], 1.5), ["local_damping", "less than 1"]),
    ("threads_zero", _set(["threads"], 0), ["threads"]),
    ("restitution_zero", _set(["contacts", 0, "params", "restitution_coefficient"], 0.0),
     ["restitution_coefficient"]),
    ("between_unknown_group", _set(["contacts", 0, "between"], [["spheres", "walls"]]), ["walls", "not declared"]),
    ("wall_missing_radius", _set(["boundaries"], [{"type": "rigid_wall", "params":
                                                  {"shape": "disk", "point": [0, 0, 0], "normal": [0, 0, 1]}}]),
     ["boundaries.0.params", "radius"]),
    ("wall_bad_shape", _set(["boundaries"], [{"type": "rigid_wall", "params":
                                             {"shape": "sphere", "point": [0, 0, 0], "normal": [0, 0, 1]}}]),
     ["boundaries.0.params.shape", "plane"]),
    ("wall_unknown_group", _set(["boundaries"], [{"type": "rigid_wall", "params":
                                                 {"shape": "plane", "point": [0, 0, 0], "normal": [0, 0, 1],
                                                  "group": "steel"}}]),
     ["boundaries.0.params.group", "steel", "spheres"]),
    ("lattice_overlap", _set(["particles", 0], {"kind": "lattice", "group": "spheres", "density": 2500.0,
                                               "counts": [2, 2, 2], "spacing": 0.015, "radius": 0.01}),
     ["particles.0", "overlap"]),
    ("groups_empty", _set(["groups"], []), ["groups", "at least 1"]),
    ("until_protocol_without_protocol", _set(["stages", 0, "until_protocol"], True),
     ["stages.0.until_protocol", "no 'protocol'"]),
    ("gravity_two_components", _set(["gravity"], [0, -9.81]), ["gravity"]),
]


@pytest.mark.parametrize("case", BROKEN, ids=[c[0] for c in BROKEN])
def test_broken_scenarios_name_the_key(case, tmp_path, capsys):
    _, edit, words = case
    f = tmp_path / "broken.yaml"
    f.write_text(yaml.safe_dump(_broken(edit), sort_keys=False))
    assert main([str(f), "--check"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert f"{f}:" in err  # file (and line) named
    for w in words:
        assert w in err, (w, err)


def test_errors_carry_the_line_of_the_key():
    text = (ROOT / "scenarios" / "two_sphere_impact.yaml").read_text()
    text = text.replace("      friction_coefficient: 0.5", "      friction_coefficient: -0.5")
    data, lines = load_text(text, "x.yaml")
    with pytest.raises(ScenarioError) as e:
        validate(data, lines, "x.yaml")
    line = next(k for k, l in enumerate(text.splitlines(), 1) if "friction_coefficient" in l)
    assert str(e.value).startswith(f"x.yaml:{line}: contacts.0.params.friction_coefficient:")


def test_yaml_cannot_execute_code_and_duplicates_are_refused():
    for text in ("name: !!python/object/apply:os.system ['echo hi']\n",
                 "name: !!python/name:os.system\n"):
        with pytest.raises(ScenarioError, match="not valid YAML|not allowed"):
            load_text(text)
    with pytest.raises(ScenarioError, match="appears twice"):
        load_text("name: a\nname: b\n")


def test_overrides_apply_before_validation_and_get_the_same_checks(tmp_path, capsys):
    f = ROOT / "scenarios" / "two_sphere_impact.yaml"
    sc, _ = check_file(f, ["stages.0.time=0.005", "threads=2"])
    assert sc.stages[0].time == 0.005 and sc.threads == 2
    assert main([str(f), "--check", "--set", "particles.0.radius=25"]) == 2
    assert "millimetres" in capsys.readouterr().err
    with pytest.raises(ScenarioError, match="index"):
        apply_overrides(copy.deepcopy(BASE), ["stages.3.steps=1"])


def test_missing_particle_file_is_named(tmp_path, capsys):
    d = copy.deepcopy(BASE)
    d["particles"] = [{"kind": "file", "group": "spheres", "density": 2500.0, "path": "pack.txt",
                       "radius": 0.01}]
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--check"]) == 2
    assert "pack.txt" in capsys.readouterr().err


def test_check_compiles_no_kernel():
    """--check validates (plugin parameter models included) without compiling anything."""
    code = ("from dem_core.cli import main; "
            f"rc = main([{str(ROOT / 'scenarios' / 'two_sphere_impact.yaml')!r}, '--check']); "
            "from dem_plugins.contact import linear_elastic as le; "
            "print(rc, len(le.pair_kernel.signatures) + len(le.wall_kernel.signatures))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    rc, compiled = out.stdout.split()[-2:]
    assert rc == "0"
    assert compiled == "0"


def _later_stages_short(path, steps: int = 200) -> dict:
    """Overrides that cut every stage after the first to ``steps`` steps (no criterion)."""
    n = len(yaml.safe_load(path.read_text(encoding="utf-8"))["stages"])
    out = {}
    for k in range(1, n):
        out.update({f"stages.{k}.steps": steps, f"stages.{k}.time": None,
                    f"stages.{k}.until_protocol": False})
    return out


@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.slow)
                                  if p.name in SLOW_SCENARIOS else p for p in SCENARIOS],
                         ids=lambda p: p.name)
def test_shipped_scenarios_run_a_short_version(path, dem_run):
    """Through the package's pytest fixture (dem_core.pytest_plugin), as a user would.  The
    paper-scale scene (its membrane of 2e5 particles built and mass-scaled at the
    consolidation: 15-45 s) runs under ``-m slow``; every shipped file validates in the
    default suite (test_shipped_scenarios_validate)."""
    later = _later_stages_short(path, 5 if path.name in SLOW_SCENARIOS else 200)
    r = dem_run(path, {"stages.0.steps": 200, "sweep": None, **later})
    assert r.ok and r.stages[0]["steps"] == 200
    assert len(r.series("step")) >= 1 and r.value("final_time") > 0.0


def test_overlapping_explicit_particles_are_refused_before_running(tmp_path, capsys):
    d = copy.deepcopy(BASE)
    d["particles"][0]["positions"] = [[0, 0, 0], [0.015, 0, 0]]  # r = 0.01: 5 mm overlap
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--no-progress", "--out", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()  # refused before any file is written
    err = capsys.readouterr().err
    assert "overlap" in err and "particles.0" in err and "Traceback" not in err


def test_time_step_above_critical_is_refused_before_running(tmp_path, capsys):
    d = copy.deepcopy(BASE)
    d["time_step"] = 0.01
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--no-progress", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "time_step" in err and "above the critical time step" in err


REFERENCE = ROOT / "tests" / "reference" / "scenarios.yaml"
REGENERATE = os.environ.get("DEM_REGENERATE_REFERENCES") == "1"
SHORT_STEPS = 3000
#: members of the regenerated ensemble: the run as given plus runs whose free bodies are
#: moved by 1e-13 m at random (a perturbation far above round-off, far below physics) and
#: whose protocol seeds (bodies a protocol places itself: the triaxial's clasts) are others
ENSEMBLE = 10
PERTURBATION = 1e-13  # [m]
#: spread of the ensemble allowed to a run on another machine, in standard deviations
SIGMAS = 8.0
#: floor of every tolerance, relative to the quantity's own scale over the run: round-off
#: (1e-16) grown by at most 1e7 in 3000 steps of a scene that is not chaotic
FLOOR = 1e-9


def _headline(ts) -> dict:
    """The compared numbers of one short run, from its time series (a mapping of arrays):
    means over the second half of the records (less noisy than one record of a chaotic
    scene) and each quantity's largest magnitude over the run (its scale)."""
    import numpy as np

    wf = np.asarray(ts["wall_force"])
    fz = wf[:, :, 2].sum(axis=1) if wf.ndim == 3 and wf.shape[1] else np.zeros(len(ts["time"]))
    ke = np.asarray(ts["kinetic_energy"], float)
    nc = np.asarray(ts["contacts"], float)
    half = len(ke) // 2
    return {"time": float(ts["time"][-1]), "kinetic_energy": float(ke[half:].mean()),
            "kinetic_energy_scale": float(np.abs(ke).max()),
            "contacts": float(nc[half:].mean()), "wall_force_z": float(fz[half:].mean()),
            "wall_force_z_scale": float(np.abs(fz).max())}


def _short_run_cli(path, tmp_path) -> dict:
    import h5py

    out = tmp_path / path.stem
    later = [x for k, v in _later_stages_short(path).items()
             for x in ("--set", f"{k}={'null' if v is None else str(v).lower()}")]
    assert main([str(path), "--no-progress", "--out", str(out), "--set",
                 f"stages.0.steps={SHORT_STEPS}", "--set", "threads=1",
                 "--set", "sweep=null", *later]) == 0  # a sweep's scene, once
    with h5py.File(out / "results.h5") as f:
        return _headline({k: d[()] for k, d in f["time_series"].items()})


def _protocol_seeds(path) -> dict:
    """The protocol's seeds of a scenario file, ``{dotted key: value}``: the bodies a
    protocol places after the build (the triaxial's clasts) are out of reach of a moved
    free body, and their placement is what another numba build or CPU changes first."""
    found = {}

    def walk(node, key):
        if isinstance(node, dict):
            for k, v in node.items():
                if k == "seed" and isinstance(v, int):
                    found[f"{key}.{k}"] = v
                walk(v, f"{key}.{k}")
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, f"{key}.{i}")

    walk(yaml.safe_load(path.read_text()).get("protocol") or {}, "protocol")
    return found


def _short_run_perturbed(path, seed: int) -> dict:
    """The same short run in this process, every free body moved by PERTURBATION and every
    protocol seed moved by ``seed``."""
    import numpy as np

    from dem_core import DOF_TRANSLATION
    from dem_core.io.results import ResultsWriter
    from dem_core.scenario.run import build, run_stages

    later = [f"{k}={'null' if v is None else str(v).lower()}"
             for k, v in _later_stages_short(path).items()]
    seeds = [f"{k}={v + seed}" for k, v in _protocol_seeds(path).items()]
    sc, params = check_file(path, [f"stages.0.steps={SHORT_STEPS}", "threads=1", "sweep=null",
                                   *later, *seeds])
    run = build(sc, params, str(path))
    st = run.sim.state
    free = np.flatnonzero((st.fixed_dof & DOF_TRANSLATION) == 0)
    rng = np.random.default_rng(seed)
    st.body_position[free] += rng.normal(0.0, PERTURBATION, (len(free), 3))
    st.refresh_particles()
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        writer = ResultsWriter(d, "", flush_seconds=1e9)
        run_stages(run, progress=False, writer=writer)
        return _headline(writer.series)


def _statistics(members: list[dict]) -> dict:
    """Mean, spread and tolerance of each compared quantity over an ensemble."""
    import numpy as np

    out = {}
    for q in ("kinetic_energy", "wall_force_z", "contacts"):
        v = np.array([m[q] for m in members], float)
        mean, std = float(v.mean()), float(v.std(ddof=1))
        if q == "contacts":
            tol = max(SIGMAS * std, 2.0)  # contacts at their threshold may come or go
        else:
            scale = max(m[f"{q}_scale"] for m in members)
            tol = max(SIGMAS * std, FLOOR * max(scale, abs(mean)))
        out[q] = {"mean": mean, "std": std, "tolerance": tol}
    out["time"] = {"mean": members[0]["time"]}
    out["members"] = len(members)
    return out


@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.slow)
                                  if p.name in SLOW_SCENARIOS else p for p in SCENARIOS],
                         ids=lambda p: p.name)
def test_shipped_scenarios_match_reference_statistics(path, tmp_path):
    """A short run (3000 steps, any later stage 200, 1 thread) of each shipped scenario
    against the statistics in tests/reference/scenarios.yaml (kinetic energy, vertical wall force and contacts
    averaged over the second half of the records).  Most of these scenes are chaotic (a packing
    amplifies the last bit of any change, so another CPU or numba build gives another
    trajectory): the reference is an ensemble of ENSEMBLE runs, the scene as given and
    copies with every free body moved by 1e-13 m and other protocol seeds (the clasts a
    protocol places later: their placement is what another numba build or CPU changes
    first, measured on the triaxial), and a run must lie within SIGMAS
    standard deviations of the ensemble mean (never less than FLOOR of the quantity's
    scale, and 2 contacts).  The time is exact to round-off (a fixed number of steps of a
    dt from the stiffnesses).  Regenerate after an intended change of physics with
    ``DEM_REGENERATE_REFERENCES=1 python -m pytest tests/test_scenario_validation.py -k
    reference`` and review the diff."""
    got = _short_run_cli(path, tmp_path)
    ref_all = yaml.safe_load(REFERENCE.read_text()) if REFERENCE.exists() else {}
    if REGENERATE:
        members = [got] + [_short_run_perturbed(path, seed) for seed in range(1, ENSEMBLE)]
        ref_all.setdefault("values", {})[path.name] = _statistics(members)
        ref_all["method"] = (f"{ENSEMBLE} runs of {SHORT_STEPS} steps (the scene as given and "
                             f"free bodies moved by {PERTURBATION} m, protocol seeds "
                             f"+1..+{ENSEMBLE - 1}); tolerance = max({SIGMAS} "
                             f"std, {FLOOR} x scale; contacts 2)")
        REFERENCE.write_text(yaml.safe_dump(ref_all, sort_keys=True))
        pytest.skip("reference regenerated")
    ref = ref_all["values"][path.name]
    assert got["time"] == pytest.approx(ref["time"]["mean"], rel=1e-12)
    for q in ("kinetic_energy", "wall_force_z", "contacts"):
        r = ref[q]
        assert abs(got[q] - r["mean"]) <= r["tolerance"], (q, got[q], r)


def _deposition_with_stages(stages):
    d = yaml.safe_load((ROOT / "scenarios" / "gravity_deposition.yaml").read_text())
    d["stages"] = stages
    return d


def test_stages_change_friction_and_remove_and_add_walls(tmp_path):
    from dem_core.scenario.run import build, run_stages

    d = _deposition_with_stages([
        {"name": "settle", "steps": 6000},
        {"name": "open_side", "steps": 4000, "remove_boundaries": [1],
         "contact_params": {0: {"friction_coefficient": 0.05}}},
        {"name": "lid", "steps": 10, "add_boundaries": [
            {"type": "rigid_wall", "params": {"shape": "plane", "point": [0, 0, 0.2],
                                              "normal": [0, 0, -1], "group": "walls"}}]},
    ])
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d, sort_keys=False))
    sc, params = check_file(f)
    run = build(sc, params, str(f))
    sim = run.sim
    run_stages(run, progress=False)
    assert sim.wall_kind[1] == -1  # the x = 0 wall is gone ...
    assert (sim.state.position[:, 0] < 0).sum() > 10  # ... and spheres left through it
    assert sim.interactions.bindings[0].table[0, 0, 3] == 0.05  # friction lowered (column C_MU)
    assert sim.n_walls == 6 and sim.wall_point[5, 2] == 0.2


@pytest.mark.parametrize("stage, words", [
    ({"name": "x", "steps": 1, "contact_params": {3: {"friction_coefficient": 0.1}}},
     ["stages.0.contact_params", "no contacts.3"]),
    ({"name": "x", "steps": 1, "remove_boundaries": [9]}, ["remove_boundaries", "boundary 9"]),
    ({"name": "x", "steps": 1, "contact_params": {0: {"friction_coefficient": -2}}},
     ["stages.0.contact_params.0.friction_coefficient", "greater than or equal to 0"]),
    ({"name": "x", "steps": 1, "add_boundaries": [{"type": "rigid_wall", "params": {"shape": "cone"}}]},
     ["stages.0.add_boundaries.0.params.shape"]),
])
def test_stage_changes_are_validated(stage, words, tmp_path, capsys):
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(_deposition_with_stages([stage]), sort_keys=False))
    assert main([str(f), "--check"]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, (w, err)


@pytest.mark.parametrize("kind", ["random_box", "random_cylinder"])
def test_random_fills_are_non_overlapping_inside_and_seeded(kind):
    import numpy as np

    from dem_core.scenario.models import Scenario
    from dem_core.scenario.run import _particle_arrays

    region = ({"box_min": [0, 0, 0], "box_max": [0.1, 0.1, 0.2]} if kind == "random_box" else
              {"center": [0.05, 0.05], "cylinder_radius": 0.05, "z_min": 0.0, "z_max": 0.2})
    spec = {"kind": kind, "group": "g", "density": 2700.0, "count": 800, "radius_min": 0.003,
            "radius_max": 0.006, "seed": 7, **region}
    d = copy.deepcopy(BASE)
    d["groups"] = ["g"]
    d["particles"] = [spec]
    sc = Scenario.model_validate(d)
    pos, rad, _ = _particle_arrays(sc.particles[0], ROOT)
    assert len(pos) == 800
    gap = np.linalg.norm(pos[:, None] - pos[None], axis=2) - (rad[:, None] + rad[None])
    np.fill_diagonal(gap, 1.0)
    assert gap.min() >= 0.0
    if kind == "random_box":
        assert np.all(pos - rad[:, None] >= -1e-12) and np.all(pos + rad[:, None] <= [0.1, 0.1, 0.2])
    else:
        rr = np.hypot(pos[:, 0] - 0.05, pos[:, 1] - 0.05)
        assert np.all(rr + rad <= 0.05 + 1e-12)
    pos2, _, _ = _particle_arrays(sc.particles[0], ROOT)
    assert np.array_equal(pos, pos2)  # seeded


def test_random_fill_that_cannot_fit_says_why(tmp_path, capsys):
    d = copy.deepcopy(BASE)
    d["particles"] = [{"kind": "random_box", "group": "spheres", "density": 2700.0, "count": 120,
                       "radius_min": 0.01, "radius_max": 0.01, "box_min": [0, 0, 0],
                       "box_max": [0.1, 0.1, 0.1], "attempts": 200}]
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--no-progress", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "found room" in err and "count" in err and "Traceback" not in err
