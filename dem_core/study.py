"""``demrun study STUDY.yaml``: speed against accuracy, measured over the knobs of a scene.

A study file names a base scenario, the knobs (scenario keys, each with a list of
values; every combination is a variant), the outputs to compare and, optionally, the
reference variant::

    scenario: two_sphere_impact.yaml        # relative to the study file
    overrides: ["contacts.0.params.restitution_coefficient=0.5"]   # for every variant
    knobs:
      safety_factor: [0.01, 0.05, 0.2]
    outputs: [time_series/kinetic_energy]   # a /results scalar, or a series' last value
                                            # (of a series with components: their sum)
    report: [final_contacts]                # optional: shown in the table, not compared
    reference: {safety_factor: 0.01}        # default: the variant with most element-steps

A knob may be a named preset: a name under ``presets`` whose values are the names of
sets of scenario keys (a clump template resolution is several files and a size)::

    presets:
      clasts:
        spheres: {protocol.params.clasts.templates: [templates/sphere_AAA.clump.h5]}
        coarse: {protocol.params.clasts.templates: [templates/coarse_AAA.clump.h5]}
    knobs:
      clasts: [spheres, coarse]

An output may be a curve, ``time_series/Y@X`` (e.g. ``time_series/stress_ratio@axial_strain``):
its column is the RMS deviation of the variant's Y(X) from the reference's over the X range
both cover (200 points, linear interpolation, records where both are finite), and its
error that RMS over the reference curve's largest |Y| (NaN where the two cover less than
half of the reference's X range).

Every variant is validated before anything runs, then runs as an independent run
(``OUT/NN_key=value_.../``) through an executor (a local process pool by default); a study
run again without ``--overwrite`` keeps the completed variants and continues the stopped
ones from their checkpoints.  ``OUT/study.csv`` and ``OUT/results.h5`` (``/study/<column>``,
units in the ``units`` attributes) hold one row per variant: its knob values, status, wall
time [s], steps, particles, element-steps (particles x steps), every output and its
relative error against the reference's value (absolute where the reference's is 0;
columns ``NAME`` and ``error_NAME``, a series' ``time_series.NAME``),
the largest of those errors, the variant's energy balance error (``energy_balance_error``,
:mod:`dem_core.energy`: the accuracy measure that needs no reference; ``energy: false``
in the study file leaves the account off), and whether the variant is on the Pareto front of cost
(element-steps: the machine's speed and a fresh worker's kernel loading do not enter it)
against that error; ``OUT/study.png`` draws error against cost with the front, and
``OUT/study_curves.png`` every variant's curve of each curve output.

``from_stage: NAME`` runs the stages before NAME once, in ``OUT/shared/`` (the base
scenario with the study's overrides), and every variant starts from their end (as a
sweep's ``from_stage``): a triaxial study compares its knobs on one specimen, not on
specimens that differ by the chaos of their preparation.  A knob then acts from that
stage on, so it may not be a key that builds the scene (particles, boundaries, groups,
contacts, gravity, skin, an explicit time_step, a shared stage's); the time-step knobs that
work so are ``safety_factor`` and ``mass_scaling`` (taken at the first stage change that
re-checks the step: a boundary added or a contact changed) and ``local_damping``.  The
variants' steps and wall times are those of their own stages.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, field_validator

from dem_core.errors import InputError


class Study(BaseModel):
    """A study file (see the module docstring)."""

    model_config = ConfigDict(extra="forbid")

    scenario: str = Field(..., description="the base scenario, relative to the study file")
    knobs: dict[str, list[Any]] = Field(..., min_length=1,
                                        description="scenario key -> its values (every combination runs)")
    outputs: list[str] = Field(..., min_length=1, description="/results names, or time_series/NAME")
    report: list[str] = Field([], description="more /results names or time_series/NAME shown "
                                              "in the table, not compared")
    reference: dict[str, Any] | None = Field(None, description="knob values of the reference variant")
    overrides: list[str] = Field([], description="KEY=VALUE for every variant")
    energy: bool = Field(True, description="keep every variant's energy account and report its "
                                           "balance error (outputs.energy)")
    from_stage: str | None = Field(None, description="the stages before this one run once "
                                   "(OUT/shared) and every variant starts from their end")
    presets: dict[str, dict[str, dict[str, Any]]] = Field(
        {}, description="knob -> {preset name -> {scenario key: value}}: a knob whose values "
                        "are preset names")

    @field_validator("outputs", "report")
    @classmethod
    def _curves(cls, v):
        for o in v:
            if "@" in o:
                y, _, x = o.partition("@")
                if not y.startswith("time_series/") or not y[12:] or not x or "/" in x.strip("/") \
                        or "@" in x:
                    raise ValueError(f"{o!r}: a curve is time_series/Y@X (two time-series "
                                     "names, e.g. time_series/stress_ratio@axial_strain)")
        return v

    @field_validator("knobs")
    @classmethod
    def _values(cls, v):
        for k, vals in v.items():
            if not vals:
                raise ValueError(f"knob {k!r} has no values: give a list of at least one")
            if len({json.dumps(x) for x in vals}) != len(vals):
                raise ValueError(f"knob {k!r} repeats a value")
        return v


def load_study(path: str | Path) -> Study:
    """Read and validate a study file; errors name the file and the field."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(f"{path}: cannot read the study file: {exc}") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: a study file is a mapping (scenario, knobs, outputs)")
    from pydantic import ValidationError

    try:
        study = Study(**data)
    except ValidationError as exc:
        lines = [f"{'.'.join(str(x) for x in e['loc'])}: {e['msg']}" for e in exc.errors()]
        raise InputError(f"{path}: " + "; ".join(lines)) from None
    for knob, named in study.presets.items():
        if knob not in study.knobs:
            raise InputError(f"{path}: presets.{knob}: not a knob; add knobs: {{{knob}: "
                             f"[{', '.join(named) or 'NAME'}]}} or remove the preset")
        for name, keys in named.items():
            if not keys:
                raise InputError(f"{path}: presets.{knob}.{name} sets no key: give "
                                 "{scenario key: value, ...}")
        for x in study.knobs[knob]:
            if not isinstance(x, str) or x not in named:
                raise InputError(f"{path}: knobs.{knob}: {x!r} is not one of its presets "
                                 f"({', '.join(named)})")
    if study.reference is not None:
        for k, v in study.reference.items():
            if k not in study.knobs:
                raise InputError(f"{path}: reference names {k!r}, which is not a knob")
            if json.dumps(v) not in {json.dumps(x) for x in study.knobs[k]}:
                raise InputError(f"{path}: reference {k}={v!r} is not one of the knob's values")
    return study


