"""Independent runs of one scene over the values of one key, and their summary.

A scenario's ``sweep`` block (or ``demrun S.yaml --sweep KEY=V1,V2,...``) runs the scene
once per value, each a whole run with its own results, checkpoint and restart, in
``OUT/NN_KEY=VALUE/``.  Every variant is validated before any runs; the runs go through
an executor (:mod:`dem_core.executor`: a local process pool by default, or a Dask
cluster), so the 20 slip angles of a sliding test or four confining pressures share the
cores.  An interrupted sweep run again without ``--overwrite`` goes on where it stopped.

With ``sweep.from_stage``, the stages before that one run once, in ``OUT/shared/``, and
end with a checkpoint written before that stage starts; every run starts from it (the
scene rebuilt from its own scenario, the shared stages' changes replayed, the checkpoint
restored) and runs the later stages with its own value.  A triaxial series prepares its
specimen once so; the key may not change what the shared stages build (checked for the
scene's keys and the earlier stages).  A run's checkpoint remembers where it started, so
a restart replays that first.

``OUT/results.h5`` is the summary (same conventions as a single run's file):

* attributes ``scenario`` (the scenario as given), ``status`` (``completed`` when every
  run completed, else ``partial``), ``message`` (which runs failed and how, the notes
  of runs whose protocol found no answer, its ``/results/message``, and the runs that
  continued from a checkpoint after a lost worker);
* ``/sweep/values`` (with attribute ``key``) and ``/sweep/status`` (one per run);
* ``/results/<name>``: each run's result of that name, stacked in the order of the values
  (NaN where a run has none); for a real-valued scalar also ``<name>_mean`` and
  ``<name>_std`` (sample standard deviation, the spread over the runs);
* ``/runs/NN``: HDF5 external links to each run's ``results.h5`` (open them through the
  summary with h5py: ``f["runs/00/results/..."]``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def variant_dir(index: int, key: str, value) -> str:
    """The folder of one run: indexed, so repeated values (two equal measured angles)
    get folders of their own; one path component whatever the value says (characters
    other than letters, digits and ``_ . + = -`` become ``_``, at most 80 of them)."""
    import re

    text = re.sub(r"[^A-Za-z0-9_.+=-]", "_", f"{key}={value}")[:80]
    return f"{index:02d}_{text}"


#: the folder of a sweep's shared stages (``sweep.from_stage``)
SHARED = "shared"


def sweep_jobs(scenario: str | Path, key: str, values: list, overrides, out: Path,
               from_stage: str | None = None) -> list:
    """One :class:`dem_core.batch.RunJob` per value, each checked before any runs
    (raises :class:`~dem_core.scenario.ScenarioError` naming the value); with
    ``from_stage``, each starts from ``OUT/shared/checkpoint.h5``."""
    from dem_core.batch import RunJob
    from dem_core.scenario import ScenarioError, check_file

    fork = str(out / SHARED / "checkpoint.h5") if from_stage else None
    jobs = []
    for i, v in enumerate(values):
        variant = tuple(overrides) + ("sweep=null", f"{key}={v}")
        try:
            sc, _ = check_file(scenario, list(variant))
        except ScenarioError as exc:
            raise ScenarioError(f"sweep value {key}={v} (run {i}):\n{exc}") from None
        if from_stage:
            _check_shared(sc, key, from_stage)
        jobs.append(RunJob(str(scenario), str(out / variant_dir(i, key, v)), variant, fork=fork))
    return jobs


def _check_shared(sc, key: str, from_stage: str) -> None:
    """The key of a sweep with shared stages may not change the scene they build."""
    from dem_core.errors import InputError

    names = [st.name for st in sc.stages]
    if from_stage not in names or names.index(from_stage) == 0:
        raise InputError(f"sweep.from_stage: {from_stage!r} is not a stage after the first; "
                         f"stages: {', '.join(names)}")
    k = names.index(from_stage)
    parts = key.split(".")
    if parts[0] in ("particles", "boundaries", "groups", "contacts", "gravity", "time_step",
                    "safety_factor", "local_damping", "threads", "skin") or (
            parts[0] == "stages" and len(parts) > 1 and parts[1].isdigit() and int(parts[1]) < k):
        raise InputError(f"sweep.key {key!r} changes the shared stages before {from_stage!r} "
                         "(they run once for every value): sweep a key of a later stage or of "
                         "the protocol, or drop sweep.from_stage")


def run_sweep(scenario: str, key: str, values: list, overrides: list[str], out: Path,
              workers: int | None = None, overwrite: bool = False,
              progress: bool = True, executor=None, scheduler: str | None = None,
              sweep_from: str | None = None) -> int:
    """Validate every variant, run them through the executor, write the summary.
    Returns the exit status (0: every run completed).

    Without ``overwrite``, a sweep whose summary is missing (it was interrupted) goes on
    where it stopped: completed runs are kept, stopped ones continue from their
    checkpoints (:mod:`dem_core.batch`).  ``executor``: an executor's name (made here
    with ``workers`` and ``scheduler``, closed at the end) or an executor object (the
    caller's, left open)."""
    from dem_core.batch import clear_run_folder, run_batch
    from dem_core.errors import InputError
    from dem_core.executor import get_executor
    from dem_core.scenario import check_file

    if (out / "results.h5").exists() and not overwrite:
        raise InputError(f"{out / 'results.h5'} exists: choose another --out directory, or pass "
                         "--overwrite to replace it")
    sc0, _ = check_file(scenario, list(overrides))
    from_stage = sc0.sweep.from_stage if sc0.sweep is not None else sweep_from
    jobs = sweep_jobs(scenario, key, values, overrides, out, from_stage)
    shared = None
    if from_stage:
        from dem_core.batch import RunJob

        shared = RunJob(str(scenario), str(out / SHARED), tuple(overrides) + ("sweep=null",),
                        stop_before=from_stage)
    if overwrite:
        for job in jobs + ([shared] if shared else []):
            clear_run_folder(job.out)
    own = executor is None or isinstance(executor, str)
    ex = get_executor(executor, workers, scheduler) if own else executor
    out.mkdir(parents=True, exist_ok=True)
    try:
        if shared is not None:
            print(f"shared stages before {from_stage!r}: one run in {shared.out}")
            first = run_batch([shared], ex, "shared", progress)[0]
            print(f"  {first.describe()} -> {shared.out}")
            if not first.ok:
                return 1
        print(f"sweep over {key}: {len(values)} independent runs in {out} ({ex.name} executor)")
        outcomes = run_batch(jobs, ex, "runs", progress)
    finally:
        if own:
            ex.close()
    text = Path(scenario).read_text(encoding="utf-8")
    sc = sc0
    summarise = None
    from dem_core import registry

    if sc.protocol is not None:

        summarise = getattr(registry.load("protocol", sc.protocol.type), "summary", None)
    notes = [f"run {i} ({key}={v}) continued from its checkpoint at step {o.continued_from}"
             for i, (v, o) in enumerate(zip(values, outcomes, strict=True)) if o.continued_from is not None]
    summary = write_summary(out, key, values, text, summarise, notes=notes)
    report = getattr(registry.load("protocol", sc.protocol.type), "sweep_report", None) \
        if sc.protocol is not None else None
    if report is not None:  # the protocol's own figures and results over the runs
        extra = report(out, key, [(v, Path(job.out) / "results.h5")
                                  for v, job in zip(values, jobs, strict=True)])
        add_results(out / "results.h5", extra)
        summary.update(extra)
    for v, job, o in zip(values, jobs, outcomes, strict=True):
        print(f"  {key}={v}: {o.describe()} -> {job.out}")
    from dem_core.io.results import format_value

    print("results over the runs:")
    for name, (value, units) in summary.items():
        print(f"  {name} = {format_value(value)}" + (f" [{units}]" if units else ""))
    print(f"written: {out / 'results.h5'}")
    return 0 if all(o.ok for o in outcomes) else 1


def write_summary(out: Path, key: str, values: list, scenario_text: str,
                  summarise: tuple[str, ...] | None = None, notes: list[str] = ()) -> dict:
    """Gather the runs' ``/results`` into ``OUT/results.h5`` (see the module doc); returns
    {name: (value, units)} of what was written.  ``summarise``: the results that get a
    mean and spread (a protocol's ``summary`` attribute; default every real scalar);
    ``notes``: lines added to the message (a run that continued after a lost worker)."""
    import h5py

    from dem_core.io.results import atomic_h5, stamp

    per_run, status, messages = [], [], []
    for i, v in enumerate(values):
        path = out / variant_dir(i, key, v) / "results.h5"
        res: dict = {}
        st = "missing"
        if path.exists():
            with h5py.File(path, "r") as f:
                st = str(f.attrs.get("status", "unknown"))
                if st != "completed" and f.attrs.get("message"):
                    messages.append(f"run {i} ({key}={v}): {st}: {f.attrs['message']}")
                for name, d in f.get("results", {}).items():
                    res[name] = (d[()], str(d.attrs.get("units", "")))
                if "message" in res:  # a protocol's own note (e.g. it found no answer)
                    note = res["message"][0]
                    note = note.decode() if isinstance(note, bytes) else str(note)
                    messages.append(f"run {i} ({key}={v}): {note}")
        if st != "completed" and not any(m.startswith(f"run {i} (") for m in messages):
            messages.append(f"run {i} ({key}={v}): {st}")
        per_run.append(res if st == "completed" else {})
        status.append(st)
    names: list[str] = []
    for res in per_run:
        names += [n for n in res if n not in names]
    summary: dict = {}
    for name in names:
        units = next(r[name][1] for r in per_run if name in r)
        vals = [np.asarray(r[name][0]) if name in r else None for r in per_run]
        shapes = {v.shape for v in vals if v is not None}
        kinds = {v.dtype.kind for v in vals if v is not None}
        if len(shapes) != 1 or not kinds <= set("fiub"):
            continue  # ragged or text: kept in each run's own file
        shape = shapes.pop()
        real = "f" in kinds
        stack = np.full((len(vals),) + shape, np.nan if real else -1,
                        dtype=float if real else np.int64)
        for k, v in enumerate(vals):
            if v is not None:
                stack[k] = v
        summary[name] = (stack, units)
        if real and shape == () and (summarise is None or name in summarise):
            ok = stack[np.isfinite(stack)]
            summary[f"{name}_mean"] = (float(ok.mean()) if len(ok) else float("nan"), units)
            summary[f"{name}_std"] = (float(ok.std(ddof=1)) if len(ok) > 1 else 0.0, units)
    try:
        numeric_values = np.array([float(v) for v in values])
    except (TypeError, ValueError):
        numeric_values = None

    def fill(f):
        f.attrs["scenario"] = scenario_text
        stamp(f)
        f.attrs["status"] = "completed" if all(s == "completed" for s in status) else "partial"
        f.attrs["message"] = "; ".join(messages + list(notes))
        g = f.create_group("sweep")
        d = g.create_dataset("values", data=numeric_values if numeric_values is not None
                             else np.array([str(v) for v in values], dtype=h5py.string_dtype()))
        d.attrs["key"] = key
        g.create_dataset("status", data=np.array(status, dtype=h5py.string_dtype()))
        rg = f.create_group("results")
        for name, (value, units) in summary.items():
            rg.create_dataset(name, data=value).attrs["units"] = units
        runs = f.create_group("runs")
        for i, v in enumerate(values):
            runs[f"{i:02d}"] = h5py.ExternalLink(f"{variant_dir(i, key, v)}/results.h5", "/")

    atomic_h5(out / "results.h5", fill)
    return summary


def add_results(path: Path, results: dict) -> None:
    """Add {name: (value, units)} to ``/results`` of the summary file."""
    import h5py

    with h5py.File(path, "a") as f:
        g = f.require_group("results")
        for name, (value, units) in results.items():
            if name in g:
                del g[name]
            g.create_dataset(name, data=value).attrs["units"] = units
