"""Independent runs of one scene over the values of one key, and their summary.

A scenario's ``sweep`` block (or ``demrun S.yaml --sweep KEY=V1,V2,...``) runs the scene
once per value, each a whole run with its own results, checkpoint and restart, in
``OUT/NN_KEY=VALUE/``.  Every variant is validated before any runs; the runs go through
the executor (:mod:`dem_core.executor`, a local process pool by default), so the 20 slip
angles of a sliding test or four confining pressures share the cores.

``OUT/results.h5`` is the summary (same conventions as a single run's file):

* attributes ``scenario`` (the scenario as given), ``status`` (``completed`` when every
  run completed, else ``partial``), ``message`` (which runs failed and how, and the notes
  of runs whose protocol found no answer, its ``/results/message``);
* ``/sweep/values`` (with attribute ``key``) and ``/sweep/status`` (one per run);
* ``/results/<name>``: each run's result of that name, stacked in the order of the values
  (NaN where a run has none); for a real-valued scalar also ``<name>_mean`` and
  ``<name>_std`` (sample standard deviation, the spread over the runs);
* ``/runs/NN``: HDF5 external links to each run's ``results.h5`` (open them through the
  summary with h5py: ``f["runs/00/results/..."]``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def variant_dir(index: int, key: str, value) -> str:
    """The folder of one run: indexed, so repeated values (two equal measured angles)
    get folders of their own; one path component whatever the value says (characters
    other than letters, digits and ``_ . + = -`` become ``_``, at most 80 of them)."""
    import re

    text = re.sub(r"[^A-Za-z0-9_.+=-]", "_", f"{key}={value}")[:80]
    return f"{index:02d}_{text}"


def _run_variant(argv: list[str]) -> int:
    """One run in a worker: what it prints goes to ``OUT/demrun.log`` (the terminal keeps
    the sweep's or calibration's own lines)."""
    import contextlib

    from dem_core.cli import main

    out = Path(argv[argv.index("--out") + 1])
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "demrun.log", "w", encoding="utf-8") as log, \
            contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        try:
            return main(argv)
        except Exception as exc:  # a worker must report, not take the pool down
            print(f"demrun: run {argv}: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 1


def run_sweep(scenario: str, key: str, values: list, overrides: list[str], out: Path,
              workers: int | None = None, overwrite: bool = False,
              progress: bool = True) -> int:
    """Validate every variant, run them through the executor, write the summary.
    Returns the exit status (0: every run completed)."""
    from dem_core.executor import default_executor
    from dem_core.io.results import OutputExists
    from dem_core.scenario import ScenarioError, check_file

    if (out / "results.h5").exists() and not overwrite:
        print(f"demrun: {out / 'results.h5'} exists: choose another --out directory, or pass "
              "--overwrite to replace it", file=sys.stderr)
        return 2
    jobs = []
    for i, v in enumerate(values):
        variant = list(overrides) + ["sweep=null", f"{key}={v}"]
        try:  # every variant is checked before any runs
            check_file(scenario, variant)
        except ScenarioError as exc:
            print(f"demrun: sweep value {key}={v} (run {i}):\n{exc}", file=sys.stderr)
            return 2
        argv = [scenario, "--no-progress", "--out", str(out / variant_dir(i, key, v))]
        for o in variant:
            argv += ["--set", o]
        if overwrite:
            argv.append("--overwrite")
        jobs.append(argv)
    out.mkdir(parents=True, exist_ok=True)
    print(f"sweep over {key}: {len(values)} independent runs in {out}")
    ex = default_executor(workers)
    from dem_core.progress import progress_bar

    bar = progress_bar(len(jobs), "runs", "run", progress)
    try:
        codes = ex.map(_run_variant, jobs, progress=bar.update)
    finally:
        ex.close()
        bar.close()
    text = Path(scenario).read_text(encoding="utf-8")
    sc, _ = check_file(scenario, list(overrides) + ["sweep=null"])
    summarise = None
    if sc.protocol is not None:
        from dem_core import registry

        summarise = getattr(registry.load("protocol", sc.protocol.type), "summary", None)
    try:
        summary = write_summary(out, key, values, text, summarise)
    except OutputExists as exc:  # pragma: no cover - checked above
        print(f"demrun: {exc}", file=sys.stderr)
        return 2
    for i, (v, c) in enumerate(zip(values, codes)):
        d = out / variant_dir(i, key, v)
        how = "ok" if c == 0 else f"failed (exit {c}), see {d / 'demrun.log'}"
        print(f"  {key}={v}: {how} -> {d}")
    from dem_core.io.results import format_value

    print("results over the runs:")
    for name, (value, units) in summary.items():
        print(f"  {name} = {format_value(value)}" + (f" [{units}]" if units else ""))
    print(f"written: {out / 'results.h5'}")
    return 0 if all(c == 0 for c in codes) else 1


def write_summary(out: Path, key: str, values: list, scenario_text: str,
                  summarise: tuple[str, ...] | None = None) -> dict:
    """Gather the runs' ``/results`` into ``OUT/results.h5`` (see the module doc); returns
    {name: (value, units)} of what was written.  ``summarise``: the results that get a
    mean and spread (a protocol's ``summary`` attribute; default every real scalar)."""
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
        f.attrs["message"] = "; ".join(messages)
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