def variants(study: Study) -> list[dict]:
    """Every combination of the knobs' values, in the order of the file."""
    keys = list(study.knobs)
    return [dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*(study.knobs[k] for k in keys))]


def settings(study: Study, v: dict) -> list[tuple[str, Any]]:
    """The scenario keys and values of variant ``v`` (a preset knob's keys in its place)."""
    out = []
    for k, x in v.items():
        out += list(study.presets[k][x].items()) if k in study.presets else [(k, x)]
    return out


def _folder(i: int, v: dict) -> str:
    from dem_core.scenario.sweep import variant_dir

    text = "_".join(f"{k.rsplit('.', 1)[-1]}={json.dumps(x)}" for k, x in v.items())
    return variant_dir(i, "v", text)


#: scenario keys that build the scene: a study with ``from_stage`` may not vary them
SCENE_KEYS = ("particles", "boundaries", "groups", "contacts", "gravity", "skin", "time_step",
              "allow_no_contact", "name")


def _base(study: Study) -> tuple:
    return tuple(study.overrides) + ("sweep=null",) + (
        ("outputs.energy=true",) if study.energy else ())


def _check_from_stage(study: Study, sc) -> None:
    names = [st.name for st in sc.stages]
    if study.from_stage not in names or names.index(study.from_stage) == 0:
        raise InputError(f"from_stage: {study.from_stage!r} is not a stage after the first; "
                         f"stages: {', '.join(names)}")
    k = names.index(study.from_stage)
    keys = [key for v in variants(study) for key, _ in settings(study, v)]
    for key in dict.fromkeys(keys):
        parts = key.split(".")
        if parts[0] in SCENE_KEYS or (parts[0] == "stages" and len(parts) > 1
                                      and parts[1].isdigit() and int(parts[1]) < k):
            raise InputError(f"knobs: {key!r} changes what the shared stages before "
                             f"{study.from_stage!r} build (they run once for every variant): "
                             "vary a later stage's key, the protocol's, safety_factor, "
                             "mass_scaling or local_damping, or drop from_stage")


