"""The calibration driver (issue 6, item 3): targets made by a forward run at known bond
stiffnesses are matched from a perturbed start to 0.1 %, the stiffnesses recovered within
2 %, each iteration printed and the history (with the Jacobian's condition) in HDF5; a
friction coefficient is assigned from the sliding protocol's 20-angle procedure; a bad
calibration file is refused, naming the field, before anything runs."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from dem_core.calibration.driver import CalibrationError, load
from dem_core.cli import main

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "calibration"
TENSILE = DATA / "tensile_small.yaml"
SUSPENSION = DATA / "suspension_small.yaml"
BLOCK = ROOT / "scenarios" / "sliding" / "block_wall.yaml"
KEYS = {"normal_stiffness": "boundaries.0.params.normal_stiffness",
        "shear_stiffness": "boundaries.0.params.shear_stiffness"}
TRUE = {"normal_stiffness": 3.4e8, "shear_stiffness": 2.4e8}  # Table 1 [Pa/m]


def _forward(tmp_path) -> dict:
    """The 'measurements': one run of each test at the true stiffnesses."""
    out = {}
    for name, path in (("tensile", TENSILE), ("suspension", SUSPENSION)):
        d = tmp_path / f"truth_{name}"
        sets = []
        for p, key in KEYS.items():
            sets += ["--set", f"{key}={TRUE[p]!r}"]
        assert main([str(path), "--no-progress", "--out", str(d)] + sets) == 0
        with h5py.File(d / "results.h5") as f:
            out[name] = {k: f["results"][k][()] for k in f["results"]}
    return out


def _calibration(truth: dict, start: dict, tolerance: float) -> dict:
    return {
        "name": "bonds",
        "tolerance": tolerance,
        "parameters": [{"name": p, "start": start[p], "min": 1e6, "max": 1e11, "units": "Pa/m"}
                       for p in KEYS],
        "tests": [
            {"name": "tensile", "scenario": str(TENSILE), "parameters": dict(KEYS),
             "targets": [{"result": "youngs_modulus",
                          "value": float(truth["tensile"]["youngs_modulus"])}]},
            {"name": "suspension", "scenario": str(SUSPENSION), "parameters": dict(KEYS),
             "targets": [{"result": "displacement",
                          "value": truth["suspension"]["displacement"].tolist()}]},
        ],
    }


def test_one_bond_stiffness_is_recovered_from_a_tensile_modulus(tmp_path, capsys):
    """The fit loop in one parameter: the bond normal stiffness, started 40 % high, is
    brought back from the tensile modulus it gave (to 0.1 %), the misfit falling at every
    accepted step."""
    d = tmp_path / "truth"
    assert main([str(TENSILE), "--no-progress", "--out", str(d), "--set",
                 f"{KEYS['normal_stiffness']}={TRUE['normal_stiffness']!r}"]) == 0
    with h5py.File(d / "results.h5") as f:
        modulus = float(f["results/youngs_modulus"][()])
    cal = {"name": "one_bond", "tolerance": 1e-3,
           "parameters": [{"name": "normal_stiffness", "start": 1.4 * TRUE["normal_stiffness"],
                           "min": 1e6, "max": 1e11, "units": "Pa/m"}],
           "tests": [{"name": "tensile", "scenario": str(TENSILE),
                      "parameters": {"normal_stiffness": KEYS["normal_stiffness"]},
                      "targets": [{"result": "youngs_modulus", "value": modulus}]}]}
    f = tmp_path / "cal.yaml"
    f.write_text(yaml.safe_dump(cal))
    assert main(["calibrate", str(f), "--out", str(tmp_path / "out"), "--workers", "2",
                 "--no-progress"]) == 0
    assert "iteration 1:" in capsys.readouterr().out
    with h5py.File(tmp_path / "out" / "calibration.h5") as h:
        assert h.attrs["status"] == "completed"
        misfit = h["history/misfit"][()]
        assert misfit[0] > 0.1 and misfit[-1] < 1e-3 and np.all(np.diff(misfit) < 0)
        got = float(h["parameters/normal_stiffness"][()])
    assert got == pytest.approx(TRUE["normal_stiffness"], rel=0.01)


@pytest.mark.slow
def test_bond_stiffnesses_are_recovered_from_their_own_results(tmp_path, capsys):
    truth = _forward(tmp_path)
    start = {"normal_stiffness": 1.3 * TRUE["normal_stiffness"],
             "shear_stiffness": 0.75 * TRUE["shear_stiffness"]}
    cal = _calibration(truth, start, 1e-3)
    # with a friction assigned by a (one-angle) sliding test beside the fit: it runs once
    cal["parameters"].append({"name": "mu", "start": 0.5, "min": 0.01, "max": 2.0})
    cal["tests"].append({"name": "sliding", "scenario": str(BLOCK),
                         "set": ["sweep.values=[25.0]"],
                         "assign": {"mu": "friction_coefficient_mean"}})
    f = tmp_path / "cal.yaml"
    f.write_text(yaml.safe_dump(cal))
    assert main(["calibrate", str(f), "--out", str(tmp_path / "out"), "--workers", "2",
                 "--no-progress"]) == 0
    assert list((tmp_path / "out" / "runs").glob("*/*/sliding")) == [
        tmp_path / "out" / "runs" / "assign" / "point00" / "sliding"]
    printed = capsys.readouterr().out
    assert "iteration 0:" in printed and "iteration 1:" in printed
    assert "Jacobian condition" in printed
    with h5py.File(tmp_path / "out" / "calibration.h5") as h:
        assert h.attrs["status"] == "completed"
        hist = h["history"]
        misfit = hist["misfit"][()]
        assert misfit[0] > 0.05  # the start is far off ...
        assert misfit[-1] < 1e-3  # ... the end matches every target to 0.1 %
        assert np.all(np.diff(misfit) < 0)  # accepted steps only lower it
        cond = hist["condition"][()]
        assert np.all(np.isfinite(cond)) and np.all(cond >= 1.0)
        assert hist["jacobian"].shape == (len(misfit), 1 + 5, 2)
        assert list(hist["parameter_names"].asstr()[()]) == list(KEYS)
        for p in KEYS:
            got = float(h["parameters"][p][()])
            assert got == pytest.approx(TRUE[p], rel=0.02), p
        final = h["final_results/suspension/displacement"][()]
        target = h["final_results/suspension/displacement"].attrs["target"]
        assert np.max(np.abs(final - target)) / np.max(np.abs(target)) < 1e-3


@pytest.mark.slow  # 10 s; the sliding test's own suite covers the procedure
def test_friction_is_assigned_by_the_sliding_procedure(tmp_path, capsys):
    """A slip-angle target needs no iteration: the sliding test at the measured angles
    gives the friction coefficient at slip; the calibration takes their mean (here two
    angles of the no-roll block, so the mean is within a friction step of the mean
    tan(alpha)), running each angle as its own job."""
    cal = {"name": "friction",
           "parameters": [{"name": "mu", "start": 0.5, "min": 0.01, "max": 2.0}],
           "tests": [{"name": "sliding", "scenario": str(BLOCK),
                      "set": ["sweep.values=[20.0, 30.0]"],
                      "assign": {"mu": "friction_coefficient_mean"}}]}
    f = tmp_path / "cal.yaml"
    f.write_text(yaml.safe_dump(cal))
    assert main(["calibrate", str(f), "--out", str(tmp_path / "out"), "--workers", "2",
                 "--no-progress"]) == 0
    with h5py.File(tmp_path / "out" / "calibration.h5") as h:
        mu = float(h["parameters/mu"][()])
        assert h.attrs["runs"] == 2  # one job per angle
    tan_mean = np.mean(np.tan(np.radians([20.0, 30.0])))
    assert tan_mean - 0.005 - 1e-9 <= mu < tan_mean


@pytest.mark.parametrize("change, words", [
    (lambda c: c["parameters"][0].update(start=1e12), ["start", "outside"]),
    (lambda c: c["tests"][0]["parameters"].update(bogus="x.y"), ["bogus", "not declared"]),
    (lambda c: c["tests"][0].update(scenario="missing.yaml"), ["tests.0.scenario", "no such file"]),
    (lambda c: c["tests"][0]["parameters"].update(normal_stiffness="boundaries.0.params.normal_stifness"),
     ["tests.0 (tensile)", "normal_stifness"]),
    (lambda c: c.update(tolerance=0), ["tolerance"]),
    (lambda c: [t.update(targets=[]) for t in c["tests"]], ["nothing to fit"]),
])
def test_bad_calibration_files_are_refused_before_any_run(tmp_path, change, words):
    cal = _calibration({"tensile": {"youngs_modulus": 1e6},
                        "suspension": {"displacement": np.zeros(5)}}, TRUE, 0.02)
    change(cal)
    f = tmp_path / "cal.yaml"
    f.write_text(yaml.safe_dump(cal))
    with pytest.raises(CalibrationError) as err:
        load(f)
    for w in words:
        assert w in str(err.value), (w, str(err.value))
    assert main(["calibrate", str(f), "--out", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


def test_a_target_curve_can_come_from_a_csv_column(tmp_path):
    """targets[].csv + column: the measured values of a laboratory file (a spreadsheet's
    BOM and spaces in the header are fine); the same as listing them; a bad file or
    column is refused naming the key, the file and what it has."""
    values = [1.0e-4, 2.5e-4, 4.0e-4, 6.0e-4, 8.0e-4]
    (tmp_path / "lab.csv").write_text("\ufeffposition , displacement\n" + "".join(
        f"{k}, {v}\n" for k, v in enumerate(values[:4])), encoding="utf-8")
    cal = _calibration({"tensile": {"youngs_modulus": 1e6},
                        "suspension": {"displacement": np.zeros(5)}}, TRUE, 0.02)
    target = cal["tests"][1]["targets"][0]
    del target["value"]
    target.update(csv="lab.csv", column="displacement")
    f = tmp_path / "cal.yaml"
    f.write_text(yaml.safe_dump(cal))
    with pytest.raises(CalibrationError) as err:  # 4 values, the suspension writes 5
        load(f)
    assert "tests.1.targets.0.csv" in str(err.value) and "the target 4" in str(err.value)
    (tmp_path / "lab.csv").write_text("\ufeffposition , displacement\n" + "".join(
        f"{k}, {v}\n" for k, v in enumerate(values)), encoding="utf-8")
    got = load(f).tests[1].targets[0].value
    assert got == values
    for text, words in (("d\n1\n", ["tests.1.targets.0.csv", "no column 'displacement'", "d"]),
                        ("displacement\n1\nabc\n", ["line 3", "'abc'", "not a number"]),
                        ("displacement\n1\nnan\n", ["line 3", "not finite"])):
        (tmp_path / "lab.csv").write_text(text)
        with pytest.raises(CalibrationError) as err:
            load(f)
        for w in words:
            assert w in str(err.value), (w, str(err.value))
    target["value"] = values
    f.write_text(yaml.safe_dump(cal))
    with pytest.raises(CalibrationError, match="exactly one of 'value'"):
        load(f)


def test_a_triaxial_is_calibrated_on_its_laboratory_curve(tmp_path):
    """The paper's Fig. 20 loop: E_c fitted to a laboratory stress-ratio curve, the target
    the run's q/p at the laboratory's strains (at_lab_stress_ratio, a declared curve),
    checked before any run."""
    src = ROOT / "scenarios" / "triaxial.yaml"
    d = yaml.safe_load(src.read_text())
    d.pop("sweep")
    d["protocol"]["params"]["clasts"]["templates"] = [
        str(ROOT / "scenarios" / t) for t in d["protocol"]["params"]["clasts"]["templates"]]
    d["protocol"]["params"]["lab_curves"] = [str(tmp_path / "lab.csv")]
    (tmp_path / "triaxial.yaml").write_text(yaml.safe_dump(d))
    (tmp_path / "lab.csv").write_text("axial_strain,stress_ratio\n0.01,0.8\n0.05,1.4\n0.1,1.5\n")
    cal = {"name": "clast_modulus",
           "parameters": [{"name": "E_c", "start": 1e8, "min": 1e7, "max": 1e10, "units": "Pa"}],
           "tests": [{"name": "triaxial", "scenario": "triaxial.yaml",
                      "parameters": {"E_c": "contacts.0.params.effective_modulus"},
                      "targets": [{"result": "at_lab_stress_ratio", "csv": "lab.csv",
                                   "column": "stress_ratio"}]}]}
    f = tmp_path / "cal.yaml"
    f.write_text(yaml.safe_dump(cal))
    assert load(f).tests[0].targets[0].value == [0.8, 1.4, 1.5]
    cal["tests"][0]["targets"][0]["result"] = "at_lab_stress"
    f.write_text(yaml.safe_dump(cal))
    with pytest.raises(CalibrationError, match="did you mean 'at_lab_stress_ratio'"):
        load(f)
