"""Bad input of every kind is refused by name before anything runs: the message names
the file (and line, key or row), says what is allowed, the exit status is 2 and no
traceback is printed.  Grouped by kind: files, numbers, geometry and sizes, particle
files, templates, checkpoints, command-line options, calibration files, shape tools,
physics of the scene.
"""

from __future__ import annotations

import copy
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from dem_core.cli import main

ROOT = Path(__file__).resolve().parents[1]
IMPACT = yaml.safe_load((ROOT / "scenarios" / "two_sphere_impact.yaml").read_text())
DEPOSITION = yaml.safe_load((ROOT / "scenarios" / "gravity_deposition.yaml").read_text())
TEMPLATE = ROOT / "scenarios" / "templates" / "low_res_AAA.clump.h5"


def _refused(argv, capsys, *words, code=2):
    """Run demrun; assert the refusal and return stderr."""
    assert main([str(a) for a in argv]) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    for w in words:
        assert str(w) in err, (w, err)
    return err


def _scenario(tmp_path, data, name="s.yaml") -> Path:
    f = tmp_path / name
    f.write_text(yaml.safe_dump(data, sort_keys=False))
    return f


def _edit(base, path, value):
    d = copy.deepcopy(base)
    node = d
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return d


# ======================================================================== files
def _write_bytes(data: bytes):
    def make(tmp_path):
        f = tmp_path / "s.yaml"
        f.write_bytes(data)
        return f
    return make


_TEXT = (ROOT / "scenarios" / "two_sphere_impact.yaml").read_text()
BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [" + ", ".join([f"*{p}"] * 9) + "]\n" for p, c in zip("abcdefgh", "bcdefghi"))

FILES = [
    ("latin1", _write_bytes(("name: caf\u00e9\n" + _TEXT.split("\n", 1)[1]).encode("latin-1")),
     ["not UTF-8", "Latin-1", "save it as UTF-8"]),
    ("utf16", _write_bytes(_TEXT.encode("utf-16")), ["UTF-16", "UTF-8"]),
    ("utf32", _write_bytes(_TEXT.encode("utf-32")), ["UTF-32", "UTF-8"]),
    ("binary", _write_bytes(bytes(range(256)) * 8), ["binary file"]),
    ("empty", _write_bytes(b""), ["empty"]),
    ("only_comments", _write_bytes(b"# nothing here\n# at all\n"), ["empty"]),
    ("a_list", _write_bytes(b"- 1\n- 2\n"), ["mapping"]),
    ("alias_bomb", _write_bytes(BOMB.encode()), ["aliases", "200000"]),
    ("deep_flow_nesting", _write_bytes(b"name: " + b"[" * 20000 + b"]" * 20000 + b"\n"),
     ["nested"]),
    ("deep_block_nesting", _write_bytes(("a:\n" + "".join(" " * (2 * k + 2) + "a:\n" for k in range(80))
                                         ).encode()), ["nested deeper than 64"]),
    ("python_tag", _write_bytes(b"name: !!python/object/apply:os.system ['echo hi']\n"),
     ["not valid YAML"]),
    ("duplicate_key", _write_bytes(_TEXT.encode() + b"\nname: again\n"), ["appears twice"]),
    ("mapping_as_key", _write_bytes(b"? [a, b]\n: 1\n"), ["key"]),
    ("bad_yaml", _write_bytes(b"name: [unclosed\n"), ["not valid YAML"]),
]


@pytest.mark.parametrize("case", FILES, ids=[c[0] for c in FILES])
def test_bad_scenario_files(case, tmp_path, capsys):
    _, make, words = case
    f = make(tmp_path)
    err = _refused([f, "--check"], capsys, *words)
    assert str(f) in err


def test_a_folder_a_missing_file_and_a_huge_file_are_named(tmp_path, capsys):
    _refused([tmp_path, "--check"], capsys, str(tmp_path), "folder")
    _refused([tmp_path / "nope.yaml", "--check"], capsys, "nope.yaml", "no such")
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.write(b"name: x\n")
        f.truncate(17 * 2**20)
    _refused([big, "--check"], capsys, "big.yaml", "MB")


