"""Run one scenario to its end: the run API that ``demrun`` and every batch use.

:func:`run_scenario` validates the scenario (every check that needs no simulation, then
those that need the built scene), takes the output folder, runs the stages and writes
``OUT/results.h5``, snapshots and checkpoints; it returns a :class:`RunResult`.  Bad
input raises :class:`dem_core.errors.InputError` before any file is written.

Order of a run (the step order itself is :class:`dem_core.Simulation`'s docstring):

1. the scenario is loaded and validated, its particle files and templates read, the scene
   built (overlaps, contact coverage and time step checked); for a restart, the
   checkpoint is checked whole first, then the scene is built and restored;
2. the output folder is locked (``OUT/.demrun.lock`` holds the process id; a second run
   into the same folder, ``--overwrite`` included, is refused while the first lives);
   an existing ``results.h5`` is never replaced without ``overwrite``;
3. each stage applies its changes (gravity, contact parameters, boundaries; a stiffer
   contact re-checks the time step), then runs in chunks of steps; after each chunk:
   a stop request (Ctrl-C, SIGTERM) ends the run on that step boundary, a time-series
   record is made every ``outputs.record_every`` steps, a snapshot every
   ``outputs.snapshot_every`` (or the stage's ``snapshot_every``), then the stage's stop
   criteria are checked (``unbalanced_force_ratio``, the protocol's criterion every ``check_every`` steps,
   which may change the scene: a servo's correction), then a checkpoint is written
   every ``outputs.checkpoint_every`` (after the criterion, so that a restart calls it
   next where the run would have);
4. a checkpoint is written only after every record up to its step is in ``results.h5``
   (the results file is flushed first), so a run killed at any moment continues from
   the checkpoint with a complete time series;
5. the end: ``completed`` (exit 0) with the protocol's results; ``interrupted`` (130:
   record, snapshot, checkpoint, and how to continue); ``blew_up`` (3: the monitor's
   reason, the state at detection, the last checkpoint kept); ``failed`` (1: a file
   could not be written, or a stage could not be applied; the reason in the file).

Signal handlers are installed only in the main thread (a run in a worker thread is
stopped by its executor instead).
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

from dem_core.errors import (
    EXIT_BAD_INPUT,
    EXIT_BLEW_UP,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    InputError,
)
from dem_core.io.paths import check_output_folder


@dataclass
class RunResult:
    """What a run left: its status, exit code, folder and headline results."""

    status: str  # completed, interrupted, blew_up, failed
    exit_code: int
    out_dir: Path
    results: dict = field(default_factory=dict)  # {name: (value, units)}
    stages: list = field(default_factory=list)  # one summary dict per finished stage
    message: str = ""

    @property
    def path(self) -> Path:
        """``OUT/results.h5``."""
        return self.out_dir / "results.h5"

    @property
    def ok(self) -> bool:
        return self.status == "completed"

    def value(self, name: str):
        """The headline result ``name`` (``/results/NAME``); KeyError names the others."""
        try:
            return self.results[name][0]
        except KeyError:
            raise KeyError(f"no result {name!r} in {self.path}; results: "
                           f"{', '.join(sorted(self.results)) or 'none'} (status {self.status})"
                           ) from None

    def units(self, name: str) -> str:
        self.value(name)
        return self.results[name][1]

    def series(self, name: str):
        """The time-series column ``name`` (``/time_series/NAME`` of ``results.h5``)."""
        import h5py

        with h5py.File(self.path, "r") as f:
            ts = f["time_series"]
            if name not in ts:
                raise KeyError(f"no time series {name!r} in {self.path}; columns: "
                               f"{', '.join(sorted(ts))}")
            return ts[name][()]


# ---------------------------------------------------------------------- the folder lock
class OutputLock:
    """``OUT/.demrun.lock``: an exclusive advisory lock (``fcntl.flock``, released by the
    kernel when the process dies, even by SIGKILL) and the holder's process id, host and
    command in the file for the message a second run gets."""

    NAME = ".demrun.lock"

    def __init__(self, out_dir: Path):
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / self.NAME
        self._fd: int | None = None

    def acquire(self) -> OutputLock:
        import fcntl

        self.out_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 4096).decode("utf-8", "replace").strip() or "unknown"
            os.close(fd)
            raise InputError(
                f"{self.out_dir}: another demrun is writing to this folder ({holder}); wait "
                "for it to end (or stop it), or choose another --out") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"process {os.getpid()} on {socket.gethostname()}: "
                     f"{' '.join(sys.argv)[:300]}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            import fcntl

            try:
                self.path.unlink(missing_ok=True)
            finally:
                fcntl.flock(self._fd, fcntl.LOCK_UN)
                os.close(self._fd)
                self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


def _results_status(path: Path) -> str | None:
    """Status attribute of an existing results file, ``'unreadable'``, or ``None``."""
    import h5py

    if not path.exists():
        return None
    try:
        with h5py.File(path, "r") as f:
            return str(f.attrs.get("status", "unknown"))
    except OSError:
        return "unreadable"


# ---------------------------------------------------------------------- the run
def scenario_text(sc) -> str:
    """The validated scenario as stored in ``results.h5`` and checkpoints (YAML, every
    default and override filled in): two runs with equal texts ran the same input."""
    import yaml

    return yaml.safe_dump(sc.model_dump(mode="json"), sort_keys=False)


def results_status(path: str | Path) -> str | None:
    """Status attribute of an existing results file, ``'unreadable'``, or ``None``."""
    return _results_status(Path(path))


def run_scenario(scenario: str | Path | None = None, out: str | Path | None = None,
                 overrides=(), restart: str | Path | None = None, overwrite: bool = False,
                 progress: bool = True, echo=print, handle_signals: bool = True,
                 fork: str | Path | None = None, stop_before: str | None = None,
                 profile: bool = False) -> RunResult:
    """Run a scenario file (or continue a run from its ``restart`` checkpoint).

    ``out``: the output folder (default ``runs/NAME``, or the checkpoint's folder);
    ``overrides``: ``KEY.PATH=VALUE`` edits applied before validation; ``echo``: where
    the run's lines go (``None``: nowhere); ``handle_signals``: stop cleanly on Ctrl-C
    and SIGTERM (only honoured in the main thread); ``stop_before``: end before the stage
    of that name, leaving a checkpoint that starts it; ``fork``: such a checkpoint of
    this scenario's earlier stages (a sweep's shared stages): the run starts there, with
    its own parameters for the stages that follow; ``profile``: time every kernel and
    hook of the step (:mod:`dem_core.profile`), print the table at the end and keep it in
    ``results.h5`` ``/profile``.  Raises
    :class:`~dem_core.errors.InputError` for input that cannot be used (nothing is
    written then); every other outcome is a :class:`RunResult`.
    """
    from dem_core import TimeStepTooLarge
    from dem_core.io import checkpoint as ckpt
    from dem_core.io.results import ResultsWriter
    from dem_core.scenario import ScenarioError, check_file
    from dem_core.scenario.run import apply_changes_until, build

    say = echo or (lambda *a, **k: None)
    resume = None
    if restart is not None:
        if scenario is not None or list(overrides):
            raise InputError("a restart continues the stored scenario: give no scenario and no "
                             "overrides with it")
        info = ckpt.inspect(restart)
        from dem_core.scenario import load_text, validate

        data, lines = load_text(info.scenario, f"{restart} (stored scenario)")
        sc, params = validate(data, lines, f"{restart} (stored scenario)")
        if info.stage_index >= len(sc.stages):
            raise InputError(f"{restart}: the checkpoint is at stage {info.stage_index}, but its "
                             f"scenario has {len(sc.stages)} stage(s): it is damaged; run the "
                             "scenario again")
        out_dir = check_output_folder(out if out is not None else Path(restart).parent)
        status = _results_status(out_dir / "results.h5")
        if status == "completed" and not overwrite:
            raise InputError(f"{out_dir / 'results.h5'}: that run completed; there is nothing to "
                             "continue (pass --overwrite to run again from the checkpoint and "
                             "replace the results)")
        if status in (None, "unreadable") and not overwrite:
            what = "is missing" if status is None else "cannot be read"
            raise InputError(f"{out_dir / 'results.h5'} {what}: the time series before the "
                             f"checkpoint (step {info.step}) is gone; pass --overwrite to "
                             "continue with a series that starts there")
        # stage_done 0: a checkpoint written before its stage started (stop_before)
        begun = info.stage_index if info.stage_done else info.stage_index - 1
        try:
            run = build(sc, params, info.source)
            first = 0
            if info.fork is not None:  # replay the scene the run started from first
                _fork_into(run, info.fork[0])
                first = info.fork[1]
            ckpt.grow_to(restart, run)
            apply_changes_until(run, begun, first)
            ckpt.restore(restart, run)
        except TimeStepTooLarge as exc:
            raise ScenarioError(f"{restart}: time_step: {exc}") from None
        text, source = info.scenario, info.source
        resume = (info.stage_index, info.stage_done, info.stage_done == 0)
    else:
        if scenario is None:
            raise InputError("give a scenario file (or a checkpoint to restart from)")
        sc, params = check_file(scenario, list(overrides))
        out_dir = check_output_folder(out if out is not None else Path("runs") / sc.name)
        if (out_dir / "results.h5").exists() and not overwrite:
            raise InputError(f"{out_dir / 'results.h5'} exists: choose another --out directory, "
                             "or pass --overwrite to replace it")
        run = build(sc, params, str(scenario))  # every check before any file is written
        text = scenario_text(sc)
        source = str(Path(scenario).resolve())
        if fork is not None:
            resume = (_fork_into(run, fork), 0, True)
    try:
        lock = OutputLock(out_dir).acquire()
    except OSError as exc:
        raise InputError(f"{out_dir}: cannot be written ({exc.strerror or exc}); choose another "
                         "--out") from None
    try:
        if resume is None or fork is not None:  # a fork's series starts at its first stage
            writer = ResultsWriter(out_dir, text, overwrite=overwrite,
                                   flush_seconds=sc.outputs.flush_seconds)
        elif status in (None, "unreadable"):
            writer = ResultsWriter(out_dir, text, overwrite=True, keep_files=True,
                                   flush_seconds=sc.outputs.flush_seconds)
        else:
            writer = ResultsWriter.resume(out_dir, flush_seconds=sc.outputs.flush_seconds,
                                          upto_step=run.sim.step_count,
                                          stages_before=resume[0])
        writer.describe = run.describe
        if profile:
            from dem_core.profile import Profile

            run.profile = writer.profile = Profile(run.sim)
        for w in run.warnings:
            say(f"warning: {w}", file=sys.stderr)
        stop = None
        if stop_before is not None:
            names = [st.name for st in sc.stages]
            if stop_before not in names:
                raise InputError(f"stop_before: no stage is named {stop_before!r}; stages: "
                                 f"{', '.join(names)}")
            stop = names.index(stop_before)
        try:
            return _execute(run, writer, out_dir, text, source, resume, progress, say,
                            handle_signals, stop)
        finally:
            if run.profile is not None:
                run.profile.close()
                say(run.profile.table(), file=sys.stderr)
    finally:
        lock.release()


def _fork_into(run, path) -> int:
    """Put the scene of checkpoint ``path`` (written before a stage started, by a run of
    the same scenario's earlier stages) into the freshly built ``run``; returns that
    stage's index."""
    from dem_core.io import checkpoint as ckpt
    from dem_core.scenario import load_text, validate
    from dem_core.scenario.run import apply_changes_until

    info = ckpt.inspect(path)
    if info.stage_done != 0:
        raise InputError(f"{path}: not written at a stage boundary (stage {info.stage_index}, "
                         f"{info.stage_done} steps into it): a run starts only from the end of "
                         "shared stages (stop_before)")
    shared, _ = validate(*load_text(info.scenario, f"{path} (stored scenario)"),
                         f"{path} (stored scenario)")
    k = info.stage_index
    names = [st.name for st in run.scenario.stages]
    if [st.name for st in shared.stages[:k]] != names[:k]:
        raise InputError(f"{path}: its run had stages {[st.name for st in shared.stages[:k]]} "
                         f"before it, this scenario {names[:k]}: not the same scene")
    ckpt.grow_to(path, run)
    apply_changes_until(run, k - 1)
    ckpt.restore(path, run)
    # this run's own safety factor and mass scaling from here on (a study's knobs)
    run.sim.recheck_time_step()
    run.fork = (str(Path(path).resolve()), k)
    return k


def _execute(run, writer, out_dir: Path, text: str, source: str, resume, progress: bool,
             say, handle_signals: bool, stop_before: int | None = None) -> RunResult:
    from dem_core import NumericalBlowUp
    from dem_core.io import checkpoint as ckpt
    from dem_core.io.results import ResultsWriteError
    from dem_core.scenario.run import STOP, StopRequested, run_stages

    sc = run.scenario
    sim = run.sim
    ckpt_path = out_dir / "checkpoint.h5"

    def save_checkpoint(stage_index, stage_done):
        writer.flush()  # every record up to this step is in the file before the checkpoint
        ckpt.save(ckpt_path, run, stage_index, stage_done, text, source)

    say(f"{sc.name}: {sim.state.n_particles} particles, {sim.n_walls} walls, dt = {sim.dt:.4g} s "
        f"(critical {sim.dt_critical:.4g} s), {sim.threads} thread(s); results in {writer.path}")
    main_thread = threading.current_thread() is threading.main_thread()
    previous = {}

    def on_signal(signum, frame):
        if signum == signal.SIGINT and STOP["requested"]:
            raise KeyboardInterrupt  # a second Ctrl-C: stop now
        STOP["requested"] = ("terminated (SIGTERM)" if signum == signal.SIGTERM
                             else "interrupted (Ctrl-C)")

    STOP["requested"] = None
    if handle_signals and main_thread:
        previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        try:
            stages = run_stages(run, progress=progress, writer=writer, resume=resume,
                                checkpoint=save_checkpoint, stop_before=stop_before)
        finally:
            for sig, h in previous.items():
                signal.signal(sig, h)
    except NumericalBlowUp as exc:
        _keep(writer.snapshot, sim)
        _close(writer, "blew_up", str(exc), say)
        hint = (f" The last good checkpoint is {ckpt_path} (continue from it with a smaller "
                f"time step by editing the scenario)." if ckpt_path.exists() else "")
        say(f"demrun: stopped: {exc}\nThe state at detection and the time series so far are "
            f"in {writer.dir}.{hint}", file=sys.stderr)
        return RunResult("blew_up", EXIT_BLEW_UP, out_dir, message=str(exc))
    except (KeyboardInterrupt, StopRequested) as exc:
        what = exc.what if isinstance(exc, StopRequested) else "interrupted (second Ctrl-C, mid-step)"
        cont = ""
        try:
            writer.record(sim, run.series())
            writer.snapshot(sim)
            if isinstance(exc, StopRequested):  # on a step boundary: safe to continue from
                save_checkpoint(exc.stage_index, exc.stage_done)
                cont = f"; continue with: demrun --restart {ckpt_path}"
        except ResultsWriteError as wexc:
            say(f"demrun: {wexc}", file=sys.stderr)
        message = f"{what} at step {sim.step_count}, t = {sim.time:.6g} s"
        _close(writer, "interrupted", message, say)
        say(f"demrun: {what} at step {sim.step_count} (t = {sim.time:.6g} s); what was computed "
            f"is in {writer.dir}{cont}", file=sys.stderr)
        return RunResult("interrupted", EXIT_INTERRUPTED, out_dir, message=message)
    except ResultsWriteError as exc:
        say(f"demrun: stopped: {exc}", file=sys.stderr)
        return RunResult("failed", EXIT_FAILED, out_dir, message=str(exc))
    except (InputError, ValueError) as exc:  # a stage that could not be applied
        message = f"{source}: stopped at step {sim.step_count}: {exc}"
        _keep(writer.snapshot, sim)
        _close(writer, "failed", message, say)
        say(f"demrun: {message}", file=sys.stderr)
        return RunResult("failed", EXIT_BAD_INPUT if isinstance(exc, InputError) else EXIT_FAILED,
                         out_dir, message=message)
    except BaseException as exc:  # a bug: the file says so, the caller sees the traceback
        _close(writer, "failed", f"{type(exc).__name__}: {exc}", say)
        raise
    last = stages[-1]
    for name, (value, units) in run.results().items():
        writer.set_result(name, value, units)
    writer.set_result("final_time", last["time"], "s")
    writer.set_result("final_unbalanced_force_ratio", last["unbalanced_force_ratio"], "1")
    writer.set_result("final_contacts", last["contacts"], "1")
    if sim.mass_scaling is not None:
        from dem_core.mass_scaling import report

        for name, value in report(sim).items():
            writer.set_result(f"mass_scaling_{name}", value, "1")
    if "energy_balance" in writer.series:
        from dem_core.energy import missing, run_error

        writer.set_result("energy_balance_error", run_error(writer.series["energy_balance"],
                                                            writer.series["energy_scale"]), "1")
        writer.set_result("energy_account_complete", float(not missing(sim)), "1")
    try:
        writer.close("completed")
    except ResultsWriteError as exc:
        say(f"demrun: {exc}", file=sys.stderr)
        return RunResult("failed", EXIT_FAILED, out_dir, dict(writer.results), stages, str(exc))
    return RunResult("completed", EXIT_OK, out_dir, dict(writer.results), stages)


def _close(writer, status: str, message: str, say) -> None:
    """Close the results file with ``status``; a write failure is reported, not raised
    (the file then says 'failed' and why, see ResultsWriter.flush)."""
    from dem_core.io.results import ResultsWriteError

    try:
        writer.close(status, message)
    except ResultsWriteError as exc:
        say(f"demrun: {exc}", file=sys.stderr)


def _keep(fn, *args) -> None:
    """Write what can be written while stopping; a second failure must not hide the first."""
    try:
        fn(*args)
    except Exception:  # noqa: BLE001 - best effort on the way out
        pass
