"""``demrun``: the command line (argument parsing and printing; the work is done by
:mod:`dem_core.runner` and the modules each subcommand names).

Grammar: ``demrun SCENARIO.yaml [options]`` runs a scene; named subcommands do the rest
(:data:`SUBCOMMANDS`).
"""

from __future__ import annotations

import argparse
import os
import sys

from dem_core.argtypes import Formatter, add_executor_options, executor_choice
from dem_core.errors import (
    EXIT_BAD_INPUT,
    EXIT_BLEW_UP,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    InputError,
)

#: name -> (one line, "module:function" taking argv)
SUBCOMMANDS = {
    "shapes": ("shape indices EI, FI, Rd, Rg (Eq. 1-6) of a folder of meshes",
               "dem_core.shapes.cli:shapes_main"),
    "clump": ("clump templates from meshes (bubble packing; N_p and R_f, Eq. 7)",
              "dem_core.shapes.cli:clump_main"),
    "synth": ("synthetic crushed-rock meshes with shape indices in given ranges",
              "dem_core.shapes.cli:synth_main"),
    "derive": ("the derived parameters of Eq. 24-26 (Table 1) from a PARAMS file",
               "dem_core.calibration.derived:main"),
    "calibrate": ("fit model parameters to measured targets (CALIBRATION.yaml)",
                  "dem_core.calibration.driver:main"),
    "analyze": ("micro analysis of a run's snapshots (Figs. 21, 24-27; analysis.h5)",
                "dem_core.analysis.cli:analyze_main"),
    "export": ("a run's snapshots as VTU/XDMF files for ParaView and OVITO",
               "dem_core.analysis.cli:export_main"),
    "study": ("speed against accuracy: variants of a scenario over its knobs (STUDY.yaml)",
              "dem_core.study:main"),
    "examples": ("copy the shipped scenarios and templates into a folder",
                 "dem_core.example_files:main"),
}

EXIT_CODES = f"""exit status:
  {EXIT_OK}    completed
  {EXIT_FAILED}    a run or a batch did not complete (its results file says why), or a bug
  {EXIT_BAD_INPUT}    bad input, refused before anything ran (the message names the file,
       line and key, and what is allowed)
  {EXIT_BLEW_UP}    stopped by the numerical monitor (state, series and last checkpoint kept)
  {EXIT_INTERRUPTED}  interrupted by Ctrl-C or SIGTERM (continue with --restart)"""


def _epilog() -> str:
    cmds = "\n".join(f"  demrun {name:10s} {line}" for name, (line, _) in SUBCOMMANDS.items())
    return (f"subcommands (demrun NAME --help for each):\n{cmds}\n\n{EXIT_CODES}\n\n"
            "DEM_DEBUG=1 prints the traceback of an unexpected error.")


def _parser() -> argparse.ArgumentParser:
    from dem_core import __version__

    p = argparse.ArgumentParser(
        prog="demrun", formatter_class=Formatter, epilog=_epilog(),
        usage="demrun SCENARIO.yaml [options]\n       demrun SUBCOMMAND [options]",
        description="Run a DEM scenario (YAML, SI units): validate it, run its stages, write "
                    "OUT/results.h5, snapshots and checkpoints.")
    p.add_argument("scenario", nargs="?", metavar="SCENARIO.yaml", help="scenario file (YAML)")
    p.add_argument("--version", action="version", version=f"dem-geomech {__version__}")
    p.add_argument("--check", action="store_true",
                   help="validate only (the scenario, its particle files and templates); run nothing")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key before validation, e.g. --set stages.0.steps=100 "
                        "(repeatable)")
    p.add_argument("--sweep", metavar="KEY=V1,V2,...",
                   help="run one independent scene per value (each in OUT/NN_KEY=V), through "
                        "the executor (a local process pool, or --executor dask)")
    add_executor_options(p, "a sweep")
    p.add_argument("--restart", metavar="CHECKPOINT",
                   help="continue a stopped run from its checkpoint (same numbers as an "
                        "uninterrupted run)")
    p.add_argument("--out", metavar="DIR", help="output directory (default: runs/NAME)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the results of an earlier run in the output directory")
    p.add_argument("--no-progress", action="store_true", help="no progress bar or lines")
    p.add_argument("--profile", action="store_true",
                   help="time every contact law, bond set, wall kernel, hook, the integration "
                        "and the neighbour lists; print the table at the end (also in "
                        "results.h5 /profile); one run, not a sweep")
    p.add_argument("--list-plugins", action="store_true",
                   help="list installed plugins (name, distribution, version); imports nothing")
    p.add_argument("--check-plugins", action="store_true",
                   help="run every installed plugin through its contract (load, defaults, a "
                        "tiny scene); for plugin authors")
    return p


