"""``demrun``: command-line entry point (scenario runner arrives with the scenarios issue)."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="demrun", description="Run DEM scenarios.")
    parser.add_argument("--list-plugins", action="store_true",
                        help="list installed plugins (name, distribution, version); imports nothing")
    args = parser.parse_args(argv)
    if args.list_plugins:
        from dem_core.registry import list_plugins

        for p in list_plugins():
            print(f"{p.category:14s} {p.name:20s} {p.distribution} {p.version}  ({p.target})")
        return 0
    parser.print_help()
    return 0


if __name__ == "__main__":
    sys.exit(main())
