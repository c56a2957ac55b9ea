"""Executors: every registered engine maps in order; a sweep on a Dask LocalCluster (two
workers) writes the same files, bit for bit, as the local process pool; a worker killed
in the middle of a run loses nothing (its run continues from its last checkpoint on a
new worker, and the summary says so); a process pool that loses a worker does the same.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from dem_core import registry
from dem_core.batch import RunJob
from dem_core.errors import InputError
from dem_core.executor import get_executor
from dem_core.scenario.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]
DEPOSITION = ROOT / "scenarios" / "gravity_deposition.yaml"
KEY = "contacts.0.params.friction_coefficient"
VALUES = [0.3, 0.5]
#: about 2 s a run on one core: long enough to be killed after its first checkpoint
SETTINGS = ["stages.0.steps=8000", "stages.0.unbalanced_force_ratio=1e-30",
            "outputs.record_every=100", "outputs.snapshot_every=5000",
            "outputs.checkpoint_every=1000", "outputs.flush_seconds=1e6"]


def _files(out: Path) -> dict:
    """Every dataset of every results file and snapshot under ``out``, by path (the wall
    time of a stage, the one number that differs between runs, left out)."""
    got = {}
    for path in sorted(out.rglob("*.h5")):
        if path.name == "checkpoint.h5":
            continue
        rel = str(path.relative_to(out))
        with h5py.File(path) as f:
            got[f"{rel}:status"] = f.attrs.get("status", "")

            def keep(name, obj, rel=rel):
                if isinstance(obj, h5py.Dataset) and not name.endswith("stages/wall_s"):
                    got[f"{rel}/{name}"] = obj[()]

            f.visititems(keep)
    return got


def _assert_same_files(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for k, v in a.items():
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            assert np.array_equal(v, b[k], equal_nan=True), k
        else:
            assert np.array_equal(v, b[k]), k


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels(tmp_path_factory):
    """The scene's kernels compiled here first, once: the worker processes spawned below
    then load them from the on-disk cache instead of each compiling them on a cold one."""
    from dem_core.runner import run_scenario

    out = tmp_path_factory.mktemp("warm") / "run"
    assert run_scenario(DEPOSITION, out=out, overrides=SETTINGS[1:] + ["stages.0.steps=10"],
                        progress=False, echo=None).ok


@pytest.fixture(scope="module")
def dask_executor():
    pytest.importorskip("dask.distributed")
    ex = get_executor("dask", workers=2, scheduler="local")
    yield ex
    ex.close()


@pytest.fixture(scope="module")
def pool_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("pool") / "sweep"
    assert run_sweep(str(DEPOSITION), KEY, VALUES, SETTINGS, out, workers=2,
                     executor="processes", progress=False) == 0
    return _files(out)


def test_every_registered_executor_maps_in_order(dask_executor):
    names = registry.names("executor")
    assert {"serial", "processes", "dask"} <= set(names)
    for name in names:
        ex = dask_executor if name == "dask" else get_executor(name, workers=2)
        ticks = []
        assert ex.map(abs, [-3, 1, -2, 5], progress=lambda: ticks.append(1)) == [3, 1, 2, 5]
        assert len(ticks) == 4 and ex.name == name
        if ex is not dask_executor:
            ex.close()


def test_an_unknown_executor_or_a_bad_scheduler_is_refused_by_name():
    with pytest.raises(InputError, match="no executor plugin named 'slurm'.*dask"):
        get_executor("slurm")
    with pytest.raises(InputError, match="processes executor takes no scheduler"):
        get_executor("processes", scheduler="tcp://localhost:1")


def test_a_dask_sweep_equals_the_process_pool_bit_for_bit(tmp_path, dask_executor, pool_sweep):
    out = tmp_path / "sweep"
    assert run_sweep(str(DEPOSITION), KEY, VALUES, SETTINGS, out, executor=dask_executor,
                     progress=False) == 0
    _assert_same_files(pool_sweep, _files(out))


def _kill_one_worker_after_its_checkpoint(pids_of_running, jobs, stop):
    """Wait for every job's first checkpoint, then SIGKILL one worker running a job."""
    deadline = time.monotonic() + 120
    while not stop.is_set() and time.monotonic() < deadline:
        if all((Path(j.out) / "checkpoint.h5").exists() for j in jobs):
            pids = pids_of_running()
            if pids:
                os.kill(pids[0], signal.SIGKILL)
                return
        time.sleep(0.02)


def test_a_killed_dask_worker_continues_from_its_checkpoint_and_nothing_is_lost(
        tmp_path, dask_executor, pool_sweep, capsys):
    client = dask_executor.client
    out = tmp_path / "sweep"
    jobs = [RunJob(str(DEPOSITION), str(out / d), tuple(SETTINGS) + ("sweep=null", f"{KEY}={v}"))
            for d, v in zip(("00_" + KEY + "=0.3", "01_" + KEY + "=0.5"), VALUES, strict=True)]

    def pids_of_running():
        busy = [addr for addr, keys in client.processing().items() if keys]
        return list(client.run(os.getpid, workers=busy).values()) if busy else []

    stop = threading.Event()
    killer = threading.Thread(target=_kill_one_worker_after_its_checkpoint,
                              args=(pids_of_running, jobs, stop))
    killer.start()
    try:
        assert run_sweep(str(DEPOSITION), KEY, VALUES, SETTINGS, out, executor=dask_executor,
                         progress=False) == 0
    finally:
        stop.set()
        killer.join()
    printed = capsys.readouterr().out
    assert "continued from its checkpoint at step" in printed
    with h5py.File(out / "results.h5") as f:
        assert f.attrs["status"] == "completed"
        assert "continued from its checkpoint at step" in f.attrs["message"]
    _assert_same_files(pool_sweep, _files(out))
    # the retried run's log has both attempts
    logs = [(Path(j.out) / "demrun.log").read_text() for j in jobs]
    assert any(log.count("--- ") == 2 and "continuing from" in log for log in logs)


def _die_in_the_middle(job: RunJob):
    """A job whose first attempt kills its own worker process after its first checkpoint."""
    from dem_core.batch import run_job

    marker = Path(job.out) / "died-once"
    if not marker.exists():
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text("")

        def watch():
            while not (Path(job.out) / "checkpoint.h5").exists():
                time.sleep(0.01)
            os.kill(os.getpid(), signal.SIGKILL)

        threading.Thread(target=watch, daemon=True).start()
    return run_job(job)


@pytest.mark.slow  # 8 s; the dask worker killed above is the default suite's case
def test_a_process_pool_that_loses_a_worker_resubmits_and_the_run_continues(tmp_path):
    job = RunJob(str(DEPOSITION), str(tmp_path / "r"), tuple(SETTINGS[:1]) + (
        "stages.0.unbalanced_force_ratio=1e-30", "outputs.checkpoint_every=1000"))
    ex = get_executor("processes", workers=1)
    try:
        (outcome,) = ex.map(_die_in_the_middle, [job])
    finally:
        ex.close()
    assert outcome.ok and outcome.continued_from is not None and outcome.continued_from >= 1000
