"""HDF5 results: layout and units, never overwritten silently, valid after a kill
(and the temporaries a kill leaves removed by the next writer)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from dem_core.cli import main
from dem_core.io.results import ResultsWriter

ROOT = Path(__file__).resolve().parents[1]
DEPOSITION = ROOT / "scenarios" / "gravity_deposition.yaml"


def test_completed_run_writes_results_with_units(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([str(DEPOSITION), "--no-progress", "--out", str(out),
                 "--set", "stages.0.steps=1000", "--set", "outputs.record_every=100"]) == 0
    printed = capsys.readouterr().out
    assert "final_contacts" in printed and str(out / "results.h5") in printed
    with h5py.File(out / "results.h5") as f:
        assert f.attrs["status"] == "completed"
        assert "gravity_deposition" in f.attrs["scenario"]
        assert "numba" in f.attrs["versions"]
        ts = f["time_series"]
        assert ts["time"].attrs["units"] == "s" and ts["wall_force"].attrs["units"] == "N"
        assert list(ts["step"][()]) == list(range(100, 1001, 100))  # each step once
        assert ts["wall_force"].shape == (10, 5, 3)
        assert f["results/final_time"].attrs["units"] == "s"
        assert f["stages/stopped_by"][0].decode() == "steps"
    snaps = sorted((out / "snapshots").glob("*.h5"))
    with h5py.File(snaps[-1]) as s:
        assert s["position"].shape == (640, 3) and s["position"].attrs["units"] == "m"
        assert s.attrs["step"] == 1000
    # a second run into the same folder is refused, nothing is touched
    before = (out / "results.h5").stat().st_mtime_ns
    assert main([str(DEPOSITION), "--no-progress", "--out", str(out), "--set", "stages.0.steps=10"]) == 2
    assert "exists" in capsys.readouterr().err
    assert (out / "results.h5").stat().st_mtime_ns == before


LONG = ["--set", "stages.0.unbalanced_force_ratio=1e-30", "--set", "outputs.record_every=20",
        "--set", "outputs.flush_seconds=0.05"]


def _start(out: Path, steps: int = 100_000_000):
    cmd = [sys.executable, "-m", "dem_core.cli", str(DEPOSITION), "--no-progress", "--out", str(out),
           "--set", f"stages.0.steps={steps}"] + LONG
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            with h5py.File(out / "results.h5") as f:
                if len(f["time_series/step"]) > 3:
                    return proc
        except (OSError, KeyError):
            pass
        time.sleep(0.2)
    proc.kill()
    pytest.fail("the run never wrote its time series")


def test_killed_run_leaves_a_valid_file(tmp_path):
    out = tmp_path / "killed"
    proc = _start(out)
    time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    with h5py.File(out / "results.h5") as f:  # opens: never a half-written file
        assert f.attrs["status"] == "running"
        assert len(f["time_series/time"]) > 3
    # a kill in the middle of a write may leave its temporary (never read, named so) ...
    left = [p.name for p in out.rglob("*") if p.is_file()]
    assert all(n.endswith((".h5", ".h5.tmp")) or n == ".demrun.lock" for n in left), left
    # ... which the next writer into the folder removes, whatever was left
    (out / "results.h5.tmp").write_bytes(b"")
    (out / "snapshots").mkdir(exist_ok=True)
    (out / "snapshots" / "snapshot_0000000001.h5.tmp").write_bytes(b"\0" * 10)
    ResultsWriter.resume(out)
    assert not list(out.rglob("*.tmp"))
    with h5py.File(out / "results.h5") as f:
        assert len(f["time_series/time"]) > 3


def test_sigterm_stops_cleanly_and_says_so(tmp_path):
    out = tmp_path / "termed"
    proc = _start(out)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "terminated (SIGTERM)" in err and str(out) in err
    with h5py.File(out / "results.h5") as f:
        assert f.attrs["status"] == "interrupted"
        assert "SIGTERM" in f.attrs["message"]
    assert list((out / "snapshots").glob("*.h5"))


@pytest.mark.parametrize("workers", [1, 2])
def test_sweep_runs_independent_scenes_through_the_executor(tmp_path, workers, capsys):
    out = tmp_path / "sweep"
    assert main([str(DEPOSITION), "--out", str(out), "--workers", str(workers),
                 "--set", "stages.0.steps=300",
                 "--sweep", "contacts.0.params.friction_coefficient=0.2,0.6"]) == 0
    for k, mu in enumerate(("0.2", "0.6")):
        with h5py.File(out / f"{k:02d}_contacts.0.params.friction_coefficient={mu}" / "results.h5") as f:
            assert f.attrs["status"] == "completed"
            assert f"friction_coefficient: {mu}" in f.attrs["scenario"]
    with h5py.File(out / "results.h5") as f:  # the summary, with links to each run
        assert f.attrs["status"] == "completed"
        assert f["sweep/values"][()].tolist() == [0.2, 0.6]
        assert f["sweep/values"].attrs["key"] == "contacts.0.params.friction_coefficient"
        t = f["results/final_time"][()]
        assert t.shape == (2,) and np.all(t > 0)
        assert f["results/final_time_mean"][()] == pytest.approx(t.mean())
        assert f["runs/01"].attrs["status"] == "completed"
        assert "friction_coefficient: 0.6" in f["runs/01"].attrs["scenario"]


def test_sweep_checks_every_value_first(tmp_path, capsys):
    assert main([str(DEPOSITION), "--out", str(tmp_path / "s"),
                 "--sweep", "contacts.0.params.friction_coefficient=0.2,-1"]) == 2
    assert "=-1" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def _assert_same_final_state(a: Path, b: Path, steps: int) -> None:
    last = f"snapshot_{steps:010d}.h5"
    with h5py.File(a / "snapshots" / last) as fa, h5py.File(b / "snapshots" / last) as fb:
        for name in ("position", "velocity", "orientation"):
            assert np.array_equal(fa[name][()], fb[name][()]), name


def test_restart_gives_the_uninterrupted_numbers_bit_for_bit(tmp_path, capsys):
    """Stopped by SIGTERM mid-run and continued with --restart, the run ends in exactly the
    state of an uninterrupted one (contact history and order, neighbour-list references,
    walls and statistics are all in the checkpoint)."""
    steps = 8000
    a, b = tmp_path / "a", tmp_path / "b"
    assert main([str(DEPOSITION), "--no-progress", "--out", str(a),
                 "--set", f"stages.0.steps={steps}"] + LONG) == 0
    proc = _start(b, steps)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "demrun --restart" in err
    with h5py.File(b / "checkpoint.h5") as f:
        stopped_at = int(f.attrs["step_count"])
    assert 0 < stopped_at < steps
    assert main(["--restart", str(b / "checkpoint.h5"), "--no-progress"]) == 0
    _assert_same_final_state(a, b, steps)
    with h5py.File(a / "results.h5") as fa, h5py.File(b / "results.h5") as fb:
        assert fb.attrs["status"] == "completed"
        for name in ("final_time", "final_unbalanced_force_ratio", "final_contacts"):
            assert fa["results"][name][()] == fb["results"][name][()]


def test_killed_run_restarts_from_its_last_checkpoint_bit_for_bit(tmp_path):
    steps = 8000
    a, b = tmp_path / "a", tmp_path / "b"
    every = ["--set", "outputs.checkpoint_every=1000"]
    assert main([str(DEPOSITION), "--no-progress", "--out", str(a),
                 "--set", f"stages.0.steps={steps}"] + LONG + every) == 0
    cmd = [sys.executable, "-m", "dem_core.cli", str(DEPOSITION), "--no-progress", "--out", str(b),
           "--set", f"stages.0.steps={steps}"] + LONG + every
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (b / "checkpoint.h5").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    with h5py.File(b / "checkpoint.h5") as f:  # the last complete one
        at = int(f.attrs["step_count"])
    if at >= steps:
        pytest.skip("the run finished before it could be killed")
    assert main(["--restart", str(b / "checkpoint.h5"), "--no-progress"]) == 0
    _assert_same_final_state(a, b, steps)
    with h5py.File(a / "results.h5") as fa, h5py.File(b / "results.h5") as fb:
        ta, tb = fa["time_series/step"][()], fb["time_series/step"][()]
        assert np.all(np.diff(tb) > 0)  # no record twice, none going back
        assert np.array_equal(fa["time_series/kinetic_energy"][()][-5:],
                              fb["time_series/kinetic_energy"][()][-5:])
        assert ta[-1] == tb[-1] == steps


def test_every_output_file_records_the_versions_that_shape_its_numbers(tmp_path):
    """results.h5, snapshots, checkpoints, clump templates and shape_indices.h5 each
    carry the versions of this package, Python and numpy, numba, llvmlite, scipy,
    trimesh, h5py, pydantic and pyyaml."""
    import json
    import shutil

    from dem_core.shapes.clump import load_template, save_template

    out = tmp_path / "run"
    assert main([str(DEPOSITION), "--no-progress", "--out", str(out), "--set", "stages.0.steps=40",
                 "--set", "outputs.checkpoint_every=20"]) == 0
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    shutil.copy(ROOT / "tests" / "data" / "stones" / "low_res_AAA.ply", meshes)
    assert main(["shapes", str(meshes), "--out", str(tmp_path / "shapes"), "--no-progress"]) == 0
    t = save_template(load_template(ROOT / "scenarios" / "templates" / "low_res_AAA.clump.h5"),
                      tmp_path / "t.clump.h5")
    files = [out / "results.h5", out / "checkpoint.h5", *sorted((out / "snapshots").glob("*.h5")),
             t, tmp_path / "shapes" / "shape_indices.h5"]
    for path in files:
        with h5py.File(path) as f:
            v = json.loads(f.attrs["versions"])
        for name in ("dem_geomech", "python", "numpy", "numba", "llvmlite", "scipy", "trimesh",
                     "h5py", "pydantic", "pyyaml"):
            assert v[name] and v[name] != "not installed", (path, name)


def test_sphere_orientations_off_leave_nan_in_the_snapshots_and_the_motion_as_it_was(tmp_path):
    """``outputs.sphere_orientations: false`` on a deposition of spheres: the snapshots'
    orientations and principal axes are NaN (not integrated, so not known), every other
    field equals the run that integrates them, bit for bit."""
    got = {}
    for flag in ("true", "false"):
        out = tmp_path / flag
        assert main([str(DEPOSITION), "--no-progress", "--out", str(out),
                     "--set", "stages.0.steps=600", "--set", f"outputs.sphere_orientations={flag}"]) == 0
        (snap,) = sorted((out / "snapshots").glob("*.h5"))[-1:]
        with h5py.File(snap) as f:
            got[flag] = {k: f[k][()] for k in ("orientation", "body_axes", "position", "velocity")}
    assert np.all(np.isfinite(got["true"]["orientation"]))
    assert np.all(np.isnan(got["false"]["orientation"])) and np.all(np.isnan(got["false"]["body_axes"]))
    for k in ("position", "velocity"):
        np.testing.assert_array_equal(got["true"][k], got["false"][k])
