"""``demrun``: the command line.

Grammar: ``demrun SCENARIO.yaml [options]`` runs a scene (HDF5 output and restart are in
progress); named
subcommands are reserved for the later issues (``demrun shapes``, ``demrun clump``,
``demrun derive``, ``demrun calibrate``).
"""

from __future__ import annotations

import argparse
import sys

SUBCOMMANDS = ("shapes", "clump", "derive", "calibrate")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in SUBCOMMANDS:
        print(f"demrun {argv[0]}: not available yet (reserved for a later release)", file=sys.stderr)
        return 2
    parser = argparse.ArgumentParser(prog="demrun", description="Run DEM scenarios.")
    parser.add_argument("scenario", nargs="?", help="scenario file (YAML)")
    parser.add_argument("--check", action="store_true", help="validate only (fast), run nothing")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a key before validation, e.g. --set stages.0.steps=100")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--list-plugins", action="store_true",
                        help="list installed plugins (name, distribution, version); imports nothing")
    args = parser.parse_args(argv)
    if args.list_plugins:
        from dem_core.registry import list_plugins

        for p in list_plugins():
            print(f"{p.category:14s} {p.name:20s} {p.distribution} {p.version}  ({p.target})")
        return 0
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
    return _run(args)


def _run(args) -> int:
    from dem_core import NumericalBlowUp
    from dem_core.scenario import ScenarioError, check_file
    from dem_core.scenario.run import build, run_stages

    try:
        sc, params = check_file(args.scenario, args.overrides)
        run = build(sc, params, args.scenario)
    except ScenarioError as exc:
        print(f"demrun: the scenario cannot be used:\n{exc}", file=sys.stderr)
        return 2
    sim = run.sim
    print(f"{sc.name}: {sim.state.n_particles} particles, {sim.n_walls} walls, dt = {sim.dt:.4g} s "
          f"(critical {sim.dt_critical:.4g} s), {sim.threads} thread(s)")
    try:
        results = run_stages(run, progress=not args.no_progress)
    except NumericalBlowUp as exc:
        print(f"demrun: stopped: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"demrun: interrupted at step {sim.step_count} (t = {sim.time:.6g} s)", file=sys.stderr)
        return 130
    for r in results:
        print(f"  stage {r['stage']}: {r['steps']} steps to t = {r['time']:.6g} s, stopped by "
              f"{r['stopped_by']}, unbalanced-force ratio {r['unbalanced_force_ratio']:.3g}, "
              f"{r['contacts']} contacts, {r['wall_s']:.2f} s wall")
    return 0


if __name__ == "__main__":
    sys.exit(main())
