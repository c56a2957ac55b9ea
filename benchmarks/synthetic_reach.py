#!/usr/bin/env python3
"""Reachable region of the synthetic clast generator (issue 4, item 6): builds a clast for
every point of a grid of targets (EI, FI, Rd, Rg) with
:func:`dem_core.shapes.synthetic.synthetic_clast` (``match="indices"``, its defaults),
measures it as ``demrun shapes`` does and prints, per point, the measured indices, which
texture met it, the draw of the texture's coefficients and the time; then how many points
met every tolerance (EI, FI, Rg within 0.01, Rd within 0.03) and the time per clast.

Usage::

    python benchmarks/synthetic_reach.py [--grid box|corners] [--json OUT.json]

``box`` (default, 60 points, ~15-25 minutes on one core): Rd 0.2-0.4 (step 0.05) x
Rg 0.05, 0.08, 0.11, 0.14 on three forms (EI, FI, seed = 0.75, 0.6, 3; 0.9, 0.75, 8;
0.6, 0.5, 5), the figures quoted in ``dem_core.shapes.synthetic``.  ``corners``: the
corners of the paper's box, Rd 0.2, 0.4 x Rg 0.05, 0.14, on forms at the corners of its
EI-FI triangle (0.5, 0.5; 1.0, 0.5; 0.98, 0.95) and its centre (0.75, 0.62).
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
import warnings
from collections import Counter

import numpy as np

from dem_core.shapes.indices import shape_indices
from dem_core.shapes.synthetic import synthetic_clast, targets_met

GRIDS = {
    "box": dict(forms=[(0.75, 0.6, 3), (0.9, 0.75, 8), (0.6, 0.5, 5)],
                Rd=[0.2, 0.25, 0.3, 0.35, 0.4], Rg=[0.05, 0.08, 0.11, 0.14]),
    "corners": dict(forms=[(0.5, 0.5, 11), (1.0, 0.5, 12), (0.98, 0.95, 13), (0.75, 0.62, 14)],
                    Rd=[0.2, 0.4], Rg=[0.05, 0.14]),
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grid", choices=sorted(GRIDS), default="box")
    parser.add_argument("--json", help="write every point's targets, indices and time here")
    args = parser.parse_args(argv)
    grid = GRIDS[args.grid]
    rows = []
    print(f"{'EI':>5} {'FI':>5} {'Rd':>5} {'Rg':>5} seed | {'EI':>6} {'FI':>6} {'Rd':>6} "
          f"{'Rg':>6} | met texture draw time")
    for (rd, rg), (ei, fi, seed) in itertools.product(
            itertools.product(grid["Rd"], grid["Rg"]), grid["forms"]):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mesh = synthetic_clast(EI=ei, FI=fi, Rd=rd, Rg=rg, seed=seed)
            seconds = time.perf_counter() - t0
            measured = shape_indices(mesh)  # again, from the mesh as it is returned
        got = {k: float(measured[k]) for k in ("EI", "FI", "Rd", "Rg")}
        met = targets_met(dict(EI=ei, FI=fi, Rd=rd, Rg=rg), got)
        info = mesh.metadata["synthetic"]
        rows.append(dict(target=dict(EI=ei, FI=fi, Rd=rd, Rg=rg, seed=seed), measured=got,
                         met=met, texture_shape=info["texture_shape"],
                         texture_draw=info["texture_draw"], seconds=seconds))
        print(f"{ei:5.2f} {fi:5.2f} {rd:5.2f} {rg:5.2f} {seed:4d} | {got['EI']:6.3f} "
              f"{got['FI']:6.3f} {got['Rd']:6.3f} {got['Rg']:6.3f} | {'yes' if met else 'NO ':3s} "
              f"{info['texture_shape']:7s} {info['texture_draw']:4d} {seconds:5.0f} s", flush=True)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(rows, fh, indent=1)
    t = np.array([r["seconds"] for r in rows])
    print(f"met {sum(r['met'] for r in rows)} of {len(rows)}; seconds per clast: median "
          f"{np.median(t):.1f}, 90th percentile {np.percentile(t, 90):.1f}, max {t.max():.1f}, "
          f"total {t.sum():.0f}")
    print("texture that met each point:", dict(Counter(r["texture_shape"] for r in rows)),
          "draws:", dict(Counter(r["texture_draw"] for r in rows)))
    for r in rows:
        if not r["met"]:
            print("missed:", r["target"], {k: round(v, 3) for k, v in r["measured"].items()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
