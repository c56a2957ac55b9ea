"""``demrun calibrate CALIBRATION.yaml``: fit model parameters to measured targets (the
paper's section 4 loop, automated).

A calibration file names the parameters to fit (a start value and bounds each), the tests
that measure them (a scenario each, with the key each parameter sets in it) and the
targets (a result of the test and its measured value: a scalar such as the tensile
modulus, or a curve such as the ten suspension displacements).  A slip angle needs no
iteration: the ``sliding`` protocol turns a measured angle into the friction coefficient
at slip, so a test may ``assign`` a parameter from one of its results instead.

The fit is Gauss-Newton with step halving (a Levenberg-Marquardt damping that is raised
while a step does not lower the misfit), in the logarithms of the parameters (they are
positive and span decades), on relative residuals::

    r = (y - y_target) / scale,    scale = |y_target| (scalars) or max |y_target| (curves)

so the misfit is the largest deviation of any target in the paper's sense (below
``tolerance``, 2 % in the paper).  The Jacobian comes from forward differences
(``relative_step``); every iteration evaluates the candidate point and its ``n``
perturbed points together, ``(n + 1) x tests`` independent runs through the executor
(all cores, or a Dask cluster later).  Each iteration is printed; the history (parameters,
residuals, misfit, Jacobian and its condition number, damping) goes to
``OUT/calibration.h5``, each run's own results to ``OUT/runs/``.

The condition number reported is that of the Jacobian of the relative residuals with
respect to the relative parameters (d r / d ln p): near 1 every parameter is seen
independently; large means some combination is poorly determined by the targets.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from dem_core.errors import InputError
from dem_core.scenario.models import ExecutorSpec


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class ParameterSpec(_Strict):
    name: str = Field(..., min_length=1)
    start: float = Field(..., gt=0, description="starting value (SI units)")
    min: float = Field(..., gt=0, description="lower bound")
    max: float = Field(..., gt=0, description="upper bound")
    units: str = ""

    @model_validator(mode="after")
    def _bounds(self):
        if not self.min <= self.start <= self.max:
            raise ValueError(f"parameter {self.name!r}: start {self.start:g} is outside "
                             f"[min {self.min:g}, max {self.max:g}]")
        return self


class TargetSpec(_Strict):
    result: str = Field(..., description="name under /results of the test's run")
    value: float | list[float] | None = Field(None, description="measured value(s), SI units")
    csv: str | None = Field(None, description="the measured values from a CSV file (relative "
                                              "to the calibration file), column 'column'")
    column: str | None = Field(None, description="the CSV's column (header name)")

    @field_validator("value")
    @classmethod
    def _not_empty(cls, v):
        if isinstance(v, list) and not v:
            raise ValueError("an empty list: give the measured value(s)")
        return v

    @model_validator(mode="after")
    def _one_source(self):
        if (self.value is None) == (self.csv is None):
            raise ValueError("give exactly one of 'value' (the measured values) and 'csv' "
                             "(a file with them, and its 'column')")
        if (self.csv is None) != (self.column is None):
            raise ValueError("'csv' and 'column' go together: the file and its column's header")
        return self


def read_csv_column(path: Path, column: str) -> list[float]:
    """The numbers of one column (by header name) of a CSV file."""
    import csv

    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read {str(path)!r}: {exc}") from None
    names = [k.strip() for k in (rows[0] if rows else {}) if k is not None]
    if column not in names:
        raise ValueError(f"{str(path)!r} has no column {column!r}; its columns: "
                         f"{', '.join(names) or 'none (no header and rows)'}")
    key = next(k for k in rows[0] if k is not None and k.strip() == column)
    out = []
    for n, r in enumerate(rows, start=2):
        try:
            x = float(r[key])
        except (TypeError, ValueError):
            raise ValueError(f"{str(path)!r} line {n}: column {column!r} is {r[key]!r}, not a "
                             "number") from None
        if not math.isfinite(x):
            raise ValueError(f"{str(path)!r} line {n}: column {column!r} is not finite")
        out.append(x)
    return out


class TestSpec(_Strict):
    name: str = Field(..., min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")
    scenario: str = Field(..., description="scenario file, relative to the calibration file")
    set: list[str] = Field(default_factory=list, description="extra KEY=VALUE overrides")
    parameters: dict[str, str] = Field(default_factory=dict,
                                       description="{parameter name: scenario key it sets}")
    targets: list[TargetSpec] = Field(default_factory=list)
    assign: dict[str, str] = Field(default_factory=dict,
                                   description="{parameter name: result that gives it "
                                               "directly} (the sliding test's friction)")


class Calibration(_Strict):
    name: str
    parameters: list[ParameterSpec] = Field(..., min_length=1)
    tests: list[TestSpec] = Field(..., min_length=1)
    tolerance: float = Field(0.02, gt=0, lt=1, description="largest relative deviation [-]")
    max_iterations: int = Field(12, ge=1)
    relative_step: float = Field(0.02, gt=0, lt=0.5, description="finite-difference step in "
                                                                 "ln p [-]")
    executor: ExecutorSpec | None = Field(None, description="where each iteration's runs go")

    @model_validator(mode="after")
    def _names(self):
        names = [p.name for p in self.parameters]
        if len(set(names)) != len(names):
            raise ValueError("parameter names must be unique")
        tests = [t.name for t in self.tests]
        if len(set(tests)) != len(tests):
            raise ValueError("test names must be unique")
        assigned = set()
        for t in self.tests:
            for p in (*t.parameters, *t.assign):
                if p not in names:
                    raise ValueError(f"tests.{t.name}: parameter {p!r} is not declared under "
                                     f"'parameters' ({', '.join(names)})")
            assigned |= set(t.assign)
        fitted = [n for n in names if n not in assigned]
        if fitted and not any(t.targets for t in self.tests):
            raise ValueError("no test has 'targets': nothing to fit "
                             f"{', '.join(fitted)} to")
        for n in fitted:
            if not any(n in t.parameters for t in self.tests if t.targets):
                raise ValueError(f"parameter {n!r} is set in no test that has targets, so no "
                                 "target can tell its value: add it to a test's 'parameters'")
        return self


class CalibrationError(InputError):
    pass


#: results every run writes, whatever its protocol
CORE_RESULTS = ("final_time", "final_unbalanced_force_ratio", "final_contacts")


def result_names(sc) -> set[str] | None:
    """The /results names a run of scenario ``sc`` writes (with a sweep block: those of
    the sweep's summary), or ``None`` when its protocol does not declare them."""
    from dem_core import registry

    names = set(CORE_RESULTS)
    summarise = None
    if sc.protocol is not None:
        plugin = registry.load("protocol", sc.protocol.type)
        declared = getattr(plugin, "results_units", None)
        if declared is None:
            return None
        names |= set(declared)
        summarise = getattr(plugin, "summary", None)
    if sc.sweep is not None:
        scalars = set(summarise) if summarise is not None else names
        names |= {f"{n}_{s}" for n in scalars for s in ("mean", "std")}
    return names


def _result_problems(t: TestSpec, k: int, sc, params: dict) -> list[tuple[tuple, str]]:
    """What a test's targets and assignments read, checked against the results its
    scenario's protocol declares (``results_units``; text results have units ''; arrays
    in ``results_curves``, their lengths from ``result_shapes(params)``): [(key, message)]."""
    import difflib

    from dem_core import registry

    known = result_names(sc)
    if known is None:
        return []  # a protocol that does not declare its results: read after the runs
    plugin = registry.load("protocol", sc.protocol.type) if sc.protocol is not None else None
    units = dict(getattr(plugin, "results_units", {}) or {})
    curves = set(getattr(plugin, "results_curves", ()) or ())
    shapes_of = getattr(plugin, "result_shapes", None)
    lengths = shapes_of(params[("protocol",)]) if shapes_of is not None else {}
    swept = sc.sweep is not None
    out = []
    reads = [(("tests", k, "targets", m, "result"), g.result, g) for m, g in enumerate(t.targets)]
    reads += [(("tests", k, "assign", p), r, None) for p, r in t.assign.items()]
    for key, name, g in reads:
        if name not in known:
            close = difflib.get_close_matches(name, known, n=1)
            out.append((key, f"the test's runs write no result {name!r}"
                             + (f" (did you mean {close[0]!r}?)" if close else "")
                             + f"; they write: {', '.join(sorted(known))}"))
            continue
        if units.get(name, "1") == "" and not swept:
            out.append((key, f"result {name!r} is text (a note), not a number to fit to"))
            continue
        if g is None:
            if name in curves and not swept:
                out.append((key, f"result {name!r} is a curve: a parameter takes one number "
                                 "(assign a scalar result, e.g. a mean)"))
            continue
        if swept:
            continue
        value_key = key[:-1] + (("csv",) if g.csv is not None else ("value",))
        is_list = isinstance(g.value, list)
        if name in curves and not is_list:
            out.append((value_key, f"result {name!r} is a curve, the target one number: give "
                                   "the measured values in a list"))
        elif name not in curves and is_list and len(g.value) > 1:
            out.append((value_key, f"result {name!r} is one number, the target a list of "
                                   f"{len(g.value)}: give one value"))
        elif name in curves and name in lengths and len(g.value) != lengths[name]:
            out.append((value_key, f"result {name!r} has {lengths[name]} values in this test, "
                                   f"the target {len(g.value)}"))
    return out


def load(path: str | Path) -> Calibration:
    """Read and check a calibration file, every scenario it names (with a trial override
    of each parameter) and every result name a target or an assignment reads, before
    anything runs."""

    from dem_core.scenario import check_file
    from dem_core.scenario.loader import load_file
    from dem_core.scenario.models import format_errors, number_errors

    data, lines = load_file(path, what="calibration")
    bad = number_errors(Calibration, data, lines, str(path))
    if bad:
        raise CalibrationError("\n".join(bad))
    try:
        cal = Calibration.model_validate(data)
    except ValidationError as err:
        raise CalibrationError(format_errors(err, data, lines, str(path), Calibration)) from None
    base = Path(path).parent
    start = {p.name: p.start for p in cal.parameters}
    for k, t in enumerate(cal.tests):
        for m, g in enumerate(t.targets):
            if g.csv is not None:
                key = ("tests", k, "targets", m, "csv")
                try:
                    g.value = read_csv_column(base / g.csv, g.column)
                except ValueError as exc:
                    raise CalibrationError(f"{path}:{lines.get(key, '?')}: "
                                           f"{'.'.join(map(str, key))}: {exc}") from None
        f = base / t.scenario
        line = lines.get(("tests", k, "scenario"), "?")
        if f.is_dir():
            raise CalibrationError(f"{path}:{line}: tests.{k}.scenario: {str(f)!r} is a folder; "
                                   "give the scenario file (YAML)")
        if not f.is_file():
            raise CalibrationError(f"{path}:{line}: tests.{k}.scenario: no such file {str(f)!r} "
                                   "(paths are relative to the calibration file)")
        try:
            sc, params = check_file(f, _overrides(t, start))
        except InputError as exc:
            raise CalibrationError(f"{path}:{line}: tests.{k} ({t.name}): the scenario with the "
                                   f"parameters set cannot be used:\n{exc}") from None
        for key, msg in _result_problems(t, k, sc, params):
            raise CalibrationError(f"{path}:{lines.get(key, line)}: {'.'.join(map(str, key))}: {msg}")
    return cal


def _overrides(t: TestSpec, values: dict) -> list[str]:
    return list(t.set) + [f"{key}={values[p]!r}" for p, key in t.parameters.items()]


def _residuals(cal: Calibration, results: dict) -> np.ndarray:
    """Relative residuals of every target, in file order (see the module doc)."""
    out = []
    for t in cal.tests:
        for g in t.targets:
            y = np.atleast_1d(np.asarray(results[t.name][g.result], float))
            target = np.atleast_1d(np.asarray(g.value, float))
            if y.shape != target.shape:
                raise CalibrationError(f"tests.{t.name}: result {g.result!r} has shape "
                                       f"{y.shape}, its target {target.shape}")
            if not np.all(np.isfinite(y)):
                bad = np.flatnonzero(~np.isfinite(y))
                raise CalibrationError(
                    f"tests.{t.name}: result {g.result!r} is not a number at {len(bad)} of its "
                    f"{y.size} values (first: index {bad[0]}): the run did not reach them (a "
                    "curve beyond the strain it ran to?) or has no such measure")
            scale = np.abs(target) if target.size == 1 else np.full(target.shape, np.abs(target).max())
            scale = np.where(scale > 0, scale, 1.0)
            out.append((y - target) / scale)
    return np.concatenate(out) if out else np.zeros(0)


def _read_results(path: Path) -> dict:
    import h5py

    with h5py.File(path, "r") as f:
        if f.attrs.get("status") != "completed":
            raise CalibrationError(f"{path}: the run did not complete ({f.attrs.get('status')}: "
                                   f"{f.attrs.get('message', '')})")
        return {k: d[()] for k, d in f["results"].items()}


class Driver:
    """Runs a calibration (see the module doc); :meth:`run` returns the final values."""

    def __init__(self, cal: Calibration, source: str | Path, out: str | Path,
                 workers: int | None = None, executor=None, echo=print, progress: bool = False,
                 executor_name: str | None = None, scheduler: str | None = None):
        self.cal, self.source, self.out = cal, Path(source), Path(out)
        self.base = self.source.parent
        self.workers, self._executor, self.echo = workers, executor, echo
        self.executor_name, self.scheduler = executor_name, scheduler
        self.progress = progress
        self.fit_names = [p.name for p in cal.parameters
                          if not any(p.name in t.assign for t in cal.tests)]
        self.history: list[dict] = []
        self.n_runs = 0

    # -------------------------------------------------------------- runs
    def _evaluate(self, points: list[dict], tag: str, tests=None) -> list[dict]:
        """Run every test at every parameter point (one batch through the executor);
        returns one {test: {result: value}} per point."""
        from dem_core.batch import RunJob, clear_run_folder, run_batch
        from dem_core.scenario import check_file
        from dem_core.scenario.sweep import variant_dir, write_summary

        tests = [t for t in self.cal.tests if (tests is None or t.name in tests)]
        jobs, where, sweeps = [], [], []
        for k, values in enumerate(points):
            for t in tests:
                d = self.out / "runs" / tag / f"point{k:02d}" / t.name
                scenario = self.base / t.scenario
                over = _overrides(t, values)
                sc, _ = check_file(scenario, over)
                # a test with a sweep (the 20 angles of a sliding test): one job per value,
                # all in the same batch, gathered into the sweep's summary
                variants = [(d, over)] if sc.sweep is None else [
                    (d / variant_dir(i, sc.sweep.key, v), over + ["sweep=null", f"{sc.sweep.key}={v}"])
                    for i, v in enumerate(sc.sweep.values)]
                if sc.sweep is not None:
                    sweeps.append((d, sc.sweep.key, list(sc.sweep.values), scenario))
                for dv, ov in variants:
                    clear_run_folder(dv)  # afresh; a retried job continues its own attempt
                    jobs.append(RunJob(str(scenario), str(dv), tuple(ov)))
                where.append((k, t.name, d))
        outcomes = run_batch(jobs, self.executor, tag, self.progress, leave=False)
        self.n_runs += len(jobs)
        for o in outcomes:
            if not o.ok:
                raise CalibrationError(f"run {o.out} {o.describe()}: {o.message}")
            if o.continued_from is not None:
                self.echo(f"note: run {o.out} {o.describe()}")
        for d, key, vals, scenario in sweeps:
            from dem_core import registry

            sc, _ = check_file(scenario, ["sweep=null"])
            summarise = None if sc.protocol is None else getattr(
                registry.load("protocol", sc.protocol.type), "summary", None)
            write_summary(d, key, vals, scenario.read_text(encoding="utf-8"), summarise)
        out = [dict() for _ in points]
        for k, name, d in where:
            out[k][name] = _read_results(d / "results.h5")
        return out

    @property
    def executor(self):
        if self._executor is None:
            from dem_core.executor import get_executor

            self._executor = get_executor(self.executor_name, self.workers, self.scheduler)
            self._own_executor = True
        return self._executor

    # -------------------------------------------------------------- fit
    def run(self) -> dict:
        """Fit; the history is written whatever happens (a failed run, Ctrl-C)."""
        t0 = time.perf_counter()
        self._values = {p.name: p.start for p in self.cal.parameters}
        try:
            return self._run(t0)
        except (CalibrationError, KeyboardInterrupt) as exc:
            what = "interrupted" if isinstance(exc, KeyboardInterrupt) else "failed"
            self._write(self._values, what, str(exc) or what, t0)
            raise

    def _run(self, t0) -> dict:
        cal = self.cal
        values = self._values
        bounds = {p.name: (p.min, p.max) for p in cal.parameters}
        # parameters a test gives directly (the friction at slip of a sliding test)
        direct = [t for t in cal.tests if t.assign]
        if direct:
            res = self._evaluate([values], "assign", tests={t.name for t in direct})[0]
            for t in direct:
                for p, r in t.assign.items():
                    v = float(np.asarray(res[t.name][r]))
                    if not math.isfinite(v):
                        raise CalibrationError(f"tests.{t.name}: result {r!r} is {v}: the run "
                                               "gave no value (see its results.h5 message)")
                    values[p] = v
                    self.echo(f"{p} = {v:.6g} (assigned from {t.name}/{r})")
        fit = self.fit_names
        if not fit:
            self._write(values, "completed", "every parameter assigned directly", t0)
            return values
        h = cal.relative_step
        x = np.log([values[n] for n in fit])
        lo = np.log([bounds[n][0] for n in fit])
        hi = np.log([bounds[n][1] for n in fit])
        lam = 1e-3

        def point(xv):
            v = dict(values)
            v.update({n: float(math.exp(xi)) for n, xi in zip(fit, xv)})
            return v

        fitting = {t.name for t in cal.tests if t.targets}  # assign-only tests ran above

        def batch(xv, it):
            pts = [point(xv)] + [point(xv + h * e) for e in np.eye(len(fit))]
            res = self._evaluate(pts, f"iter{it:02d}", tests=fitting)
            r = [_residuals(cal, rr) for rr in res]
            J = np.stack([(ri - r[0]) / h for ri in r[1:]], axis=1)
            return r[0], J, res[0]

        r, J, res = batch(x, 0)
        status, message = "max_iterations", ""
        for it in range(cal.max_iterations + 1):
            misfit = float(np.max(np.abs(r)))
            cond = float(np.linalg.cond(J)) if J.size else float("nan")
            self.history.append(dict(iteration=it, values=[math.exp(xi) for xi in x],
                                     residuals=r.copy(), misfit=misfit, jacobian=J.copy(),
                                     condition=cond, damping=lam, results=res))
            self.echo(f"iteration {it}: " + ", ".join(f"{n} = {math.exp(xi):.6g}"
                                                       for n, xi in zip(fit, x))
                      + f" | largest deviation {100 * misfit:.4g} % | Jacobian condition "
                        f"{cond:.3g} | runs so far {self.n_runs}")
            if misfit < cal.tolerance:
                status, message = "completed", f"largest deviation {misfit:.3g} < {cal.tolerance}"
                break
            if it == cal.max_iterations:
                message = f"largest deviation {misfit:.3g} after {it} iterations"
                break
            # damped Gauss-Newton step; halve (raise the damping) until the misfit drops
            A, g = J.T @ J, J.T @ r
            accepted = False
            for _ in range(6):
                dx = np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-30), -g)
                xn = np.clip(x + dx, lo, hi)
                rn, Jn, resn = batch(xn, it + 1)
                if np.sum(rn**2) < np.sum(r**2):
                    x, r, J, res = xn, rn, Jn, resn
                    self._values = point(x)
                    lam = max(lam / 10.0, 1e-9)
                    accepted = True
                    break
                lam *= 10.0
                self.echo(f"  step rejected (deviation {100 * np.max(np.abs(rn)):.4g} %), "
                          f"damping raised to {lam:.3g}")
            if not accepted:
                status, message = "stalled", "no step lowered the misfit (see the Jacobian condition)"
                break
        values = point(x)
        self._write(values, status, message, t0)
        return values

    def _write(self, values: dict, status: str, message: str, t0: float) -> None:
        import h5py

        from dem_core.io.results import atomic_h5, stamp

        self.status, self.message, self.values = status, message, values
        self.out.mkdir(parents=True, exist_ok=True)
        text = self.source.read_text(encoding="utf-8")
        fit = self.fit_names

        def fill(f):
            f.attrs["calibration"] = text
            stamp(f)
            f.attrs["status"] = status
            f.attrs["message"] = message
            f.attrs["runs"] = self.n_runs
            f.attrs["wall_seconds"] = time.perf_counter() - t0
            g = f.create_group("parameters")
            for p in self.cal.parameters:
                d = g.create_dataset(p.name, data=values[p.name])
                d.attrs["units"] = p.units
                d.attrs["fitted"] = p.name in fit
            if self.history:
                g = f.create_group("history")
                g.create_dataset("parameter_names", data=np.array(fit, dtype=h5py.string_dtype()))
                for key in ("iteration", "misfit", "condition", "damping"):
                    g.create_dataset(key, data=np.array([hh[key] for hh in self.history]))
                g.create_dataset("values", data=np.array([hh["values"] for hh in self.history]))
                g.create_dataset("residuals", data=np.array([hh["residuals"] for hh in self.history]))
                g.create_dataset("jacobian", data=np.array([hh["jacobian"] for hh in self.history]))
                names = [f"{t.name}/{tg.result}" for t in self.cal.tests for tg in t.targets]
                g.create_dataset("target_names", data=np.array(names, dtype=h5py.string_dtype()))
                last = self.history[-1]["results"]
                rg = f.create_group("final_results")
                for t in self.cal.tests:
                    for tg in t.targets:
                        d = rg.create_dataset(f"{t.name}/{tg.result}", data=last[t.name][tg.result])
                        d.attrs["target"] = tg.value

        atomic_h5(self.out / "calibration.h5", fill)


