"""Many independent runs: the jobs of a sweep, a calibration batch, a study or the
confining pressures of a triaxial, each a whole :func:`dem_core.runner.run_scenario`.

A :class:`RunJob` is plain data (a scenario path, an output folder, overrides), so any
executor can ship it to another process or machine; :func:`run_job` runs it there and
returns a :class:`JobOutcome`, never raises.  A job is *resumable*: run again in the same
folder (an executor's retry after a lost worker, or the user running an interrupted
sweep again) it

* keeps a run that completed with the same scenario (the stored text of ``results.h5``
  equals this job's: every default and override the same) and runs nothing;
* continues from ``OUT/checkpoint.h5`` when an earlier attempt stopped (killed, lost
  with its worker, interrupted) and the checkpoint holds the same scenario; the outcome
  says from which step (``continued_from``);
* otherwise starts afresh, replacing what the folder holds.

The caller clears the folders it wants run afresh (:func:`clear_run_folder`) *before* it
submits: a retry must find the checkpoint of its own first attempt.  What a job prints
goes to ``OUT/demrun.log`` (appended, one header line per attempt).
"""

from __future__ import annotations

import contextlib
import datetime
import os
import shutil
import socket
import sys
from dataclasses import dataclass
from pathlib import Path

from dem_core.errors import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, InputError


@dataclass(frozen=True)
class RunJob:
    """One run: ``scenario`` file, ``out`` folder, ``KEY.PATH=VALUE`` ``overrides``;
    ``stop_before``: end before that stage; ``fork``: start from that checkpoint of the
    earlier stages (see :func:`dem_core.runner.run_scenario`)."""

    scenario: str
    out: str
    overrides: tuple[str, ...] = ()
    stop_before: str | None = None
    fork: str | None = None


@dataclass(frozen=True)
class JobOutcome:
    """How a job ended. ``status``: ``completed``, ``interrupted``, ``blew_up``,
    ``failed`` or ``bad_input``; ``continued_from``: the checkpoint step an earlier
    attempt left and this one continued from (``None``: started afresh or kept);
    ``kept``: a completed run of the same scenario was found and nothing ran."""

    out: str
    status: str
    exit_code: int
    message: str = ""
    continued_from: int | None = None
    kept: bool = False

    @property
    def ok(self) -> bool:
        return self.status == "completed"

    def describe(self) -> str:
        """One line for a batch's summary."""
        if self.kept:
            how = "kept (completed earlier with the same scenario)"
        elif self.ok:
            how = "ok"
        else:
            how = f"{self.status} (exit {self.exit_code}), see {Path(self.out) / 'demrun.log'}"
        if self.continued_from is not None:
            how += f"; continued from its checkpoint at step {self.continued_from} (an earlier " \
                   "attempt stopped)"
        return how


def clear_run_folder(out: str | Path) -> None:
    """Remove what a run wrote in ``out`` (results, checkpoint, snapshots, log), so the
    next job there starts afresh; refuses a folder a live run holds."""
    from dem_core.runner import OutputLock

    out = Path(out)
    if not out.exists():
        return
    with OutputLock(out):  # raises InputError, naming the holder, while another run writes
        for name in ("results.h5", "checkpoint.h5", "demrun.log"):
            (out / name).unlink(missing_ok=True)
        shutil.rmtree(out / "snapshots", ignore_errors=True)


def run_job(job: RunJob) -> JobOutcome:
    """Run (or continue, or keep) one job; see the module doc.  Never raises: a bug in a
    run is reported in the outcome and in ``OUT/demrun.log``."""
    out = Path(job.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        log = open(out / "demrun.log", "a", encoding="utf-8")  # noqa: SIM115 - closed below
    except OSError as exc:
        return JobOutcome(str(out), "failed", EXIT_FAILED, f"{out}: {exc.strerror or exc}")
    with log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        print(f"--- {datetime.datetime.now().isoformat(timespec='seconds')}: process "
              f"{os.getpid()} on {socket.gethostname()}: {job.scenario} "
              f"{' '.join(job.overrides)}", flush=True)
        try:
            return _run_job(job, out)
        except InputError as exc:
            print(f"demrun: {exc}", file=sys.stderr)
            return JobOutcome(str(out), "bad_input", EXIT_BAD_INPUT, str(exc))
        except Exception as exc:  # noqa: BLE001 - a worker must report, not take the pool down
            import traceback

            traceback.print_exc()
            return JobOutcome(str(out), "failed", EXIT_FAILED, f"{type(exc).__name__}: {exc}")


def _run_job(job: RunJob, out: Path) -> JobOutcome:
    import h5py

    from dem_core.io.checkpoint import inspect
    from dem_core.runner import results_status, run_scenario, scenario_text
    from dem_core.scenario import check_file

    sc, _ = check_file(job.scenario, list(job.overrides))
    text = scenario_text(sc)
    results = out / "results.h5"
    status = results_status(results)
    if status == "completed":
        with h5py.File(results, "r") as f:
            if str(f.attrs.get("scenario", "")) == text:
                print(f"kept: {results} completed with the same scenario")
                return JobOutcome(str(out), "completed", EXIT_OK, kept=True)
    checkpoint = out / "checkpoint.h5"
    if status in ("running", "interrupted") and checkpoint.exists():
        try:
            info = inspect(checkpoint)
        except InputError as exc:
            print(f"not continued: {exc}")
            info = None
        if info is not None and info.scenario == text:
            print(f"continuing from {checkpoint} (step {info.step})")
            r = run_scenario(restart=checkpoint, out=out, progress=False)
            return JobOutcome(str(out), r.status, r.exit_code, r.message, continued_from=info.step)
    r = run_scenario(job.scenario, out=out, overrides=list(job.overrides), overwrite=True,
                     progress=False, fork=job.fork, stop_before=job.stop_before)
    return JobOutcome(str(out), r.status, r.exit_code, r.message)


def run_batch(jobs: list[RunJob], executor, label: str = "runs", progress: bool = True,
              leave: bool = True) -> list[JobOutcome]:
    """Every job through ``executor`` (see :mod:`dem_core.executor`), with a progress bar
    counting finished runs; outcomes in the order of ``jobs``."""
    from dem_core.progress import progress_bar

    bar = progress_bar(len(jobs), label, "run", progress, leave=leave)
    try:
        return list(executor.map(run_job, jobs, progress=bar.update))
    finally:
        bar.close()
