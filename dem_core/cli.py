"""``demrun``: the command line.

Grammar: ``demrun SCENARIO.yaml [options]`` runs a scene; named subcommands do the rest:
``demrun shapes DIR --out OUT`` (shape indices of a folder of meshes), ``demrun clump
MESH --distance D --ratio R --out OUT`` (clump templates), ``demrun synth --count N --out
OUT`` (synthetic crushed-rock meshes), ``demrun derive PARAMS.yaml [--json]`` (the derived
parameters of Eq. 24-26, Table 1), ``demrun calibrate CALIBRATION.yaml`` (fit model
parameters to measured targets, :mod:`dem_core.calibration.driver`).
"""

from __future__ import annotations

import argparse
import sys

SUBCOMMANDS = ("shapes", "clump", "synth", "derive", "calibrate")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ("shapes", "clump", "synth"):
        from dem_core.shapes import cli as shapes_cli

        return getattr(shapes_cli, f"{argv[0]}_main")(argv[1:])
    if argv and argv[0] == "derive":
        from dem_core.calibration.derived import main as derive_main

        return derive_main(argv[1:])
    if argv and argv[0] == "calibrate":
        from dem_core.calibration.driver import main as calibrate_main

        return calibrate_main(argv[1:])
    parser = argparse.ArgumentParser(prog="demrun", description="Run DEM scenarios.")
    parser.add_argument("scenario", nargs="?", help="scenario file (YAML)")
    parser.add_argument("--check", action="store_true", help="validate only (fast), run nothing")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a key before validation, e.g. --set stages.0.steps=100")
    parser.add_argument("--sweep", metavar="KEY=V1,V2,...",
                        help="run one independent scene per value (each in OUT/KEY=V), through "
                             "the executor (a local process pool)")
    parser.add_argument("--workers", type=int, default=None, help="processes for a sweep (default: one per core)")
    parser.add_argument("--restart", metavar="CHECKPOINT",
                        help="continue a stopped run from its checkpoint (same numbers as an "
                             "uninterrupted run)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", metavar="DIR", help="output directory (default runs/NAME)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the results of an earlier run in the output directory")
    parser.add_argument("--list-plugins", action="store_true",
                        help="list installed plugins (name, distribution, version); imports nothing")
    args = parser.parse_args(argv)
    if args.list_plugins:
        from dem_core.registry import list_plugins

        for p in list_plugins():
            print(f"{p.category:14s} {p.name:20s} {p.distribution} {p.version}  ({p.target})")
        return 0
    if args.restart:
        if args.scenario or args.overrides or args.sweep:
            print("demrun: --restart continues the stored scenario; give no scenario, --set "
                  "or --sweep with it", file=sys.stderr)
            return 2
        return _run(args)
    if not args.scenario:
        parser.print_help()
        return 0
    from dem_core.scenario import ScenarioError, check_file

    try:
        sc, _ = check_file(args.scenario, args.overrides)
    except ScenarioError as exc:
        print(f"demrun: the scenario cannot be used:\n{exc}", file=sys.stderr)
        return 2
    if args.check:
        print(f"{args.scenario}: valid scenario {sc.name!r} ({len(sc.stages)} stage(s))")
        return 0
    if args.sweep or sc.sweep is not None:
        return _sweep(args, sc)
    return _run(args)


def _sweep(args, sc) -> int:
    """Independent runs over the values of one key (``--sweep`` or the scenario's own
    ``sweep`` block); see :mod:`dem_core.scenario.sweep`."""
    from pathlib import Path

    from dem_core.scenario.sweep import run_sweep

    if args.sweep:
        if sc.sweep is not None:
            print("demrun: the scenario has its own 'sweep' block; give no --sweep with it "
                  "(or --set sweep=null to drop the block)", file=sys.stderr)
            return 2
        if "=" not in args.sweep:
            print("demrun: --sweep takes KEY=V1,V2,... e.g. "
                  "contacts.0.params.friction_coefficient=0.3,0.5", file=sys.stderr)
            return 2
        key, text = args.sweep.split("=", 1)
        values = [v for v in text.split(",") if v]
    else:
        key, values = sc.sweep.key, list(sc.sweep.values)
    out = Path(args.out) if args.out else Path("runs") / sc.name
    return run_sweep(args.scenario, key, values, args.overrides, out, workers=args.workers,
                     overwrite=args.overwrite, progress=not args.no_progress)


def _fmt(value) -> str:
    """A result for the terminal: scalars to 6 digits, short arrays in full, long ones by
    their shape (the file has them whole)."""
    import numpy as np

    a = np.asarray(value)
    if a.ndim == 0:
        return f"{a.item():.6g}" if a.dtype.kind in "fiu" else str(a.item())
    if a.size <= 12:
        return "[" + ", ".join(f"{x:.6g}" for x in a.ravel()) + "]"
    return f"array of shape {a.shape} (in the file)"