# ======================================================================== numbers
NUMBERS = [
    ("steps_yes", ["stages", 0, "steps"], True, "stages.0.steps", "yes/no"),
    ("radius_true", ["particles", 0, "radius"], True, "particles.0.radius", "yes/no"),
    ("position_bool", ["particles", 0, "positions"], [[0, 0, 0], [0.0201, "no", 0]],
     "particles.0.positions.1.1", None),
    ("position_nan", ["particles", 0, "positions"], [[0, 0, 0], [float("nan"), 0, 0]],
     "particles.0.positions.1.0", "finite"),
    ("position_inf", ["particles", 0, "positions"], [[0, 0, 0], [float("inf"), 0, 0]],
     "particles.0.positions.1.0", "finite"),
    ("velocity_nan", ["particles", 0, "velocities"], [[0.5, 0, 0], [float("nan"), 0, 0]],
     "particles.0.velocities.1.0", "finite"),
    ("gravity_nan", ["gravity"], [0, 0, float("nan")], "gravity.2", "finite"),
    ("gravity_text_inf", ["gravity"], [0, 0, "-inf"], "gravity.2", "finite"),
    ("stiffness_inf", ["contacts", 0, "params", "normal_stiffness"], float("inf"),
     "contacts.0.params.normal_stiffness", "finite"),
    ("friction_nan_text", ["contacts", 0, "params", "friction_coefficient"], "nan",
     "contacts.0.params.friction_coefficient", "finite"),
    ("friction_bool", ["contacts", 0, "params", "friction_coefficient"], False,
     "contacts.0.params.friction_coefficient", "yes/no"),
    ("stage_time_inf", ["stages", 0, "time"], float("inf"), "stages.0.time", "finite"),
    ("time_step_inf", ["time_step"], float("inf"), "time_step", "finite"),
    ("safety_nan", ["safety_factor"], float("nan"), "safety_factor", "finite"),
    ("damping_bool", ["local_damping"], True, "local_damping", "yes/no"),
    ("skin_inf", ["skin"], float("inf"), "skin", "finite"),
    ("threads_bool", ["threads"], True, "threads", "yes/no"),
    ("record_every_bool", ["outputs"], {"record_every": True}, "outputs.record_every", "yes/no"),
    ("density_inf", ["particles", 0, "density"], float("inf"), "particles.0.density", "finite"),
]


@pytest.mark.parametrize("case", NUMBERS, ids=[c[0] for c in NUMBERS])
def test_numbers_that_are_not_numbers(case, tmp_path, capsys):
    _, path, value, key, word = case
    f = _scenario(tmp_path, _edit(IMPACT, path, value))
    _refused([f, "--check"], capsys, f"{f}:", key, *([word] if word else []))


WALL = {"type": "rigid_wall", "params": {"shape": "plane", "point": [0, 0, -0.05],
                                         "normal": [0, 0, 1], "group": "spheres"}}


@pytest.mark.parametrize("field, value, key", [
    ("point", [0, float("nan"), 0], "boundaries.0.params.point.1"),
    ("normal", [0, 0, float("inf")], "boundaries.0.params.normal.2"),
    ("servo", {"target_stress": float("nan"), "max_speed": 0.1, "area": 1.0},
     "boundaries.0.params.servo.target_stress"),
    ("velocity", [0, 0, True], "boundaries.0.params.velocity.2"),
])
def test_numbers_inside_plugin_parameters(field, value, key, tmp_path, capsys):
    d = copy.deepcopy(IMPACT)
    wall = copy.deepcopy(WALL)
    wall["params"][field] = value
    d["boundaries"] = [wall]
    f = _scenario(tmp_path, d)
    _refused([f, "--check"], capsys, f"{f}:", key)


# ======================================================================== geometry, sizes
def _clump(orientation):
    d = copy.deepcopy(IMPACT)
    d["particles"] = [{"kind": "clump", "group": "spheres", "density": 2700.0, "face": "none",
                       "template": str(TEMPLATE), "position": [0, 0, 0.1],
                       "orientation": orientation}]
    return d


GEOMETRY = [
    ("zero_quaternion", _clump([0, 0, 0, 0]), ["particles.0.orientation", "non-zero"]),
    ("nan_quaternion", _clump([float("nan"), 0, 0, 0]), ["particles.0.orientation.0", "finite"]),
    ("zero_wall_normal", {**IMPACT, "boundaries": [{**WALL, "params": {**WALL["params"],
                                                                        "normal": [0, 0, 0]}}]},
     ["boundaries.0.params", "non-zero"]),
    ("lattice_1e9", _edit(IMPACT, ["particles", 0], {
        "kind": "lattice", "group": "spheres", "density": 2500.0, "counts": [1000, 1000, 1000],
        "spacing": 0.021, "radius": 0.01}), ["particles.0", "GiB"]),
    ("random_count_1e9", _edit(IMPACT, ["particles", 0], {
        "kind": "random_box", "group": "spheres", "density": 2500.0, "count": 1_000_000_000,
        "radius_min": 0.001, "radius_max": 0.001, "box_min": [0, 0, 0], "box_max": [1, 1, 1]}),
     ["particles.0", "GiB"]),
    ("box_in_mm", _edit(IMPACT, ["particles", 0], {
        "kind": "random_box", "group": "spheres", "density": 2500.0, "count": 10,
        "radius_min": 0.004, "radius_max": 0.005, "box_min": [0, 0, 0], "box_max": [300, 300, 600]}),
     ["particles.0.box_max", "millimetres"]),
    ("positions_in_mm", _edit(IMPACT, ["particles", 0, "positions"], [[0, 0, 0], [201.0, 0, 0]]),
     ["particles.0.positions", "millimetres"]),
    ("wall_in_mm", {**IMPACT, "boundaries": [{**WALL, "params": {**WALL["params"],
                                                                  "point": [0, 0, -500.0]}}]},
     ["boundaries.0.params", "millimetres"]),
    ("too_full_random_box", _edit(IMPACT, ["particles", 0], {
        "kind": "random_box", "group": "spheres", "density": 2500.0, "count": 5000,
        "radius_min": 0.01, "radius_max": 0.01, "box_min": [0, 0, 0], "box_max": [0.1, 0.1, 0.1]}),
     ["particles.0", "64 %"]),
    ("solid_volume_above_container", _edit(IMPACT, ["particles", 0], {
        "kind": "clumps", "group": "spheres", "density": 2700.0, "templates": [str(TEMPLATE)],
        "solid_volume": 1.0, "container": {"shape": "cylinder", "radius": 0.1, "z_min": 0.0,
                                           "z_max": 0.3}}), ["particles.0", "solid_volume"]),
    ("membrane_in_mm", {**IMPACT, "groups": ["spheres", "m"], "boundaries": [
        {"type": "membrane", "params": {"radius": 50.0, "height": 100.0, "group": "m"}}]},
     ["boundaries.0.params", "millimetres"]),
    ("huge_membrane", {**IMPACT, "groups": ["spheres", "m"], "boundaries": [
        {"type": "membrane", "params": {"radius": 4.0, "height": 4.0, "thickness": 0.0001,
                                        "group": "m"}}]}, ["boundaries.0.params", "GiB"]),
    ("gravity_short", _edit(IMPACT, ["gravity"], [0, -9.81]), ["gravity"]),
    ("negative_stage_steps", _edit(IMPACT, ["stages", 0], {"name": "x", "steps": -5}),
     ["stages.0.steps", "greater than 0"]),
    ("unknown_allow_no_contact_group", {**IMPACT, "allow_no_contact": [["spheres", "steel"]]},
     ["allow_no_contact", "steel"]),
]


