"""Nothing a run computed is lost: kills at random moments, restarts, a folder held by a
live run, a corrupt checkpoint, a results file that cannot be written.

"Nothing lost" is counted in full: every record of every time-series column, every
stage row, every result and every snapshot file, compared bit for bit with an
uninterrupted run on the same machine.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from dem_core.cli import main

ROOT = Path(__file__).resolve().parents[1]
DEPOSITION = ROOT / "scenarios" / "gravity_deposition.yaml"
STEPS = 12000
#: results are flushed only when a checkpoint is written or the run ends (flush_seconds
#: far longer than the run): a record can only survive a kill through the checkpoint's flush
SETTINGS = [f"stages.0.steps={STEPS}", "stages.0.unbalanced_force_ratio=1e-30",
            "outputs.record_every=20", "outputs.snapshot_every=1000",
            "outputs.checkpoint_every=500", "outputs.flush_seconds=1e6"]


def _args(out: Path, restart: bool = False) -> list[str]:
    if restart:
        return ["--restart", str(out / "checkpoint.h5"), "--no-progress"]
    args = [str(DEPOSITION), "--no-progress", "--out", str(out), "--overwrite"]
    for s in SETTINGS:
        args += ["--set", s]
    return args


def _everything(out: Path) -> dict:
    """Every dataset of results.h5 and of every snapshot, by name."""
    got = {}
    with h5py.File(out / "results.h5") as f:
        got["status"] = f.attrs["status"]
        f.visititems(lambda name, obj: got.__setitem__(f"results.h5/{name}", obj[()])
                     if isinstance(obj, h5py.Dataset) else None)
    for snap in sorted((out / "snapshots").glob("*.h5")):
        with h5py.File(snap) as f:
            f.visititems(lambda name, obj, s=snap.name: got.__setitem__(f"{s}/{name}", obj[()])
                         if isinstance(obj, h5py.Dataset) else None)
    return got


def _assert_same(reference: dict, got: dict) -> None:
    assert sorted(got) == sorted(reference)  # every dataset of every file, no more, no less
    for key, value in reference.items():
        if key.endswith("stages/wall_s"):
            continue  # wall time of a stage: the one number that differs between runs
        if np.asarray(value).dtype.kind == "f":  # arrays and scalars: NaN equals NaN
            assert np.array_equal(got[key], value, equal_nan=True), key
        else:
            assert np.array_equal(got[key], value), key


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "run"
    assert main(_args(out)) == 0
    return _everything(out)


def _kill_at_random(cmd: list[str], out: Path, rng: random.Random) -> int | None:
    """Start ``cmd``, SIGKILL it at a random moment once it has started writing; returns
    the exit code if it ended first."""
    proc = subprocess.Popen([sys.executable, "-m", "dem_core.cli", *cmd],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    lock = out / ".demrun.lock"  # the run holds it (its process id inside) once it has built

    def holding():
        try:
            return f"process {proc.pid} " in lock.read_text()
        except OSError:
            return False

    while not holding() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(rng.uniform(0.0, 0.6))
    if proc.poll() is not None:
        return proc.returncode
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    return None


def _killed_until_done(out: Path, rng: random.Random, rounds: int = 12) -> int:
    """Kill and continue until the run completes; returns the number of kills."""
    kills = 0
    for _ in range(rounds):
        restart = (out / "checkpoint.h5").exists()
        code = _kill_at_random(_args(out, restart), out, rng)
        if code is not None:
            assert code == 0
            break
        kills += 1
        with h5py.File(out / "results.h5") as f:  # never a half-written file
            steps = f["time_series/step"][()]
            status = f.attrs["status"]
        if status == "completed":  # killed on its way out: everything was written
            break
        assert status == "running"
        if (out / "checkpoint.h5").exists():
            with h5py.File(out / "checkpoint.h5") as f:
                at = int(f.attrs["step_count"])
            # every record up to the checkpoint is already in the results file
            assert np.array_equal(steps[steps <= at], np.arange(20, at + 1, 20))
    else:
        assert main(_args(out, restart=(out / "checkpoint.h5").exists())) == 0
    return kills


@pytest.mark.slow  # 22 s; test_many_random_kills is its long form, and the default suite
# keeps the deterministic kills (the stage end here, the checkpoint in test_results_io)
def test_random_kills_lose_no_record_and_end_bit_for_bit(tmp_path, reference):
    """Killed at random moments (SIGKILL: no handler runs) and continued from the last
    checkpoint each time (from the start when no checkpoint was written yet), the run
    ends with every record, stage, result and snapshot of an uninterrupted run."""
    kills = _killed_until_done(tmp_path / "killed", random.Random(20261222))
    assert kills >= 1
    _assert_same(reference, _everything(tmp_path / "killed"))


@pytest.mark.slow
def test_many_random_kills(tmp_path, reference):
    """The same, over independent series of kills until at least 22 kills were made."""
    rng = random.Random(7)
    total, series = 0, 0
    while total < 22:
        out = tmp_path / f"series{series}"
        total += _killed_until_done(out, rng)
        _assert_same(reference, _everything(out))
        series += 1


def test_a_kill_after_a_stage_ended_but_before_its_run_did_keeps_one_row_per_stage(tmp_path,
                                                                                    reference):
    """The last checkpoint falls on a stage's last step; the process dies after that
    stage's row is in results.h5 but before the run is marked completed.  Continued
    from that checkpoint, the stage's row is written once, not twice."""
    out = tmp_path / "run"
    assert main(_args(out)) == 0  # the checkpoint is at step 12000, the stage's end
    with h5py.File(out / "checkpoint.h5") as f:
        assert int(f.attrs["step_count"]) == STEPS
    with h5py.File(out / "results.h5", "r+") as f:  # what a SIGKILL at that moment leaves
        f.attrs["status"] = "running"
        del f["results"]
    assert main(_args(out, restart=True)) == 0
    _assert_same(reference, _everything(out))


