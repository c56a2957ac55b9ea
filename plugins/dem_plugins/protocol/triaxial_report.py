"""The report of a series of triaxial tests (one run per confining pressure): the
Mohr-Coulomb envelope over the pressures and the paper's Fig. 23.

Peak friction angle of each run from its peak stress ratio M = (q/p)_max (triaxial
compression): sin(phi) = 3 M / (6 + M).  The envelope is the least-squares line through
the peak states in the (s, t) plane, s = (sigma_1 + sigma_3) / 2 and t = (sigma_1 -
sigma_3) / 2 with sigma_3 = sigma_c and sigma_1 = sigma_c + q_peak: t = a + s tan(alpha),
from which sin(phi) = tan(alpha) and c = a / cos(phi) (the usual conversion; with one
pressure the line goes through the origin, c = 0).

The figure: (a) q/p and (b) eps_v against eps_1, one curve per pressure (the paper's Fig.
23), (c) the peak states and the envelope in the (s, t) plane; laboratory curves (CSV:
axial strain, stress ratio or q, volumetric strain; see :func:`read_lab_curve`) are drawn on
the same axes with their RMS deviation from the run at the same pressure.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def peak_friction_angle(m: float) -> float:
    """Peak friction angle [deg] from the peak stress ratio M = q/p (compression)."""
    if not (m == m and 0 < m < 3):
        return math.nan
    return math.degrees(math.asin(3.0 * m / (6.0 + m)))


def mohr_coulomb(sigma_c, q_peak) -> tuple[float, float]:
    """(c [Pa], phi [deg]) of the envelope through the peak states (module doc)."""
    s3 = np.asarray(sigma_c, float)
    q = np.asarray(q_peak, float)
    ok = np.isfinite(s3) & np.isfinite(q)
    s3, q = s3[ok], q[ok]
    if len(s3) == 0:
        return math.nan, math.nan
    s, t = s3 + q / 2.0, q / 2.0
    if len(s3) == 1:
        slope, a = float(t[0] / s[0]), 0.0
    else:
        slope, a = np.polyfit(s, t, 1)
    if not -1.0 < slope < 1.0:
        return math.nan, math.nan
    phi = math.asin(slope)
    return float(a / math.cos(phi)), math.degrees(phi)


def read_lab_curve(path: str | Path) -> dict:
    """A laboratory curve: CSV with a header naming ``axial_strain`` and one of
    ``stress_ratio`` or ``q`` [Pa], optionally ``volumetric_strain`` and
    ``confining_pressure`` [Pa] (strains as fractions, compression positive)."""
    import csv

    p = Path(path)
    with open(p, newline="", encoding="utf-8-sig") as f:  # -sig: spreadsheets write a BOM
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{p}: no rows")
    cols = {k.strip(): k for k in rows[0] if k is not None}
    if "axial_strain" not in cols or not ({"stress_ratio", "q"} & cols.keys()):
        raise ValueError(f"{p}: needs the columns axial_strain and stress_ratio (or q); it has "
                         f"{', '.join(cols)}")
    out = {}
    for name in ("axial_strain", "stress_ratio", "q", "volumetric_strain", "confining_pressure"):
        if name in cols:
            try:
                out[name] = np.array([float(r[cols[name]]) for r in rows])
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{p}: column {name}: {exc} (every row needs a number)") from None
            if not np.all(np.isfinite(out[name])):
                raise ValueError(f"{p}: column {name} has a value that is not a finite number")
    if len(rows) < 2:
        raise ValueError(f"{p}: one row: a curve needs at least two")
    return out


def curves(path: str | Path) -> dict:
    """The shear's curves of one run's results.h5 (from the start of its shear)."""
    import h5py

    with h5py.File(path, "r") as f:
        ts = f["time_series"]
        if "axial_strain" not in ts:
            return {}
        out = {k: ts[k][()] for k in ("axial_strain", "volumetric_strain", "stress_ratio", "q",
                                      "p", "void_ratio") if k in ts}
        res = {k: d[()] for k, d in f.get("results", {}).items()}
    ok = np.isfinite(out["axial_strain"])
    out = {k: v[ok] for k, v in out.items()}
    out["results"] = res
    return out


def lab_of(c: dict) -> dict | None:
    """The laboratory curve a run was compared with (its ``lab_*`` results), or None."""
    res = c.get("results", {})
    x = np.atleast_1d(np.asarray(res.get("lab_axial_strain", []), float))
    if x.size == 0:
        return None
    out = {"axial_strain": x}
    for name in ("stress_ratio", "q", "volumetric_strain"):
        y = np.atleast_1d(np.asarray(res.get(f"lab_{name}", []), float))
        if y.shape == x.shape and np.isfinite(y).any():
            out[name] = y
            out[f"rms_{name}"] = float(res.get(f"lab_rms_{name}", math.nan))
    return out


def report(out: str | Path, runs: list[tuple[float, Path]]) -> dict:
    """Envelope and figure of a series (``runs``: (sigma_c [Pa], results.h5) each);
    writes ``OUT/triaxial.png``; returns {name: (value, units)} for the summary (with
    ``lab_rms_stress_ratio`` and ``lab_rms_volumetric_strain`` per run, NaN for a run
    without a laboratory curve)."""
    out = Path(out)
    data = [(float(sc), curves(p)) for sc, p in runs if Path(p).exists()]
    data = [(sc, c) for sc, c in data if c]
    sig = np.array([sc for sc, _ in data])
    q_peak = np.array([float(np.nanmax(c["q"])) if len(c["q"]) else math.nan for _, c in data])
    c_mc, phi_mc = mohr_coulomb(sig, q_peak)
    result = {"envelope_cohesion": (c_mc, "Pa"), "envelope_friction_angle": (phi_mc, "deg"),
              "peak_deviator_stress": (q_peak, "Pa"), "confining_pressures": (sig, "Pa")}
    labs = [(sc, lab_of(c)) for sc, c in data]
    if any(lc is not None for _, lc in labs):
        for name in ("stress_ratio", "volumetric_strain"):
            result[f"lab_rms_{name}"] = (np.array([
                lc.get(f"rms_{name}", math.nan) if lc else math.nan for _, lc in labs]), "1")
    _figure(out / "triaxial.png", data, [(sc, lc) for sc, lc in labs if lc], c_mc, phi_mc, q_peak)
    return result


def _figure(path: Path, data, labs, c_mc, phi_mc, q_peak) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    for sc, c in data:
        label = f"$\\sigma_c$ = {sc / 1e3:g} kPa"
        ax[0].plot(100 * c["axial_strain"], c["stress_ratio"], label=label)
        ax[1].plot(100 * c["axial_strain"], 100 * c["volumetric_strain"], label=label)
    for sc, lc in labs:
        label = f"lab {sc / 1e3:g} kPa"
        if "stress_ratio" in lc:
            ax[0].plot(100 * lc["axial_strain"], lc["stress_ratio"], "k--", lw=1,
                       label=f"{label} (RMS {lc['rms_stress_ratio']:.3g})")
        if "volumetric_strain" in lc:
            ax[1].plot(100 * lc["axial_strain"], 100 * lc["volumetric_strain"], "k--", lw=1,
                       label=f"{label} (RMS {100 * lc['rms_volumetric_strain']:.3g} %)")
    ax[0].set(xlabel="axial strain $\\varepsilon_1$ [%]", ylabel="stress ratio q/p [-]",
              title="(a) stress ratio (Fig. 23a)")
    ax[1].set(xlabel="axial strain $\\varepsilon_1$ [%]",
              ylabel="volumetric strain $\\varepsilon_v$ [%] (compression +)",
              title="(b) volumetric strain (Fig. 23b)")
    sig = np.array([sc for sc, _ in data])
    if len(sig):
        s, t = sig + q_peak / 2, q_peak / 2
        ax[2].plot(s / 1e3, t / 1e3, "o", label="peak states")
        if c_mc == c_mc:
            x = np.linspace(0, 1.1 * s.max(), 50)
            phi = math.radians(phi_mc)
            ax[2].plot(x / 1e3, (c_mc * math.cos(phi) + x * math.sin(phi)) / 1e3, "-",
                       label=f"c = {c_mc / 1e3:.3g} kPa, $\\varphi$ = {phi_mc:.3g}$^\\circ$")
    ax[2].set(xlabel="s = ($\\sigma_1$ + $\\sigma_3$)/2 [kPa]",
              ylabel="t = ($\\sigma_1$ - $\\sigma_3$)/2 [kPa]", title="(c) Mohr-Coulomb envelope")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