def _jobs(study: Study, scenario: Path, out: Path) -> list:
    from dem_core.batch import RunJob
    from dem_core.scenario import ScenarioError, check_file
    from dem_core.scenario.sweep import SHARED

    fork = str(out / SHARED / "checkpoint.h5") if study.from_stage else None
    jobs = []
    for i, v in enumerate(variants(study)):
        over = _base(study) + tuple(f"{k}={json.dumps(x)}" for k, x in settings(study, v))
        try:
            sc, _ = check_file(scenario, list(over))
        except ScenarioError as exc:
            raise InputError(f"study variant {i} ({v}):\n{exc}") from None
        if study.from_stage and i == 0:
            _check_from_stage(study, sc)
        jobs.append(RunJob(str(scenario), str(out / _folder(i, v)), over, fork=fork))
    return jobs


def _read_run(path: Path, outputs: list[str]) -> dict:
    """Wall time, steps, particles and the outputs of one run's results.h5 (NaN if absent)."""
    import h5py

    row = {"wall_s": math.nan, "steps": math.nan, "particles": math.nan,
           "energy_balance_error": math.nan}
    row.update({o: math.nan for o in outputs})
    if not (path / "results.h5").exists():
        return row
    with h5py.File(path / "results.h5", "r") as h:
        if "results/energy_balance_error" in h:
            row["energy_balance_error"] = float(h["results/energy_balance_error"][()])
        if "stages/wall_s" in h:  # (absent from a run stopped inside its first stage)
            row["wall_s"] = float(np.sum(h["stages/wall_s"][()]))
            row["steps"] = float(np.sum(h["stages/steps"][()]))
        for o in outputs:
            if "@" in o:  # a curve: its records (x, y) where both are finite
                y, _, x = o.partition("@")
                x = f"time_series/{x.strip('/')}"
                if y in h and x in h:
                    xs, ys = (np.asarray(h[n][()], dtype=float) for n in (x, y))
                    if xs.ndim == 1 and ys.shape == xs.shape:
                        ok = np.isfinite(xs) & np.isfinite(ys)
                        row[o] = (xs[ok], ys[ok])
                continue
            name = o if o.startswith("time_series/") else f"results/{o}"
            if name in h and h[name].shape and h[name].shape[0]:
                v = np.asarray(h[name][()], dtype=float)
                row[o] = float(v.reshape(len(v), -1)[-1].sum()) if v.ndim > 1 else float(v[-1])
            elif name in h and h[name].shape == ():
                row[o] = float(h[name][()])  # (an empty series, as a stopped run's, is NaN)
    snaps = sorted((path / "snapshots").glob("snapshot_*.h5"))
    if snaps:
        with h5py.File(snaps[-1], "r") as s:
            row["particles"] = float(s["radius"].shape[0])
    return row


