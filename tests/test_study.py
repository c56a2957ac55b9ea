"""``demrun study``: variants over knobs, errors against the reference, the Pareto front,
an interrupted study continued, bad study files refused before anything runs."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from dem_core.cli import main
from dem_core.errors import InputError
from dem_core.study import load_study, pareto, run_study

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "two_sphere_impact.yaml"
SAFETY = [0.005, 0.02, 0.1, 0.3]


def _study(tmp_path, **over) -> Path:
    d = {"scenario": str(SCENARIO), "overrides": ["contacts.0.params.restitution_coefficient=0.5"],
         "knobs": {"safety_factor": SAFETY}, "outputs": ["time_series/kinetic_energy"]}
    d.update(over)
    f = tmp_path / "study.yaml"
    f.write_text(yaml.safe_dump(d))
    return f


def test_a_study_measures_the_error_of_each_time_step_against_the_finest(tmp_path, capsys):
    """Two spheres (10 mm, 0.5 m/s each) at e = 0.5 over the time-step safety factor:
    every variant runs and is read (four rows, four completed results files); the
    reference is the most expensive (the finest step), its kinetic energy after the impact
    e^2 of the initial within 0.1 % (the dashpot's own error at that step); the error
    grows with the step (first order) and every variant is on the front (each cheaper one
    is less accurate)."""
    f = _study(tmp_path)
    assert main(["study", str(f), "--out", str(tmp_path / "out"), "--workers", "1",
                 "--no-progress"]) == 0
    out = tmp_path / "out"
    with h5py.File(out / "results.h5") as h:
        t = {k: v[()] for k, v in h["study"].items()}
        assert h.attrs["status"] == "completed"
        assert h["study/wall_s"].attrs["units"] == "s"
    assert len(t["variant"]) == 4 and all(s == b"completed" for s in t["status"])
    runs = sorted(p for p in out.iterdir() if p.is_dir())
    assert len(runs) == 4
    for r in runs:
        with h5py.File(r / "results.h5") as h:
            assert h.attrs["status"] == "completed"
    assert t["reference"].tolist() == [True, False, False, False]
    assert np.all(np.diff(t["element_steps"]) < 0) and np.all(t["particles"] == 2)
    m = 2500.0 * 4.0 / 3.0 * math.pi * 0.01**3
    ke0 = 2 * 0.5 * m * 0.5**2
    assert t["time_series.kinetic_energy"][0] == pytest.approx(0.25 * ke0, rel=1e-3)
    err = t["max_error"]
    assert err[0] == 0.0 and np.all(np.diff(err) > 0)
    assert t["pareto"].all()
    with open(out / "study.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["max_error"]) for r in rows] == pytest.approx(err.tolist(), rel=1e-12)
    assert (out / "study.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Pareto" in capsys.readouterr().out


def test_an_interrupted_study_keeps_its_completed_variants(tmp_path):
    """The summary and one variant's folder removed (as a study killed while that variant
    ran leaves it): run again, only that variant runs, the table is the same."""
    f = _study(tmp_path, knobs={"safety_factor": [0.1, 0.3]})
    out = tmp_path / "out"
    first = run_study(f, out, workers=1, progress=False)
    runs = sorted(p for p in out.iterdir() if p.is_dir())
    kept = runs[0] / "results.h5"
    stamp = kept.stat().st_mtime_ns
    (out / "results.h5").unlink()
    for p in sorted(runs[1].rglob("*"), reverse=True):
        p.unlink() if p.is_file() else p.rmdir()
    runs[1].rmdir()
    again = run_study(f, out, workers=1, progress=False)
    assert kept.stat().st_mtime_ns == stamp  # not run again
    np.testing.assert_array_equal(again["time_series.kinetic_energy"], first["time_series.kinetic_energy"])
    with pytest.raises(InputError, match="exists"):
        run_study(f, out, workers=1, progress=False)


def test_pareto_front():
    cost = np.array([1.0, 2.0, 3.0, 2.0, np.nan])
    err = np.array([0.5, 0.1, 0.0, 0.3, 0.0])
    assert pareto(cost, err).tolist() == [True, True, True, False, False]


@pytest.mark.parametrize("over, words", [
    ({"knobs": {"safety_factor": []}}, ["safety_factor", "no values"]),
    ({"knobs": {"safety_factor": [0.1, 0.1]}}, ["repeats"]),
    ({"knobs": {}}, ["knobs"]),
    ({"outputs": []}, ["outputs"]),
    ({"reference": {"local_damping": 0.1}}, ["not a knob"]),
    ({"reference": {"safety_factor": 0.7}}, ["not one of"]),
    ({"knob": {"safety_factor": [0.1]}}, ["knob"]),
])
def test_bad_study_files_are_refused_naming_the_field(tmp_path, over, words):
    with pytest.raises(InputError) as err:
        load_study(_study(tmp_path, **over))
    for w in words:
        assert w in str(err.value)


def test_a_variant_the_scenario_refuses_is_named_before_anything_runs(tmp_path):
    f = _study(tmp_path, knobs={"safety_factor": [0.1, -1.0]})
    with pytest.raises(InputError, match=r"variant 1 .*safety_factor"):
        run_study(f, tmp_path / "out", workers=1, progress=False)
    assert not (tmp_path / "out").exists()
    f = _study(tmp_path, scenario="nowhere.yaml")
    with pytest.raises(InputError, match="not found"):
        run_study(f, tmp_path / "out2", workers=1, progress=False)


def test_an_output_no_run_has_is_named_with_the_ones_there_are(tmp_path, capsys):
    f = _study(tmp_path, knobs={"safety_factor": [0.3]}, outputs=["time_series/kinetc_energy"])
    assert main(["study", str(f), "--out", str(tmp_path / "out"), "--workers", "1",
                 "--no-progress"]) == 1
    text = capsys.readouterr().out
    assert "no run has time_series/kinetc_energy" in text and "time_series/kinetic_energy" in text


def test_the_shipped_studies_load_and_every_variant_validates(tmp_path):
    from dem_core.study import _jobs, load_study, variants

    root = Path(__file__).resolve().parents[1] / "scenarios" / "studies"
    files = sorted(root.glob("*.yaml"))
    assert files
    for f in files:
        study = load_study(f)
        jobs = _jobs(study, (f.parent / study.scenario).resolve(), tmp_path / f.stem)
        assert len(jobs) == len(variants(study)) > 1
        assert all("outputs.energy=true" in j.overrides for j in jobs)


def _two_stage_scene(tmp_path) -> Path:
    d = {"name": "settle_then_run", "groups": ["spheres", "walls"], "gravity": [0.0, 0.0, -9.81],
         "particles": [{"kind": "lattice", "group": "spheres", "counts": [3, 3, 2],
                        "spacing": 0.0125, "origin": [0.01, 0.01, 0.006], "radius": 0.005,
                        "jitter": 0.0005, "seed": 2, "density": 2650.0}],
         "boundaries": [{"type": "rigid_wall", "params": {"shape": "plane", "point": [0, 0, 0],
                                                          "normal": [0, 0, 1], "group": "walls"}}],
         "contacts": [{"type": "linear_elastic", "between": "all",
                       "params": {"normal_stiffness": 1e5, "shear_stiffness": 8.5e4,
                                  "friction_coefficient": 0.5}}],
         "stages": [{"name": "settle", "steps": 400}, {"name": "run", "steps": 300}],
         "outputs": {"record_every": 50, "checkpoint_every": 0}}
    f = tmp_path / "scene.yaml"
    f.write_text(yaml.safe_dump(d))
    return f


def test_a_study_from_a_stage_shares_the_earlier_stages_and_varies_the_rest(tmp_path):
    """from_stage: the first stage runs once (OUT/shared); both variants start from its
    end (their first record at the same step, its time after the fork's in the ratio of
    their steps: one scene, one critical step), and each runs its own stage with its own
    safety factor: the same 300 steps last 3x as long at 0.3 as at 0.1."""
    scene = _two_stage_scene(tmp_path)
    f = _study(tmp_path, scenario=str(scene), overrides=[], from_stage="run",
               knobs={"safety_factor": [0.1, 0.3]}, outputs=["time_series/kinetic_energy"],
               report=["final_time"])
    out = tmp_path / "out"
    table = run_study(f, out, workers=1, progress=False)
    # a reported column is shown, not compared
    assert "final_time" in table and "error_final_time" not in table
    np.testing.assert_array_equal(table["max_error"], table["error_time_series.kinetic_energy"])
    assert list(table["status"]) == ["completed", "completed"]
    with h5py.File(out / "shared" / "results.h5") as h:
        assert h["stages/stage"][()].tolist() == [b"settle"]
        t_fork = float(h["stages/time"][()][-1])
    starts, spans = [], []
    for run in sorted(p for p in out.iterdir() if p.is_dir() and p.name != "shared"):
        with h5py.File(run / "results.h5") as h:
            assert h["stages/stage"][()].tolist() == [b"run"]
            assert int(h["stages/steps"][()][0]) == 300
            starts.append((int(h["time_series/step"][()][0]),
                           float(h["time_series/time"][()][0]) - t_fork))
            spans.append(float(h["results/final_time"][()]) - t_fork)
            assert float(h["results/final_time"][()]) in table["final_time"]
    assert starts[0][0] == starts[1][0] > 400
    assert starts[1][1] / starts[0][1] == pytest.approx(3.0, rel=1e-9)
    assert spans[1] / spans[0] == pytest.approx(3.0, rel=1e-9)
    assert table["steps"].tolist() == [300.0, 300.0]  # the variants' own stages


@pytest.mark.parametrize("knob, words", [
    ("particles.0.radius", ["particles.0.radius", "shared stages"]),
    ("stages.0.steps", ["stages.0.steps", "shared stages"]),
    ("contacts.0.params.friction_coefficient", ["contacts.0", "shared stages"]),
])
def test_a_study_from_a_stage_refuses_knobs_that_build_the_shared_scene(tmp_path, knob, words):
    scene = _two_stage_scene(tmp_path)
    values = {"particles.0.radius": [0.004, 0.005], "stages.0.steps": [100, 200],
              "contacts.0.params.friction_coefficient": [0.3, 0.5]}[knob]
    f = _study(tmp_path, scenario=str(scene), overrides=[], from_stage="run",
               knobs={knob: values})
    with pytest.raises(InputError) as err:
        run_study(f, tmp_path / "out", workers=1, progress=False)
    for w in words:
        assert w in str(err.value)
    assert not (tmp_path / "out").exists()
    f = _study(tmp_path, scenario=str(scene), overrides=[], from_stage="settle",
               knobs={"safety_factor": [0.1, 0.3]})
    with pytest.raises(InputError, match="not a stage after the first"):
        run_study(f, tmp_path / "out", workers=1, progress=False)
    # a preset that sets a scene-building key among others is refused the same way
    f = _study(tmp_path, scenario=str(scene), overrides=[], from_stage="run",
               knobs={"res": ["a", "b"]},
               presets={"res": {"a": {"safety_factor": 0.1}, "b": {"safety_factor": 0.3, knob: values[1]}}})
    with pytest.raises(InputError) as err:
        run_study(f, tmp_path / "out", workers=1, progress=False)
    for w in words:
        assert w in str(err.value)


def test_a_preset_knob_sets_its_keys_and_a_curve_output_is_compared_by_its_rms(tmp_path):
    """A knob of named presets (each several scenario keys) and a curve output
    (time_series/kinetic_energy@time): every variant's scenario holds its preset's
    keys; the curve's column is the RMS deviation from the reference's curve, recomputed
    here from the two results files, and its error that over the reference's peak."""
    from dem_core.study import curve_deviation

    presets = {"fine": {"safety_factor": 0.02, "contacts.0.params.restitution_coefficient": 0.5},
               "coarse": {"safety_factor": 0.3, "contacts.0.params.restitution_coefficient": 0.5},
               "stiff": {"safety_factor": 0.3, "contacts.0.params.restitution_coefficient": 0.9}}
    f = _study(tmp_path, overrides=["outputs.record_every=1"], knobs={"model": ["fine", "coarse", "stiff"]},
               presets={"model": presets}, reference={"model": "fine"},
               outputs=["time_series/kinetic_energy@time"], report=["final_time"])
    out = tmp_path / "out"
    table = run_study(f, out, workers=1, progress=False)
    runs = sorted(p for p in out.iterdir() if p.is_dir())
    assert [json.loads(x) for x in table["model"]] == ["fine", "coarse", "stiff"]
    curves = []
    for r, name in zip(runs, ("fine", "coarse", "stiff"), strict=True):
        with h5py.File(r / "results.h5") as h:
            sc = yaml.safe_load(h.attrs["scenario"])
            assert sc["safety_factor"] == presets[name]["safety_factor"]
            assert sc["contacts"][0]["params"]["restitution_coefficient"] == \
                presets[name]["contacts.0.params.restitution_coefficient"]
            curves.append((h["time_series/time"][()], h["time_series/kinetic_energy"][()]))
    rms = table["rms.kinetic_energy@time"]
    assert rms[0] == 0.0 and table["error_rms.kinetic_energy@time"][0] == 0.0
    for k in (1, 2):  # recomputed: both curves on 200 points of the shared time range
        lo, hi = max(curves[0][0][0], curves[k][0][0]), min(curves[0][0][-1], curves[k][0][-1])
        t = np.linspace(lo, hi, 200)
        want = np.sqrt(np.mean((np.interp(t, *curves[k]) - np.interp(t, *curves[0])) ** 2))
        assert rms[k] == pytest.approx(want, rel=1e-12)
        assert table["error_rms.kinetic_energy@time"][k] == pytest.approx(
            want / np.abs(curves[0][1]).max(), rel=1e-12)
    # e = 0.9 keeps far more kinetic energy than the reference's 0.5: the larger deviation
    assert rms[2] > 10 * rms[1] > 0.0
    assert np.array_equal(table["max_error"], table["error_rms.kinetic_energy@time"])
    assert (out / "study_curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a curve that covers less than half of the reference's range is not compared
    x = np.linspace(0.0, 1.0, 11)
    assert np.isnan(curve_deviation((x, x), (x[:4], x[:4]))[0])
    assert curve_deviation((x, x), (x[:7], x[:7] + 0.1)) == pytest.approx((0.1, 0.1))


@pytest.mark.parametrize("over, words", [
    ({"presets": {"model": {"a": {"safety_factor": 0.1}}}}, ["presets.model", "not a knob"]),
    ({"knobs": {"model": ["a", "b"]}, "presets": {"model": {"a": {"safety_factor": 0.1}}}},
     ["knobs.model", "'b'", "not one of its presets", "a"]),
    ({"knobs": {"model": ["a"]}, "presets": {"model": {"a": {}}}}, ["presets.model.a", "sets no key"]),
    ({"outputs": ["kinetic_energy@time"]}, ["time_series/Y@X"]),
    ({"outputs": ["time_series/kinetic_energy@"]}, ["time_series/Y@X"]),
])
def test_bad_presets_and_curves_are_refused_naming_the_field(tmp_path, over, words):
    with pytest.raises(InputError) as err:
        load_study(_study(tmp_path, **over))
    for w in words:
        assert w in str(err.value), (w, str(err.value))


def test_a_variant_stopped_inside_its_first_stage_is_a_row_not_a_crash(tmp_path):
    """A variant that the monitor stops before its first stage ends (an overlap limit the
    impact passes at once) leaves a results file without stage records: the study still
    writes its table, that row with its status and no cost or outputs (NaN), the other
    row complete."""
    f = _study(tmp_path, knobs={"max_overlap_ratio": [0.5, 1e-4]},
               reference={"max_overlap_ratio": 0.5})
    t = run_study(f, tmp_path / "out", workers=1, progress=False)
    assert list(t["status"]) == ["completed", "blew_up"]
    assert np.isfinite(t["wall_s"][0]) and np.isnan(t["wall_s"][1])
    assert np.isnan(t["time_series.kinetic_energy"][1]) and np.isnan(t["max_error"][1])
    with h5py.File(tmp_path / "out" / "results.h5") as h:
        assert h.attrs["status"] == "partial"
        assert [s.decode() for s in h["study/status"][()]] == ["completed", "blew_up"]


def test_a_study_whose_reference_failed_writes_its_table_and_says_why(tmp_path, capsys):
    """The reference stopped by the monitor: the table and the PNG are still written, every
    error is NaN, and the study names the reference and its status."""
    f = _study(tmp_path, knobs={"max_overlap_ratio": [0.5, 1e-4]},
               reference={"max_overlap_ratio": 1e-4})
    t = run_study(f, tmp_path / "out", workers=1, progress=False)
    assert list(t["status"]) == ["completed", "blew_up"]
    assert np.isnan(t["max_error"]).all()
    assert (tmp_path / "out" / "study.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "the reference, variant 1" in capsys.readouterr().out