def _run(args) -> int:
    import signal
    from pathlib import Path

    import yaml

    from dem_core import NumericalBlowUp
    from dem_core.io.results import OutputExists, ResultsWriter
    from dem_core.scenario import ScenarioError, check_file
    from dem_core.scenario.run import STOP, StopRequested, build, run_stages

    from dem_core.io import checkpoint as ckpt

    resume = None
    try:
        if args.restart:
            from dem_core.scenario import load_text, validate
            from dem_core.scenario.run import apply_changes_until

            text, k_stage, done, _ = ckpt.read_scenario(args.restart)
            data, lines = load_text(text, args.restart)
            sc, params = validate(data, lines, args.restart)
            out_dir = Path(args.out) if args.out else Path(args.restart).parent
            run = build(sc, params, ckpt.read_source(args.restart))
            apply_changes_until(run, k_stage)
            ckpt.restore(args.restart, run)
            writer = ResultsWriter.resume(out_dir, flush_seconds=sc.outputs.flush_seconds,
                                          upto_step=run.sim.step_count)
            resume = (k_stage, done)
            source = ckpt.read_source(args.restart)
        else:
            sc, params = check_file(args.scenario, args.overrides)
            out_dir = Path(args.out) if args.out else Path("runs") / sc.name
            if (out_dir / "results.h5").exists() and not args.overwrite:
                raise OutputExists(f"{out_dir / 'results.h5'} exists: choose another --out "
                                   "directory, or pass --overwrite to replace it")
            run = build(sc, params, args.scenario)  # every check before any file is written
            text = yaml.safe_dump(sc.model_dump(mode="json"), sort_keys=False)
            writer = ResultsWriter(out_dir, text, overwrite=args.overwrite,
                                   flush_seconds=sc.outputs.flush_seconds)
            source = str(Path(args.scenario).resolve())
    except ScenarioError as exc:
        print(f"demrun: the scenario cannot be used:\n{exc}", file=sys.stderr)
        return 2
    except (OutputExists, OSError, ValueError) as exc:
        print(f"demrun: {exc}", file=sys.stderr)
        return 2
    ckpt_path = out_dir / "checkpoint.h5"

    def save_checkpoint(stage_index, stage_done):
        ckpt.save(ckpt_path, run, stage_index, stage_done, text, source)

    sim = run.sim
    print(f"{sc.name}: {sim.state.n_particles} particles, {sim.n_walls} walls, dt = {sim.dt:.4g} s "
          f"(critical {sim.dt_critical:.4g} s), {sim.threads} thread(s); results in {writer.path}")

    def on_signal(signum, frame):
        if signum == signal.SIGINT and STOP["requested"]:
            raise KeyboardInterrupt  # a second Ctrl-C: stop now
        STOP["requested"] = "terminated (SIGTERM)" if signum == signal.SIGTERM else "interrupted (Ctrl-C)"

    STOP["requested"] = None
    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        results = run_stages(run, progress=not args.no_progress, writer=writer, resume=resume,
                             checkpoint=save_checkpoint)
    except NumericalBlowUp as exc:
        writer.snapshot(sim)
        writer.close("blew_up", str(exc))
        hint = (f" The last good checkpoint is {ckpt_path} (continue from it with a smaller "
                f"time step by editing the scenario)." if ckpt_path.exists() else "")
        print(f"demrun: stopped: {exc}\nThe state at detection and the time series so far are "
              f"in {writer.dir}.{hint}", file=sys.stderr)
        return 3
    except (KeyboardInterrupt, StopRequested) as exc:
        what = exc.what if isinstance(exc, StopRequested) else "interrupted (second Ctrl-C, mid-step)"
        writer.record(sim)
        writer.snapshot(sim)
        cont = ""
        if isinstance(exc, StopRequested):  # on a step boundary: safe to continue from
            save_checkpoint(exc.stage_index, exc.stage_done)
            cont = f"; continue with: demrun --restart {ckpt_path}"
        writer.close("interrupted", f"{what} at step {sim.step_count}, t = {sim.time:.6g} s")
        print(f"demrun: {what} at step {sim.step_count} (t = {sim.time:.6g} s); what was computed "
              f"is in {writer.dir}{cont}", file=sys.stderr)
        return 130
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)
    last = results[-1]
    for name, (value, units) in run.results().items():
        writer.set_result(name, value, units)
    writer.set_result("final_time", last["time"], "s")
    writer.set_result("final_unbalanced_force_ratio", last["unbalanced_force_ratio"], "1")
    writer.set_result("final_contacts", last["contacts"], "1")
    writer.close("completed")
    for r in results:
        print(f"  stage {r['stage']}: {r['steps']} steps to t = {r['time']:.6g} s, stopped by "
              f"{r['stopped_by']}, unbalanced-force ratio {r['unbalanced_force_ratio']:.3g}, "
              f"{r['contacts']} contacts, {r['wall_s']:.2f} s wall")
    print("results:")
    for name, (value, units) in writer.results.items():
        print(f"  {name} = {_fmt(value)} [{units}]")
    print(f"written: {writer.path}")
    return 0

if __name__ == "__main__":
    sys.exit(main())