def column(output: str) -> str:
    """The table's column of an output: ``time_series/NAME`` is ``time_series.NAME``, a
    curve ``time_series/Y@X`` is ``rms.Y@X``."""
    if "@" in output:
        y, _, x = output.partition("@")
        return f"rms.{y[len('time_series/'):]}@{x.strip('/')}"
    return output.replace("/", ".")


def curve_deviation(ref, run, points: int = 200) -> tuple[float, float]:
    """(RMS deviation of ``run`` = (x, y) from ``ref`` over the x range both cover, that
    RMS over the reference's largest |y|): linear interpolation in x (records sorted by
    x); NaN for a curve missing, or covering less than half of the reference's range."""
    if not isinstance(ref, tuple) or not isinstance(run, tuple) or len(ref[0]) < 2 or len(run[0]) < 2:
        return math.nan, math.nan
    (xr, yr), (x, y) = ((a[np.argsort(a, kind="stable")], b[np.argsort(a, kind="stable")])
                        for a, b in (ref, run))
    lo, hi = max(xr[0], x[0]), min(xr[-1], x[-1])
    if not hi > lo or hi - lo < 0.5 * (xr[-1] - xr[0]):
        return math.nan, math.nan
    grid = np.linspace(lo, hi, points)
    rms = float(np.sqrt(np.mean((np.interp(grid, x, y) - np.interp(grid, xr, yr)) ** 2)))
    scale = float(np.max(np.abs(yr)))
    return rms, rms / scale if scale > 0.0 else rms


def _names(path: Path) -> list[str]:
    """The outputs a study can name in one run's results.h5."""
    import h5py

    if not (path / "results.h5").exists():
        return ["nothing (no results.h5)"]
    with h5py.File(path / "results.h5", "r") as h:
        return ([k for k in h["results"]] if "results" in h else []) + \
            [f"time_series/{k}" for k in h.get("time_series", {})]