def main(argv: list[str] | None = None) -> int:
    """``demrun``; returns the exit status (see ``demrun --help``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] in SUBCOMMANDS:
            import importlib

            module, fn = SUBCOMMANDS[argv[0]][1].split(":")
            return getattr(importlib.import_module(module), fn)(argv[1:])
        return _main(argv)
    except InputError as exc:
        print(f"demrun: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("demrun: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SystemExit as exc:  # argparse: --help, --version (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else (EXIT_BAD_INPUT if exc.code else EXIT_OK)
    except Exception as exc:  # a bug: one line, the traceback on request
        if os.environ.get("DEM_DEBUG") == "1":
            raise
        print(f"demrun: unexpected error (a bug; please report it with DEM_DEBUG=1's "
              f"traceback): {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILED


def _main(argv: list[str]) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.list_plugins:
        from dem_core.registry import list_plugins

        for p in list_plugins():
            print(f"{p.category:14s} {p.name:20s} {p.distribution} {p.version}  ({p.target})")
        return EXIT_OK
    if args.check_plugins:
        from dem_core.plugin_check import check_all

        found = check_all()
        for (category, name), problems in found.items():
            print(f"{category:14s} {name:20s} " + ("ok" if not problems else "FAILS"))
            for p in problems:
                print(f"    {p}")
        return EXIT_OK if not any(found.values()) else EXIT_FAILED
    if args.restart:
        if args.scenario or args.overrides or args.sweep:
            raise InputError("--restart continues the stored scenario; give no scenario, --set "
                             "or --sweep with it")
        if args.check:
            return _check_restart(args.restart)
        return _run(args)
    if not args.scenario:
        if args.check or args.overrides or args.sweep or args.out or args.overwrite:
            raise InputError("give the scenario file to use, e.g. demrun "
                             "scenarios/two_sphere_impact.yaml --check")
        parser.print_help()
        return EXIT_OK
    from dem_core.scenario import check_file

    try:
        sc, _ = check_file(args.scenario, args.overrides)
    except InputError as exc:
        raise InputError(f"the scenario cannot be used:\n{exc}") from None
    if args.check:
        print(f"{args.scenario}: valid scenario {sc.name!r} ({len(sc.stages)} stage(s))")
        return EXIT_OK
    if args.sweep or sc.sweep is not None:
        return _sweep(args, sc)
    if args.workers is not None or args.executor or args.scheduler:
        print("demrun: note: --workers, --executor and --scheduler are for a sweep; one run "
              f"uses the scenario's 'threads' ({sc.threads}; e.g. --set threads=2)",
              file=sys.stderr)
    return _run(args)


def _check_restart(checkpoint: str) -> int:
    """``demrun --restart CK --check``: the checkpoint and its stored scenario, nothing run."""
    from dem_core.io.checkpoint import inspect
    from dem_core.scenario import load_text, validate

    info = inspect(checkpoint)
    data, lines = load_text(info.scenario, f"{checkpoint} (stored scenario)")
    sc, _ = validate(data, lines, f"{checkpoint} (stored scenario)")
    print(f"{checkpoint}: valid checkpoint of {sc.name!r} at step {info.step} (stage "
          f"{info.stage_index}, {info.stage_done} steps into it)")
    return EXIT_OK


def _sweep(args, sc) -> int:
    """Independent runs over the values of one key (``--sweep`` or the scenario's own
    ``sweep`` block); see :mod:`dem_core.scenario.sweep`."""
    from pathlib import Path

    from dem_core.scenario.sweep import run_sweep

    if args.profile:
        raise InputError("--profile times one run; this is a sweep: drop the sweep (--set "
                         "sweep=null) and set the value of the run to profile with --set")
    if args.sweep:
        if sc.sweep is not None:
            raise InputError("the scenario has its own 'sweep' block; give no --sweep with it "
                             "(or --set sweep=null to drop the block)")
        if "=" not in args.sweep:
            raise InputError("--sweep takes KEY=V1,V2,... e.g. "
                             "contacts.0.params.friction_coefficient=0.3,0.5")
        import csv

        key, text = args.sweep.split("=", 1)
        # comma separated; a value with a comma in it is quoted: "a,b","c"
        values = [v.strip() for v in next(csv.reader([text], skipinitialspace=True), [])
                  if v.strip()]
        if not key.strip() or not values:
            raise InputError(f"--sweep {args.sweep!r}: give a key and at least one value, e.g. "
                             "contacts.0.params.friction_coefficient=0.3,0.5")
        from pydantic import ValidationError

        from dem_core.scenario.models import SweepSpec

        try:
            SweepSpec(key=key.strip(), values=values)
        except ValidationError as err:
            raise InputError(f"--sweep {args.sweep!r}: "
                             + "; ".join(e["msg"].removeprefix("Value error, ") for e in err.errors())
                             ) from None
    else:
        key, values = sc.sweep.key, list(sc.sweep.values)
    from dem_core.io.paths import check_output_folder

    out = check_output_folder(args.out if args.out is not None else Path("runs") / sc.name)
    name, n, scheduler = executor_choice(args, sc.executor)
    return run_sweep(args.scenario, key.strip(), values, args.overrides, out,
                     workers=n, overwrite=args.overwrite, progress=not args.no_progress,
                     executor=name, scheduler=scheduler)


def _run(args) -> int:
    from dem_core.io.results import format_value
    from dem_core.runner import run_scenario
    from dem_core.scenario import ScenarioError

    try:
        r = run_scenario(args.scenario, out=args.out, overrides=args.overrides,
                         restart=args.restart, overwrite=args.overwrite,
                         progress=not args.no_progress, profile=args.profile)
    except ScenarioError as exc:
        raise InputError(f"the scenario cannot be used:\n{exc}") from None
    if r.status != "completed":
        return r.exit_code
    for s in r.stages:
        print(f"  stage {s['stage']}: {s['steps']} steps to t = {s['time']:.6g} s, stopped by "
              f"{s['stopped_by']}, unbalanced-force ratio {s['unbalanced_force_ratio']:.3g}, "
              f"{s['contacts']} contacts, {s['wall_s']:.2f} s wall")
    print("results:")
    for name, (value, units) in r.results.items():
        print(f"  {name} = {format_value(value)}" + (f" [{units}]" if units else ""))
    print(f"written: {r.path}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