@pytest.mark.parametrize("case", GEOMETRY, ids=[c[0] for c in GEOMETRY])
def test_geometry_and_sizes(case, tmp_path, capsys):
    _, data, words = case
    f = _scenario(tmp_path, data)
    _refused([f, "--check"], capsys, f"{f}:", *words)


# ======================================================================== particle files
PARTICLE_FILES = [
    ("bad_row", "0 0 0 0.01\n0.03 zero 0 0.01\n", ["p.txt:2", "'zero' is not a number"]),
    ("wrong_columns", "0 0 0 0.01\n0.03 0 0\n", ["p.txt:2", "3 values", "first line has 4"]),
    ("five_columns", "0 0 0 0.01 7\n", ["p.txt:1", "5 values"]),
    ("nan_row", "0 0 0 0.01\nnan 0 0 0.01\n", ["p.txt:2", "finite"]),
    ("negative_radius", "0 0 0 0.01\n0.03 0 0 -0.01\n", ["p.txt:2", "must be > 0"]),
    ("radius_in_mm", "0 0 0 10\n", ["p.txt:1", "millimetres"]),
    ("empty", "# no rows\n\n", ["p.txt", "no particle lines"]),
    ("no_radius", "0 0 0\n0.03 0 0\n", ["p.txt", "give 'radius'"]),
    ("latin1", b"# caf\xe9\n0 0 0 0.01\n", ["p.txt", "not UTF-8"]),
    ("binary", bytes(range(256)), ["p.txt", "binary"]),
]


@pytest.mark.parametrize("case", PARTICLE_FILES, ids=[c[0] for c in PARTICLE_FILES])
def test_particle_files_are_checked_row_by_row(case, tmp_path, capsys):
    _, content, words = case
    p = tmp_path / "p.txt"
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    d = _edit(IMPACT, ["particles", 0], {"kind": "file", "group": "spheres", "density": 2500.0,
                                         "path": "p.txt"})
    f = _scenario(tmp_path, d)
    _refused([f, "--check"], capsys, "particles.0.path", *words)


def test_a_particle_file_that_is_a_folder(tmp_path, capsys):
    (tmp_path / "p.txt").mkdir()
    d = _edit(IMPACT, ["particles", 0], {"kind": "file", "group": "spheres", "density": 2500.0,
                                         "path": "p.txt", "radius": 0.01})
    _refused([_scenario(tmp_path, d), "--check"], capsys, "particles.0.path", "folder")


# ======================================================================== templates
def _template_case(make):
    def run(tmp_path):
        t = tmp_path / "t.clump.h5"
        make(t)
        d = _clump([1, 0, 0, 0])
        d["particles"][0]["template"] = "t.clump.h5"
        return _scenario(tmp_path, d)
    return run