def pareto(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """True where no other variant is at most as costly and at most as wrong, and better
    in one of the two (NaN never on the front)."""
    ok = np.isfinite(cost) & np.isfinite(error)
    front = np.zeros(len(cost), bool)
    for i in np.flatnonzero(ok):
        better = ok & (cost <= cost[i]) & (error <= error[i]) & ((cost < cost[i]) | (error < error[i]))
        front[i] = not better.any()
    return front


def run_study(study_file: str | Path, out: str | Path, workers: int | None = None,
              overwrite: bool = False, progress: bool = True, executor: str | None = None,
              scheduler: str | None = None) -> dict:
    """Run a study (see the module docstring); returns its table (column -> array)."""
    from dem_core.batch import clear_run_folder, run_batch
    from dem_core.executor import get_executor

    study_file = Path(study_file)
    study = load_study(study_file)
    scenario = (study_file.parent / study.scenario).resolve()
    if not scenario.is_file():
        raise InputError(f"{study_file}: scenario {study.scenario!r} not found (looked for {scenario})")
    out = Path(out)
    if (out / "results.h5").exists() and not overwrite:
        raise InputError(f"{out / 'results.h5'} exists: choose another --out directory, or pass "
                         "--overwrite to replace it")
    jobs = _jobs(study, scenario, out)
    shared = None
    if study.from_stage:
        from dem_core.batch import RunJob
        from dem_core.scenario.sweep import SHARED

        shared = RunJob(str(scenario), str(out / SHARED), _base(study),
                        stop_before=study.from_stage)
    if overwrite:
        for job in jobs + ([shared] if shared else []):
            clear_run_folder(job.out)
    out.mkdir(parents=True, exist_ok=True)
    ex = get_executor(executor, workers, scheduler)
    try:
        if shared is not None:
            print(f"shared stages before {study.from_stage!r}: one run in {shared.out}")
            first = run_batch([shared], ex, "shared", progress)[0]
            print(f"  {first.describe()} -> {shared.out}")
            if not first.ok:
                raise InputError(f"the shared stages stopped ({first.describe()}): nothing "
                                 f"to start the variants from; see {shared.out}")
        print(f"study {study_file.name}: {len(jobs)} variants of {scenario.name} in {out} "
              f"({ex.name} executor)")
        outcomes = run_batch(jobs, ex, "variants", progress)
    finally:
        ex.close()
    vs = variants(study)
    rows = [_read_run(Path(j.out), study.outputs + study.report) for j in jobs]
    table: dict[str, Any] = {"variant": np.arange(len(vs))}
    for k in study.knobs:
        table[k] = [json.dumps(v[k]) for v in vs]
    table["status"] = [o.status for o in outcomes]
    for c in ("wall_s", "steps", "particles", "energy_balance_error"):
        table[c] = np.array([r[c] for r in rows])
    table["element_steps"] = table["particles"] * table["steps"]
    if study.reference is not None:
        ref = next(i for i, v in enumerate(vs)
                   if all(json.dumps(v[k]) == json.dumps(x) for k, x in study.reference.items()))
    else:
        es = np.where(np.isfinite(table["element_steps"]), table["element_steps"], -1.0)
        ref = int(np.argmax(es))
    errors = []
    for o in study.outputs + study.report:
        if "@" in o:  # a curve: its RMS deviation from the reference's, and that relative
            dev = [curve_deviation(rows[ref][o], r[o]) for r in rows]
            table[column(o)] = np.array([d[0] for d in dev])
            if o in study.outputs:
                table[f"error_{column(o)}"] = np.array([d[1] for d in dev])
                errors.append(table[f"error_{column(o)}"])
    for o in study.outputs:
        if "@" in o:
            continue
        val = np.array([r[o] for r in rows])
        col = column(o)
        table[col] = val
        scale = abs(val[ref]) if np.isfinite(val[ref]) and val[ref] != 0.0 else 1.0
        err = np.abs(val - val[ref]) / scale
        table[f"error_{col}"] = err
        errors.append(err)
    for o in study.report:
        if "@" not in o:
            table[column(o)] = np.array([r[o] for r in rows])
    missing = [o for o in study.outputs if not np.isfinite(table[column(o)]).any()
               and not ("@" in o and isinstance(rows[ref][o], tuple))]
    if table["status"][ref] != "completed":
        print(f"study {study_file.name}: the reference, variant {ref} ({vs[ref]}), "
              f"{table['status'][ref]}: no errors against it (see {jobs[ref].out}/demrun.log)")
    elif missing:
        table["status"] = [st if st != "completed" else "no_output" for st in table["status"]]
        print(f"study {study_file.name}: no run has {', '.join(missing)}; the reference's "
              f"file has {', '.join(_names(Path(jobs[ref].out)))}")
    table["max_error"] = np.max(np.vstack(errors), axis=0)  # NaN where one is
    table["pareto"] = pareto(table["element_steps"], table["max_error"])
    table["reference"] = np.arange(len(vs)) == ref
    _write(out, table, study, study_file, scenario)
    _plot(out / "study.png", table, ref)
    curves = [o for o in study.outputs if "@" in o]
    if curves:
        _plot_curves(out / "study_curves.png", curves, rows, vs, ref)
    print(f"reference: variant {ref} ({vs[ref]})")
    for i, v in enumerate(vs):
        mark = " *" if table["pareto"][i] else ""
        print(f"  {i:2d} {v}: {table['status'][i]}, {table['wall_s'][i]:.3g} s, "
              f"max error {table['max_error'][i]:.3g}, energy balance "
              f"{table['energy_balance_error'][i]:.3g}{mark}")
    print(f"written: {out / 'study.csv'}, {out / 'results.h5'}, {out / 'study.png'} "
          f"(* on the Pareto front){', study_curves.png' if curves else ''}")
    return table


UNITS = {"wall_s": "s", "steps": "1", "particles": "1", "element_steps": "1", "max_error": "1",
         "energy_balance_error": "1"}


def _write(out: Path, table: dict, study: Study, study_file: Path, scenario: Path) -> None:
    import h5py

    cols = list(table)
    with open(out / "study.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for i in range(len(table["variant"])):
            w.writerow([table[c][i] for c in cols])
    tmp = out / "results.h5.tmp"
    with h5py.File(tmp, "w") as h:
        h.attrs["study"] = study_file.read_text(encoding="utf-8")
        h.attrs["scenario"] = scenario.read_text(encoding="utf-8")
        h.attrs["status"] = "completed" if all(s == "completed" for s in table["status"]) else "partial"
        g = h.create_group("study")
        for c in cols:
            v = table[c]
            d = g.create_dataset(c, data=np.asarray(v, dtype=h5py.string_dtype())
                                 if isinstance(v, list) else np.asarray(v))
            if c in UNITS or c.startswith("error_"):
                d.attrs["units"] = UNITS.get(c, "1")
    tmp.replace(out / "results.h5")


def _plot(path: Path, table: dict, ref: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cost, err = table["element_steps"], table["max_error"]
    ok = np.isfinite(cost) & np.isfinite(err)
    floor = max(float(np.min(err[ok & (err > 0)])) / 10.0, 1e-16) if np.any(ok & (err > 0)) else 1e-16
    y = np.where(err > 0, err, floor)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.scatter(cost[ok], y[ok], c="0.5", label="variants")
    front = table["pareto"] & ok
    order = np.argsort(cost[front])
    ax.plot(cost[front][order], y[front][order], "o-", color="C3", label="Pareto front")
    if ok[ref]:
        ax.scatter([cost[ref]], [y[ref]], marker="*", s=160, color="C0", label="reference",
                   zorder=3)
    for i in np.flatnonzero(ok):
        ax.annotate(str(i), (cost[i], y[i]), textcoords="offset points", xytext=(4, 4), fontsize=8)
    if ok.any():
        ax.set_xscale("log")
        ax.set_yscale("log")
    else:  # (a failed reference: no error to show)
        ax.text(0.5, 0.5, f"no variant has a cost and an error\n(the reference, {ref}, "
                f"{table['status'][ref]})", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("cost [element-steps: particles x steps]")
    ax.set_ylabel("largest relative error against the reference [-]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_curves(path: Path, curves: list[str], rows: list[dict], vs: list[dict],
                 ref: int) -> None:
    """Every variant's curve of each curve output, one panel each (the reference black)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves), figsize=(6 * len(curves), 4.5), squeeze=False)
    for ax, o in zip(axes[0], curves):
        y, _, x = o.partition("@")
        for i, r in enumerate(rows):
            if isinstance(r[o], tuple):
                label = ", ".join(f"{k}={v}" for k, v in vs[i].items())
                ax.plot(*r[o], color="k" if i == ref else f"C{i % 10}",
                        lw=2.0 if i == ref else 1.2,
                        label=f"{i}: {label}" + (" (reference)" if i == ref else ""))
        ax.set_xlabel(x.strip("/"))
        ax.set_ylabel(y[len("time_series/"):])
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str]) -> int:
    """``demrun study``."""
    import argparse

    from dem_core.argtypes import Formatter

    p = argparse.ArgumentParser(prog="demrun study", formatter_class=Formatter,
                                description=__doc__.split("\n\n")[0])
    p.add_argument("study", help="the study file (YAML)")
    p.add_argument("--out", help="results folder (default: STUDY's name without .yaml)")
    p.add_argument("--workers", type=int, help="runs at once (default: the cores)")
    p.add_argument("--executor", help="serial, processes (default) or dask")
    p.add_argument("--scheduler", help="a Dask scheduler address, or 'local'")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier study's results")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    out = a.out or Path(a.study).with_suffix("").name
    table = run_study(a.study, out, a.workers, a.overwrite, not a.no_progress, a.executor, a.scheduler)
    return 0 if all(s == "completed" for s in table["status"]) else 1