def test_restart_refuses_a_completed_run_and_a_corrupt_checkpoint_touches_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(_args(out)) == 0
    before = (out / "results.h5").read_bytes()
    assert main(_args(out, restart=True)) == 2
    err = capsys.readouterr().err
    assert "completed" in err and "--overwrite" in err and "Traceback" not in err
    # a damaged checkpoint: refused by name before anything is written
    data = (out / "checkpoint.h5").read_bytes()
    (out / "checkpoint.h5").write_bytes(data[: len(data) // 2])
    assert main(_args(out, restart=True) + ["--overwrite"]) == 2
    err = capsys.readouterr().err
    assert str(out / "checkpoint.h5") in err and "cut short" in err and "Traceback" not in err
    assert (out / "results.h5").read_bytes() == before


def test_a_folder_held_by_a_live_run_is_refused_even_with_overwrite(tmp_path, capsys):
    out = tmp_path / "live"
    cmd = [str(DEPOSITION), "--no-progress", "--out", str(out), "--set", "stages.0.steps=100000000",
           "--set", "stages.0.unbalanced_force_ratio=1e-30", "--set", "outputs.checkpoint_every=200"]
    proc = subprocess.Popen([sys.executable, "-m", "dem_core.cli", *cmd],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "checkpoint.h5").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (out / "checkpoint.h5").exists()
        assert main(cmd + ["--overwrite"]) == 2
        err = capsys.readouterr().err
        assert "another demrun" in err and f"process {proc.pid}" in err
        assert (out / "checkpoint.h5").exists()  # nothing of the live run was deleted
        assert main(["--restart", str(out / "checkpoint.h5"), "--no-progress"]) == 2
        assert "another demrun" in capsys.readouterr().err
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    # the kernel released the dead run's lock: the folder can be taken over
    assert main(cmd[:-6] + ["--set", "stages.0.steps=50", "--overwrite"]) == 0


def test_a_results_file_that_cannot_be_written_is_left_valid_and_marked_failed(tmp_path, monkeypatch,
                                                                                capsys):
    from dem_core.io import results

    real = results.atomic_h5
    calls = {"n": 0}

    def disk_full_after_two(path, fill):
        calls["n"] += 1
        if path.name == "results.h5" and calls["n"] > 2:
            raise OSError(28, "No space left on device")
        real(path, fill)

    monkeypatch.setattr(results, "atomic_h5", disk_full_after_two)
    out = tmp_path / "full"
    args = [str(DEPOSITION), "--no-progress", "--out", str(out), "--set", "stages.0.steps=3000",
            "--set", "outputs.checkpoint_every=1000"]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "No space left on device" in err and "Traceback" not in err
    with h5py.File(out / "results.h5") as f:  # the last complete version, marked
        assert f.attrs["status"] == "failed"
        assert "No space left on device" in f.attrs["message"]
        assert len(f["time_series/step"]) > 0
    # no checkpoint was written past the last records that reached the file
    with h5py.File(out / "checkpoint.h5") as c, h5py.File(out / "results.h5") as f:
        assert int(c.attrs["step_count"]) <= int(f["time_series/step"][-1])


def test_a_plugin_column_that_changes_length_keeps_every_record(tmp_path, capsys):
    """A boundary whose series changes length between records (a wall added or removed)
    is stored as one column padded with NaN: every record is kept, each row holds the
    values offered at that record, and the run completes."""
    import copy

    import yaml

    from dem_core.runner import run_scenario
    from dem_core.scenario.run import Run

    original = Run.series

    def value(step):
        return np.arange(1.0, 2.0 + (step // 100) % 3)  # 1, 2 or 3 entries

    def ragged(self):
        return {**original(self), "ragged": (value(self.sim.step_count), "1")}

    d = yaml.safe_load(DEPOSITION.read_text())
    d = copy.deepcopy(d)
    d["stages"][0] = {"name": "s", "steps": 2000}
    d["outputs"] = {"record_every": 100, "flush_seconds": 0.001}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    Run.series = ragged
    try:
        r = run_scenario(f, out=tmp_path / "out", progress=False)
    finally:
        Run.series = original
    assert r.status == "completed" and r.exit_code == 0
    with h5py.File(tmp_path / "out" / "results.h5") as h:
        assert h.attrs["status"] == "completed"
        col = h["time_series/ragged"][()]
        steps = h["time_series/step"][()]
    assert list(steps) == list(range(100, 2001, 100)) and len(col) == len(steps)
    assert col.shape[1] == 3
    for row, step in zip(col, steps):
        v = value(step)
        assert np.array_equal(row[:len(v)], v) and np.all(np.isnan(row[len(v):]))


def test_the_lock_file_is_removed_when_a_run_ends(tmp_path):
    out = tmp_path / "r"
    assert main([str(DEPOSITION), "--no-progress", "--out", str(out), "--set", "stages.0.steps=20"]) == 0
    assert not (out / ".demrun.lock").exists()
    shutil.rmtree(out)
    assert not os.path.exists(out)
