"""The PNGs of the micro analysis (the paper's Figs. 21, 24-27), one curve per run
(matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: figure -> file name
FILES = {21: "fig21_force_network_psr.png", 24: "fig24_coordination.png",
         25: "fig25_orientations.png", 26: "fig26_connectivity_sliding.png",
         27: "fig27_shear_band.png"}


def _x(run: dict) -> tuple[np.ndarray, str]:
    s = run["series"]
    if np.isfinite(s["axial_strain"]).any():
        return 100.0 * s["axial_strain"], "axial strain eps_1 [%]"
    return s["time"], "time [s]"


def _curves(ax, runs, name, scale=1.0):
    for r in runs:
        x, label = _x(r)
        ax.plot(x, scale * r["series"][name], marker="o", ms=3, label=r["label"])
    ax.set_xlabel(label)
    ax.grid(alpha=0.3)


def write_figures(runs: list[dict], out_dir: str | Path) -> list[Path]:
    """Write the five PNGs into ``out_dir``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    out = Path(out_dir)
    paths = []

    def save(fig, k):
        p = out / FILES[k]
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    # Fig. 21: strong network at the first and last snapshot of the first run, PSR per run
    fig = plt.figure(figsize=(12, 4.5))
    r0 = runs[0]
    fmax = max(float(np.max(r0["final"][f"network_{t}_force"], initial=0.0))
               for t in ("first", "last")) or 1.0
    for k, tag in enumerate(("first", "last")):
        ax = fig.add_subplot(1, 3, k + 1)
        a, b = r0["final"][f"network_{tag}_start"], r0["final"][f"network_{tag}_end"]
        f = r0["final"][f"network_{tag}_force"]
        if len(f):
            seg = np.stack([a[:, [0, 2]], b[:, [0, 2]]], axis=1)
            lc = LineCollection(seg, array=f, cmap="jet", linewidths=0.5 + 2.5 * f / fmax)
            lc.set_clim(0.0, fmax)
            ax.add_collection(lc)
            ax.autoscale()
            fig.colorbar(lc, ax=ax, label="clast contact force [N]")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("z [m]")
        ax.set_title(f"strong contacts, {tag} snapshot\n({r0['label']})", fontsize=9)
    ax = fig.add_subplot(1, 3, 3)
    _curves(ax, runs, "psr")
    ax.set_ylabel("particle stress ratio PSR (Eq. 28)")
    ax.legend(fontsize=8)
    save(fig, 21)

    # Fig. 24: coordination number
    fig, ax = plt.subplots(figsize=(6, 4.5))
    _curves(ax, runs, "coordination_number")
    ax.set_prop_cycle(None)
    for r in runs:
        x, _ = _x(r)
        ax.plot(x, r["series"]["coordination_number_no_rattlers"], ls="--", lw=1)
    ax.set_ylabel("coordination number CN_P (dashed: without rattlers)")
    ax.legend(fontsize=8)
    save(fig, 24)

    # Fig. 25: rose diagrams of the major axes (first snapshot dotted, last solid)
    fig = plt.figure(figsize=(13, 4.5))
    for k, plane in enumerate(("xy", "xz", "yz")):
        ax = fig.add_subplot(1, 3, k + 1, projection="polar")
        for i, r in enumerate(runs):
            h = r["series"][f"rose_{plane}"]
            bins = h.shape[1]
            th = np.arange(2 * bins + 1) * np.pi / bins
            for row, ls in ((0, ":"), (-1, "-")):
                vals = np.r_[h[row], h[row], h[row][:1]]
                ax.plot(th, vals, ls=ls, color=f"C{i}",
                        label=r["label"] if row == -1 else None)
        ax.set_title(f"major axes in the {plane[0]}-{plane[1]} plane")
        if k == 0:
            ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(-0.2, -0.2))
    save(fig, 25)

    # Fig. 26: P(C >= 4) and S_P
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.5))
    _curves(a1, runs, "p_c4", 100.0)
    a1.set_ylabel("P(C >= 4) [%]")
    a1.legend(fontsize=8)
    _curves(a2, runs, "sliding_percent")
    a2.set_ylabel("sliding contacts S_P [%]")
    save(fig, 26)

    # Fig. 27: displacement field in a slice (each run) and the rotational distribution
    n = len(runs)
    fig = plt.figure(figsize=(3.2 * n + 5, 5))
    for i, r in enumerate(runs):
        ax = fig.add_subplot(1, n + 1, i + 1)
        f = r["final"]
        mag = np.hypot(f["slice_dx"], f["slice_dz"])
        if len(mag):
            ax.quiver(f["slice_x"], f["slice_z"], f["slice_dx"], f["slice_dz"], mag,
                      cmap="viridis", angles="xy", scale_units="xy", scale=1.0, width=0.006)
        ax.set_aspect("equal")
        ax.set_title(r["label"], fontsize=9)
        ax.set_xlabel("x [m]")
        if i == 0:
            ax.set_ylabel("z [m]")
    ax = fig.add_subplot(1, n + 1, n + 1)
    for r in runs:
        ax.plot(r["omega"], 100.0 * r["series"]["rotation_fraction"][-1], label=r["label"])
    ax.set_xlabel("rotation omega [rad]")
    ax.set_ylabel("volume rotating more than omega [%]")
    ax.set_xlim(0.0, max(1.0, float(max(np.max(r["final"]["rotation"], initial=0.0)
                                        for r in runs))))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, 27)
    return paths
