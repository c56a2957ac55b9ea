"""``demrun``: the command line.

Grammar: ``demrun SCENARIO.yaml [options]`` runs (for now: checks) a scene; named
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
    print("demrun: running scenarios arrives with the next release; use --check for now",
          file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