def main(argv: list[str] | None = None) -> int:
    from dem_core.argtypes import Formatter, add_executor_options, executor_choice

    parser = argparse.ArgumentParser(
        prog="demrun calibrate", formatter_class=Formatter,
        description="Fit model parameters (bond stiffnesses, friction coefficients) to "
                    "measured targets: Gauss-Newton in ln p, each iteration's runs through the "
                    "executor (dem_core.calibration.driver documents the file and the method).")
    parser.add_argument("calibration", metavar="CALIBRATION.yaml",
                        help="the parameters, the tests (scenarios) and the measured targets")
    parser.add_argument("--out", metavar="DIR", help="output directory (default runs/NAME)")
    add_executor_options(parser, "each iteration's runs")
    parser.add_argument("--check", action="store_true", help="validate only, run nothing")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar or lines")
    try:
        args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        cal = load(args.calibration)
    except CalibrationError as exc:
        print(f"demrun calibrate: the calibration cannot be used:\n{exc}", file=sys.stderr)
        return 2
    if args.check:
        print(f"{args.calibration}: valid calibration {cal.name!r} ({len(cal.parameters)} "
              f"parameter(s), {len(cal.tests)} test(s))")
        return 0
    out = Path(args.out) if args.out else Path("runs") / cal.name
    name, n, scheduler = executor_choice(args, cal.executor)
    d = Driver(cal, args.calibration, out, workers=n, progress=not args.no_progress,
               executor_name=name, scheduler=scheduler)
    try:
        values = d.run()
    except CalibrationError as exc:
        print(f"demrun calibrate: stopped: {exc}", file=sys.stderr)
        return 3
    finally:
        if getattr(d, "_own_executor", False):
            d.executor.close()
    print(f"{cal.name}: {d.status} ({d.message}); {d.n_runs} runs")
    for p in cal.parameters:
        print(f"  {p.name} = {values[p.name]:.6g} {p.units}")
    print(f"written: {out / 'calibration.h5'}")
    return 0 if d.status == "completed" else 1