def _truncated(t):
    data = TEMPLATE.read_bytes()
    t.write_bytes(data[: len(data) // 3])


def _nan_radius(t):
    shutil.copyfile(TEMPLATE, t)
    with h5py.File(t, "r+") as f:
        r = f["radius"][()]
        r[0] = float("nan")
        f["radius"][...] = r


def _no_pebbles(t):
    shutil.copyfile(TEMPLATE, t)
    with h5py.File(t, "r+") as f:
        del f["radius"]
        f["radius"] = []
        del f["position"]
        f.create_dataset("position", shape=(0, 3), dtype=float)


TEMPLATES = [
    ("empty_file", _template_case(lambda t: t.write_bytes(b"")), ["not a clump template"]),
    ("truncated", _template_case(_truncated), ["not a clump template", "cut short"]),
    ("a_mesh", _template_case(lambda t: shutil.copyfile(ROOT / "tests/data/stones/low_res_AAA.ply", t)),
     ["not a clump template"]),
    ("nan_radius", _template_case(_nan_radius), ["non-finite", "damaged"]),
    ("no_pebbles", _template_case(_no_pebbles), ["no pebbles"]),
    ("other_hdf5", _template_case(lambda t: h5py.File(t, "w").close()), ["format attribute"]),
]


@pytest.mark.parametrize("case", TEMPLATES, ids=[c[0] for c in TEMPLATES])
def test_bad_templates_are_named_by_check(case, tmp_path, capsys):
    _, make, words = case
    f = make(tmp_path)
    _refused([f, "--check"], capsys, "particles.0.template", "t.clump.h5", *words)


# ======================================================================== checkpoints
def _results_file(tmp_path):
    out = tmp_path / "run"
    assert main([str(ROOT / "scenarios" / "two_sphere_impact.yaml"), "--no-progress", "--out", str(out),
                 "--set", "stages.0.time=0.0002", "--set", "outputs.checkpoint_every=10"]) == 0
    return out


CHECKPOINTS = [
    ("missing", lambda tmp: tmp / "nope.h5", ["nope.h5", "no such checkpoint"]),
    ("folder", lambda tmp: tmp, ["folder"]),
    ("empty", lambda tmp: _bytes(tmp / "c.h5", b""), ["empty"]),
    ("random_bytes", lambda tmp: _bytes(tmp / "c.h5", b"\x89HDF\r\n" * 100), ["cannot be read"]),
    ("results_file", lambda tmp: _results_file(tmp) / "results.h5", ["a results file"]),
    ("snapshot", lambda tmp: sorted((_results_file(tmp) / "snapshots").glob("*.h5"))[-1],
     ["a snapshot"]),
    ("truncated", lambda tmp: _cut(_results_file(tmp) / "checkpoint.h5"), ["cut short"]),
]


def _bytes(path, data):
    path.write_bytes(data)
    return path


def _cut(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


@pytest.mark.parametrize("case", CHECKPOINTS, ids=[c[0] for c in CHECKPOINTS])
def test_bad_checkpoints_are_named_with_what_to_do(case, tmp_path, capsys):
    _, make, words = case
    path = make(tmp_path)
    _refused(["--restart", path, "--no-progress", "--overwrite"], capsys, *words)


# ======================================================================== command line
OPTIONS = [
    ("workers_negative", ["--workers", "-3"], ["--workers", ">= 1"]),
    ("workers_zero", ["--workers", "0"], ["--workers"]),
    ("workers_text", ["--workers", "many"], ["--workers", "not an integer"]),
    ("sweep_empty_values", ["--sweep", "contacts.0.params.friction_coefficient="],
     ["--sweep", "at least one value"]),
    ("sweep_no_equals", ["--sweep", "contacts.0.params.friction_coefficient"], ["KEY=V1,V2"]),
    ("sweep_only_commas", ["--sweep", "contacts.0.params.friction_coefficient=,,"],
     ["at least one value"]),
    ("set_without_equals", ["--set", "stages.0.steps"], ["--set", "KEY.PATH=VALUE"]),
    ("set_empty_key_part", ["--set", "stages..steps=3"], ["empty key"]),
    ("set_bracketed_index", ["--set", "stages[0].steps=3"], ["dotted", "stages.0.steps=3"]),
    ("set_bad_index", ["--set", "stages.7.steps=3"], ["stages.7", "not an index"]),
    ("set_into_a_value", ["--set", "name.x=3"], ["is a value"]),
    ("unknown_option", ["--frobnicate"], ["unrecognized arguments"]),
    ("restart_with_scenario", ["--restart", "x.h5"], ["--restart continues"]),
]


@pytest.mark.parametrize("case", OPTIONS, ids=[c[0] for c in OPTIONS])
def test_bad_command_line_options(case, tmp_path, capsys):
    _, extra, words = case
    scenario = ROOT / "scenarios" / "gravity_deposition.yaml"
    _refused([scenario, "--out", tmp_path / "o", "--no-progress", *extra], capsys, *words)
    assert not (tmp_path / "o").exists()


def test_threads_beyond_the_machine_are_named(tmp_path, capsys):
    f = _scenario(tmp_path, _edit(IMPACT, ["threads"], 4096))
    _refused([f, "--no-progress", "--out", tmp_path / "o"], capsys, "threads", "4096")


# ======================================================================== calibration files
CAL = yaml.safe_load((ROOT / "scenarios" / "calibration" / "membrane.yaml").read_text())


def _cal(tmp_path, data):
    data = copy.deepcopy(data)
    for t in data.get("tests", []):
        if isinstance(t, dict) and "scenario" in t:
            t["scenario"] = str((ROOT / "scenarios" / "calibration" / t["scenario"]).resolve())
    f = tmp_path / "cal.yaml"
    f.write_text(yaml.safe_dump(data, sort_keys=False))
    return f


CALIBRATION = [
    ("unknown_target_result", ["tests", 0, "targets", 0, "result"], "youngs_modulos",
     ["tests.0.targets.0.result", "did you mean 'youngs_modulus'"]),
    ("unknown_assigned_result", ["tests", 2, "assign", "membrane_wall_friction"], "friction_mean",
     ["tests.2.assign.membrane_wall_friction", "friction_coefficient_mean"]),
    ("start_outside_bounds", ["parameters", 0, "start"], 1e12, ["outside"]),
    ("start_bool", ["parameters", 0, "start"], True, ["parameters.0.start", "yes/no"]),
    ("bound_nan", ["parameters", 0, "max"], float("nan"), ["parameters.0.max", "finite"]),
    ("no_tests", ["tests"], [], ["tests", "at least 1"]),
    ("missing_scenario", ["tests", 0, "scenario"], "nowhere.yaml", ["tests.0.scenario", "no such file"]),
    ("bad_tolerance", ["tolerance"], 2.0, ["tolerance"]),
]


@pytest.mark.parametrize("case", CALIBRATION, ids=[c[0] for c in CALIBRATION])
def test_bad_calibration_files_are_refused_before_any_run(case, tmp_path, capsys):
    _, path, value, words = case
    data = _edit(CAL, path, value)
    f = _cal(tmp_path, data)
    if path == ["tests", 0, "scenario"]:
        data["tests"][0]["scenario"] = str(tmp_path / "nowhere.yaml")
        f.write_text(yaml.safe_dump(data, sort_keys=False))
    _refused(["calibrate", f, "--out", tmp_path / "o"], capsys, str(f), *words)
    assert not (tmp_path / "o").exists()  # refused before any run


def test_calibration_workers_and_encoding(tmp_path, capsys):
    f = _cal(tmp_path, CAL)
    _refused(["calibrate", f, "--workers", "-3"], capsys, "--workers")
    f.write_bytes(f.read_text().encode("utf-16"))
    _refused(["calibrate", f, "--check"], capsys, str(f), "UTF-16")


# ======================================================================== shape tools
def test_shape_tools_refuse_bad_options_and_folders(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    _refused(["shapes", empty, "--out", tmp_path / "o"], capsys, "no mesh files", str(empty))
    _refused(["shapes", empty, "--out", tmp_path / "o", "--workers", "-1"], capsys, "--workers")
    _refused(["synth", "--count", "0", "--out", tmp_path / "o"], capsys, "--count")
    _refused(["synth", "--count", "-2", "--out", tmp_path / "o"], capsys, "--count")
    _refused(["synth", "--EI", "0.9", "0.5", "--out", tmp_path / "o"], capsys, "--EI", "MIN")
    _refused(["synth", "--Rd", "0.2", "1.7", "--out", tmp_path / "o"], capsys, "--Rd", "between 0 and 1")
    _refused(["synth", "--equivalent-diameter", "40", "--out", tmp_path / "o"], capsys, "metres")
    _refused(["clump", empty, "--distance", "nan", "--out", tmp_path / "o"], capsys, "--distance", "finite")
    _refused(["clump", empty, "--distance", "200", "--out", tmp_path / "o"], capsys, "--distance")
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "a.stl").write_bytes(b"solid nothing\nendsolid\n")
    assert main(["shapes", str(junk), "--out", str(tmp_path / "o2"), "--no-progress"]) != 0
    err = capsys.readouterr().err
    assert "a.stl" in err and "Traceback" not in err


def test_derive_refuses_a_binary_and_a_bool(tmp_path, capsys):
    p = tmp_path / "p.yaml"
    p.write_bytes(bytes(range(256)))
    _refused(["derive", p], capsys, str(p), "binary")
    text = (ROOT / "scenarios" / "parameters" / "paper_table1.yaml").read_text()
    key = next(line.split(":")[0] for line in text.splitlines() if line and line[0].isalpha())
    p.write_text(text.replace(f"{key}:", f"{key}: .nan #", 1))
    _refused(["derive", p], capsys, str(p), key, "finite")


# ======================================================================== physics of the scene
def test_a_group_without_a_contact_model_against_a_wall_is_refused(tmp_path, capsys):
    d = copy.deepcopy(DEPOSITION)
    d["contacts"][0]["between"] = [["spheres", "spheres"]]
    f = _scenario(tmp_path, d)
    _refused([f, "--no-progress", "--out", tmp_path / "o"], capsys, "[spheres, walls]",
             "allow_no_contact")
    assert not (tmp_path / "o").exists()
    d["allow_no_contact"] = [["spheres", "walls"]]
    f = _scenario(tmp_path, d)
    assert main([str(f), "--no-progress", "--out", str(tmp_path / "o"), "--set", "stages.0.steps=10"]) == 0


def test_a_particle_deep_in_a_wall_is_refused_naming_it(tmp_path, capsys):
    d = copy.deepcopy(IMPACT)
    d["boundaries"] = [{"type": "rigid_wall", "params": {"shape": "plane", "point": [0, 0, -0.0055],
                                                         "normal": [0, 0, 1]}}]
    f = _scenario(tmp_path, d)
    _refused([f, "--no-progress", "--out", tmp_path / "o"], capsys, "particles.0 / boundaries.0",
             "overlap the wall", "45 %")
    assert not (tmp_path / "o").exists()


def test_a_stage_that_stiffens_a_contact_rechecks_an_explicit_time_step(tmp_path, capsys):
    d = copy.deepcopy(IMPACT)
    d["time_step"] = 5e-5  # below the critical step of kn = 1e5 (2.6e-4 s)
    d["stages"] = [{"name": "a", "steps": 10},
                   {"name": "b", "steps": 10, "contact_params": {0: {"normal_stiffness": 1e8}}}]
    f = _scenario(tmp_path, d)
    _refused([f, "--no-progress", "--out", tmp_path / "o"], capsys, "stages.1.contact_params",
             "critical time step")


def test_a_stage_that_stiffens_a_contact_lowers_an_automatic_time_step(tmp_path):
    from dem_core.scenario import check_file
    from dem_core.scenario.run import build, run_stages

    d = copy.deepcopy(IMPACT)
    d["stages"] = [{"name": "a", "steps": 10},
                   {"name": "b", "steps": 10, "contact_params": {0: {"normal_stiffness": 1e8}}}]
    f = _scenario(tmp_path, d)
    sc, params = check_file(f)
    run = build(sc, params, str(f))
    dt0 = run.sim.dt
    run_stages(run, progress=False)
    m = run.sim.state.body_mass[0]
    normal = 2.0 / (2.0 * 1e8 / m) ** 0.5  # the normal mode of the stiffened contact
    assert run.sim.dt < dt0 / 10
    assert run.sim.dt == pytest.approx(sc.safety_factor * normal, rel=1e-6)


def test_a_forced_time_step_above_critical_warns_and_the_energy_monitor_stops_it(tmp_path, capsys):
    """The two-sphere impact at 1.5 x the critical step gains 55 % kinetic energy in the
    collision: the run warns at the start and stops (exit 3, status blew_up)."""
    d = copy.deepcopy(IMPACT)
    d["time_step"] = 1.5 * 2.643e-4
    d["force_time_step"] = True
    d["stages"][0]["time"] = 0.01
    f = _scenario(tmp_path, d)
    err = _refused([f, "--no-progress", "--out", tmp_path / "o"], capsys, "warning",
                   "1.5 x the critical", "energy grew", code=3)
    assert "nothing does work" in err
    with h5py.File(tmp_path / "o" / "results.h5") as h:
        assert h.attrs["status"] == "blew_up"
        assert "energy" in h.attrs["message"]


# ======================================================================== the scene as a whole
MEMBRANE = yaml.safe_load((ROOT / "scenarios" / "membrane_consolidation.yaml").read_text())
SERVO = yaml.safe_load((ROOT / "scenarios" / "servo_compression.yaml").read_text())
TENSILE = yaml.safe_load((ROOT / "tests" / "data" / "calibration" / "tensile_small.yaml").read_text())
SUSPENSION = yaml.safe_load((ROOT / "tests" / "data" / "calibration" / "suspension_small.yaml").read_text())
BLOCK = yaml.safe_load((ROOT / "scenarios" / "sliding" / "block_wall.yaml").read_text())


def _with_stage(base, stage):
    d = copy.deepcopy(base)
    d["stages"] = [{"name": "a", "steps": 10}, {"name": "b", "steps": 10, **stage}]
    return d


def _strip(base, **params):
    d = copy.deepcopy(base)
    d["boundaries"][0]["params"].update(params)
    return d


def _wall(base, k, **params):
    d = copy.deepcopy(base)
    d["boundaries"][k]["params"].update(params)
    return d


SCENE = [
    ("remove_a_membrane", _with_stage(MEMBRANE, {"remove_boundaries": [2]}),
     ["stages.1.remove_boundaries", "membrane", "only walls"]),
    ("remove_a_strip", _with_stage(TENSILE, {"remove_boundaries": [0]}),
     ["stages.1.remove_boundaries", "membrane_strip"]),
    ("remove_the_membranes_plate", _with_stage(MEMBRANE, {"remove_boundaries": [1]}),
     ["stages.1.remove_boundaries", "top_plate of boundaries.2"]),
    ("wall_group_out_of_range", _wall(DEPOSITION, 0, group=7), ["boundaries.0.params.group",
                                                               "does not exist"]),
    ("membrane_plates_the_same", _wall(MEMBRANE, 2, top_plate=0), ["boundaries.2.params",
                                                                   "both boundaries.0"]),
    ("membrane_plate_elsewhere", _wall(MEMBRANE, 2, height=0.01),
     ["boundaries.2.params.top_plate", "must meet"]),
    ("membrane_plate_not_a_wall", _wall(MEMBRANE, 2, top_plate=2), ["boundaries.2.params.top_plate",
                                                                    "itself"]),
    ("tensile_without_far_clamp", _strip(TENSILE, clamp="near"), ["protocol", "clamped at both"]),
    ("suspension_clamped_twice", _strip(SUSPENSION, clamp="both"), ["protocol", "clamp: near"]),
    ("suspension_too_many_points", _edit(SUSPENSION, ["protocol", "params", "points"], 100),
     ["protocol.params.points", "free rows"]),
    ("strip_all_clamped", _strip(TENSILE, clamp_rows=1000), ["boundaries.0.params", "no row is left free"]),
    ("strip_too_narrow", _strip(TENSILE, width=0.001), ["boundaries.0.params", "2 or more"]),
    ("strip_too_short", _strip(TENSILE, length=0.001), ["boundaries.0.params", "3 or more"]),
    ("sliding_same_groups", _edit(BLOCK, ["protocol", "params", "upper_group"], "plate"),
     ["protocol.params", "must differ"]),
    ("sliding_hold_time_infinite", _edit(BLOCK, ["protocol", "params", "hold_time"], "1e400"),
     ["protocol.params.hold_time", "finite"]),
    ("sliding_hold_time_text", _edit(BLOCK, ["protocol", "params", "hold_time"], "soon"),
     ["protocol.params", "hold_time"]),
    ("contact_params_twice", _with_stage(DEPOSITION, {"contact_params": {
        0: {"friction_coefficient": 0.1}, "0": {"friction_coefficient": 0.9}}}),
     ["stages.1.contact_params", "twice"]),
    ("two_models_one_pair", {**DEPOSITION, "contacts": DEPOSITION["contacts"] * 2},
     ["contacts.1.between", "already has a contact model"]),
    ("bond_law_as_contact", _edit(DEPOSITION, ["contacts", 0], {
        "type": "parallel_bond", "params": {"normal_stiffness": 1e8, "shear_stiffness": 1e8}}),
     ["contacts.0.type", "bond law"]),
    ("wall_speed_in_mm_per_s", _wall(DEPOSITION, 0, velocity=[1.0e6, 0, 0]),
     ["boundaries.0.params", "m/s"]),
    ("half_length_on_a_plane", _wall(DEPOSITION, 0, half_length=0.05),
     ["boundaries.0.params", "half_length"]),
    ("servo_area_beyond_the_disk", _wall(SERVO, 2, servo={"target_stress": 2e4, "max_speed": 0.2,
                                                          "area": 1.0e3}),
     ["boundaries.2.params", "larger than the disk"]),
    ("cylinder_longer_than_100_m", _wall(SERVO, 1, half_length=1e3), ["boundaries.1.params", "metres"]),
    ("skin_of_a_kilometre", _edit(IMPACT, ["skin"], 1000.0), ["skin", "metres"]),
    ("radius_of_a_nanometre", _edit(IMPACT, ["particles", 0, "radius"], 1e-9),
     ["particles.0.radius", "micrometre"]),
]


@pytest.mark.parametrize("case", SCENE, ids=[c[0] for c in SCENE])
def test_the_scene_is_checked_as_a_whole_by_check(case, tmp_path, capsys):
    """What contradicts another part of the scene is refused by --check already (not only
    when a run builds it)."""
    _, data, words = case
    f = _scenario(tmp_path, data)
    _refused([f, "--check"], capsys, f"{f}:", *words)


def test_a_model_without_a_wall_kernel_against_walls_is_refused(tmp_path, capsys, monkeypatch):
    from dem_plugins.contact.linear_elastic import LinearElastic

    monkeypatch.setattr(LinearElastic, "wall_kernel", None)
    f = _scenario(tmp_path, DEPOSITION)
    _refused([f, "--no-progress", "--out", tmp_path / "o"], capsys, "[spheres, walls]",
             "no wall kernel")


def test_a_zero_stiffness_is_named(tmp_path, capsys):
    d = _edit(IMPACT, ["contacts", 0, "params"], {"normal_stiffness": 1e-300, "shear_stiffness": 1e-300,
                                                   "friction_coefficient": 0.5})
    _refused([_scenario(tmp_path, d), "--no-progress", "--out", tmp_path / "o"], capsys,
             "contacts.0.params", "stiffnesses are far too soft")


def test_a_stage_that_adds_a_wall_through_the_particles_stops_naming_it(tmp_path, capsys):
    d = _with_stage(DEPOSITION, {"add_boundaries": [{"type": "rigid_wall", "params": {
        "shape": "plane", "point": [0, 0, 0.05], "normal": [0, 0, 1], "group": "walls"}}]})
    err = _refused([_scenario(tmp_path, d), "--no-progress", "--out", tmp_path / "o"], capsys,
                   "stages.1.add_boundaries.0", "cuts through")
    with h5py.File(tmp_path / "o" / "results.h5") as h:
        assert h.attrs["status"] == "failed" and "cuts through" in h.attrs["message"]
    assert "Traceback" not in err


def test_removing_every_servo_wall_under_a_servo_protocol_is_refused(tmp_path, capsys):
    d = copy.deepcopy(SERVO)
    d["stages"] = [{"name": "a", "steps": 400},
                   {"name": "b", "steps": 4000, "remove_boundaries": [2], "until_protocol": True}]
    f = _scenario(tmp_path, d)
    _refused([f, "--check"], capsys, f"{f}:", "stages.1.remove_boundaries", "every servo wall")


def test_a_series_column_that_changes_length_is_padded(tmp_path):
    """A stage removes a servo wall whose stress the protocol records: the column keeps
    its rows, the missing wall's entries NaN (the file is written whole)."""
    d = copy.deepcopy(SERVO)
    d["boundaries"].append(copy.deepcopy(d["boundaries"][2]))
    d["boundaries"][3]["params"]["point"] = [0.0, 0.0, 0.2]  # a second servo plate, far above
    d["stages"] = [{"name": "a", "steps": 400}, {"name": "b", "steps": 400, "remove_boundaries": [3]}]
    d["outputs"] = {"record_every": 100}
    f = _scenario(tmp_path, d)
    assert main([str(f), "--no-progress", "--out", str(tmp_path / "o")]) == 0
    with h5py.File(tmp_path / "o" / "results.h5") as h:
        stress = h["time_series/servo_stress"][()]
    assert stress.shape[1] == 2 and np.isnan(stress[-1, 1]) and np.all(np.isfinite(stress[:4]))


CAL_TESTS = [
    ("assign_from_a_curve", {"tests": [{"name": "t", "scenario": "TENSILE",
                                        "assign": {"k": "strain"}}]}, ["assign.k", "a curve"]),
    ("target_on_a_text_result", {"tests": [{"name": "t", "scenario": "SUSPENSION",
                                            "parameters": {"k": "boundaries.0.params.normal_stiffness"},
                                            "targets": [{"result": "message", "value": 1.0}]}]},
     ["targets.0.result", "text"]),
    ("empty_target", {"tests": [{"name": "t", "scenario": "TENSILE",
                                 "parameters": {"k": "boundaries.0.params.normal_stiffness"},
                                 "targets": [{"result": "youngs_modulus", "value": []}]}]},
     ["empty list"]),
    ("curve_of_the_wrong_length", {"tests": [{"name": "t", "scenario": "SUSPENSION",
                                              "parameters": {"k": "boundaries.0.params.normal_stiffness"},
                                              "targets": [{"result": "displacement",
                                                           "value": [-1e-3, -2e-3, -3e-3]}]}]},
     ["targets.0.value", "5 values"]),
]


@pytest.mark.parametrize("case", CAL_TESTS, ids=[c[0] for c in CAL_TESTS])
def test_calibration_reads_are_checked_before_any_run(case, tmp_path, capsys):
    _, data, words = case
    cal = {"name": "c", "parameters": [{"name": "k", "start": 3e8, "min": 1e6, "max": 1e11}], **data}
    for t in cal["tests"]:
        t["scenario"] = str(ROOT / "tests" / "data" / "calibration" /
                            {"TENSILE": "tensile_small.yaml", "SUSPENSION": "suspension_small.yaml"}[t["scenario"]])
    f = tmp_path / "cal.yaml"
    f.write_text(yaml.safe_dump(cal, sort_keys=False))
    _refused(["calibrate", f, "--out", tmp_path / "o"], capsys, str(f), *words)
    assert not (tmp_path / "o").exists()


def test_command_line_odds_and_ends(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    for cmd in (["shapes", ROOT / "tests" / "data" / "stones", "--out", afile],
                ["clump", ROOT / "tests" / "data" / "stones" / "low_res_AAA.ply", "--out", afile],
                ["synth", "--count", "1", "--out", afile],
                ["examples", afile / "sub"]):
        _refused(cmd, capsys, "afile")
    _refused(["synth", "--seed", "-1", "--out", tmp_path / "y"], capsys, "--seed")
    _refused(["--check"], capsys, "give the scenario file")
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    for name in ("a.stl", "b.ply", "c.obj"):
        (meshes / name).write_bytes(b"")
    (meshes / "d.stl").write_bytes((ROOT / "tests" / "data" / "stones" / "low_res_AAA.ply").read_bytes())
    err = _refused(["shapes", meshes, "--out", tmp_path / "s", "--no-progress"], capsys, "0 bytes",
                   "looks like a .ply")
    assert "RuntimeWarning" not in err


def test_restart_with_check_runs_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([str(ROOT / "scenarios" / "two_sphere_impact.yaml"), "--no-progress", "--out", str(out),
                 "--set", "stages.0.time=0.001", "--set", "outputs.checkpoint_every=20"]) == 0
    before = (out / "results.h5").read_bytes()
    assert main(["--restart", str(out / "checkpoint.h5"), "--check"]) == 0
    assert "valid checkpoint" in capsys.readouterr().out
    assert (out / "results.h5").read_bytes() == before


def test_a_sweep_value_may_hold_a_comma_in_quotes(tmp_path, capsys):
    assert main([str(ROOT / "scenarios" / "two_sphere_impact.yaml"), "--no-progress", "--out",
                 str(tmp_path / "sw"), "--workers", "1", "--set", "stages.0.time=0.0001",
                 "--sweep", 'description="a,b","c"']) == 0
    assert sorted(p.name for p in (tmp_path / "sw").iterdir() if p.is_dir()) == [
        "00_description=a_b", "01_description=c"]
