"""``demrun analyze`` and ``demrun export``."""

from __future__ import annotations

import argparse
import sys

from dem_core.argtypes import Formatter


def analyze_main(argv: list[str]) -> int:
    from dem_core.analysis import analyze
    from dem_core.analysis.run import UNITS

    p = argparse.ArgumentParser(
        prog="demrun analyze", formatter_class=Formatter,
        description="Micro analysis of a run's snapshots (coordination, P(C>=4), sliding "
                    "contacts, particle stress and PSR, fabric, rotations, shear band): "
                    "RUN_DIR/analysis.h5 for each run and the PNGs of the paper's Figs. 21, "
                    "24-27 (one curve per run) in the first folder.  A folder of runs (a "
                    "triaxial's pressures) is analysed run by run.")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run folder(s) (demrun --out)")
    p.add_argument("--groups", nargs="+", metavar="GROUP",
                   help="the clasts' groups (default: the protocol's clast_group, else every "
                        "body not part of a membrane)")
    p.add_argument("--sliding-tolerance", type=float, default=1e-3, metavar="TOL",
                   help="a contact slides when |F_t| >= (1 - TOL) mu F_n")
    p.add_argument("--zone", type=float, default=1.0 / 3.0, metavar="FRACTION",
                   help="height fraction of the PSR's top and bottom zones (Eq. 28)")
    p.add_argument("--rotation-threshold", type=float, default=0.28, metavar="RAD",
                   help="clasts turned by at most this are 'low rotation' [rad]")
    p.add_argument("--no-figures", action="store_true", help="only analysis.h5")
    a = p.parse_args(argv)
    runs = analyze(*a.runs, figures=not a.no_figures, groups=a.groups,
                   sliding_tolerance=a.sliding_tolerance, zone=a.zone,
                   rotation_threshold=a.rotation_threshold)
    for r in runs:
        s = r["series"]
        print(f"{r['dir']}: {len(s['step'])} snapshots -> {r['dir'] / 'analysis.h5'}")
        for name in ("coordination_number", "p_c4", "sliding_percent", "psr",
                     "fabric_anisotropy", "low_rotation_fraction"):
            print(f"  {name}: {s[name][0]:.4g} -> {s[name][-1]:.4g} [{UNITS[name]}]")
    for path in runs[0].get("figures", []):
        print(f"written: {path}")
    return 0


def export_main(argv: list[str]) -> int:
    from dem_core.analysis.export import FORMATS, export_run

    p = argparse.ArgumentParser(
        prog="demrun export", formatter_class=Formatter,
        description="Write a run's snapshots as files that ParaView and OVITO open: pebbles "
                    "(points with radius, body id, velocity, group), clasts (bodies), the "
                    "membrane (a triangle surface with its node forces), contacts (lines with "
                    "their force) and walls (surfaces), one file per snapshot and kind, and one "
                    "time-series collection per kind (.pvd, or .xdmf).")
    p.add_argument("run", metavar="RUN_DIR", help="run folder (demrun --out)")
    p.add_argument("--format", choices=FORMATS, default="vtu")
    p.add_argument("--out", metavar="DIR", help="where to write (default RUN_DIR/export)")
    a = p.parse_args(argv)
    written = export_run(a.run, a.out, a.format)
    for w in written["collections"]:
        print(f"written: {w}")
    print(f"{written['files']} files for {written['snapshots']} snapshots", file=sys.stderr)
    return 0
