#!/usr/bin/env python3
"""The membrane against the rigid servo-controlled cylinder: two results folders of the
same triaxial series (``demrun scenarios/triaxial.yaml`` and the same with ``--set
protocol.params.boundary=rigid``), drawn side by side, with what each cost.

Usage::

    python benchmarks/triaxial_boundaries.py runs/triaxial runs/triaxial_rigid \\
        [--out docs/triaxial_boundaries.png]

Prints, per boundary: the wall time of its runs (the stages after the shared preparation,
summed over the pressures: the core-seconds it cost) and its peak stress ratio, peak
friction angle, final volumetric strain per pressure; and the envelope of each.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import h5py
import numpy as np


def _series(folder: Path) -> list[dict]:
    out = []
    with h5py.File(folder / "results.h5") as f:
        for k in sorted(f["runs"]):
            path = folder / Path(f["runs"].get(k, getlink=True).filename)
            with h5py.File(path) as r:
                ts, res = r["time_series"], r["results"]
                ok = np.isfinite(ts["axial_strain"][()])
                out.append({"sc": float(res["confining_pressure"][()]),
                            "status": str(r.attrs["status"]),
                            "e1": ts["axial_strain"][()][ok], "ratio": ts["stress_ratio"][()][ok],
                            "ev": ts["volumetric_strain"][()][ok],
                            "wall": float(np.sum(r["stages/wall_s"][()])),
                            "peak": float(res["peak_stress_ratio"][()]),
                            "phi": float(res["peak_friction_angle"][()]),
                            "ev_end": float(res["final_volumetric_strain"][()])})
        env = (float(f["results/envelope_cohesion"][()]),
               float(f["results/envelope_friction_angle"][()]))
    return out, env


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("membrane", type=Path)
    ap.add_argument("rigid", type=Path)
    ap.add_argument("--out", type=Path, default=Path("triaxial_boundaries.png"))
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    for col, (name, folder) in enumerate((("membrane", args.membrane), ("rigid cylinder", args.rigid))):
        runs, (c, phi) = _series(folder)
        wall = sum(r["wall"] for r in runs)
        print(f"{name}: {len(runs)} pressures, {wall:.0f} core-seconds after the preparation; "
              f"envelope c = {c / 1e3:.3g} kPa, phi = {phi:.3g} deg")
        for r in runs:
            print(f"  sigma_c {r['sc'] / 1e3:6.1f} kPa ({r['status']}): peak q/p {r['peak']:.3f}, "
                  f"phi_peak {r['phi']:.1f} deg, eps_v at the end {100 * r['ev_end']:+.2f} %, "
                  f"{r['wall']:.0f} s")
            label = f"{r['sc'] / 1e3:g} kPa"
            ax[0, col].plot(100 * r["e1"], r["ratio"], label=label)
            ax[1, col].plot(100 * r["e1"], 100 * r["ev"], label=label)
        ax[0, col].set(title=f"{name}: {wall / 60:.1f} core-minutes, $\\varphi$ = {phi:.3g}$^\\circ$",
                       ylabel="q/p [-]")
        ax[1, col].set(xlabel="axial strain [%]", ylabel="volumetric strain [%] (compression +)")
    for a in ax.ravel():
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
