"""The micro analysis of a run folder: one row per snapshot of every measure of
:mod:`dem_core.analysis.micro`, written to ``RUN_DIR/analysis.h5``.

Which snapshots: every one in ``RUN_DIR/snapshots``; for a triaxial run (its time series
has ``axial_strain``) those of the shear, the first being the consolidation's last
(epsilon_1 = 0), each at the epsilon_1 of its step (interpolated between records).  The
first analysed snapshot is the reference of rotations and displacements.  Which clasts:
``groups`` (default: the protocol's ``clast_group`` if it names one, else every body not
part of a surface).

Layout of ``analysis.h5`` (every dataset with ``units``): attributes ``run`` (the folder),
``groups``, ``sliding_tolerance``, ``zone``, ``rotation_threshold`` [rad];
``/series/<name>`` one row per snapshot: ``step``, ``time`` [s], ``axial_strain`` [1]
(NaN outside a triaxial), ``coordination_number``, ``coordination_number_no_rattlers``,
``p_c4``, ``sliding_percent`` [%], ``clast_contacts``, ``rattlers``, ``psr``,
``sigma_zz_top``, ``sigma_zz_bottom`` [Pa], ``average_stress`` (k, 3, 3) [Pa] (NaN without a
specimen volume), ``boundary_sigma_1``, ``boundary_sigma_3`` [Pa] (the run's own loading-plate and
confining stresses at that step, where it has them), ``boundary_sigma_base`` [Pa] (a
triaxial's base plate: the membrane's friction on the clasts makes it differ from the
loading plate's; the contact-based sigma_zz lies between the two),
``specimen_volume`` [m^3], ``fabric`` (k, 3, 3),
``fabric_anisotropy``, ``rose_xy``, ``rose_xz``, ``rose_yz`` (k, bins),
``rotation_fraction`` (k, len(omega)), ``low_rotation_fraction``; ``/omega`` [rad];
``/final``: the last snapshot's ``rotation`` [rad] and ``volume`` [m^3] per clast, the
slice's displacement field (``slice_x``, ``slice_z``, ``slice_dx``, ``slice_dz`` [m]) and the
strong network of the first and last snapshots (``network_<first|last>_start``, ``_end``
[m], ``_force`` [N]).
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import yaml

from dem_core.analysis import micro
from dem_core.analysis.snapshot import AnalysisError, read_snapshot, snapshot_files

UNITS = {"step": "1", "time": "s", "axial_strain": "1", "coordination_number": "1",
         "coordination_number_no_rattlers": "1", "p_c4": "1", "sliding_percent": "%",
         "clast_contacts": "1", "rattlers": "1", "psr": "1", "sigma_zz_top": "Pa",
         "sigma_zz_bottom": "Pa", "average_stress": "Pa", "boundary_sigma_1": "Pa",
         "boundary_sigma_3": "Pa", "fabric": "1", "fabric_anisotropy": "1", "rose_xy": "1",
         "rose_xz": "1", "rose_yz": "1", "rotation_fraction": "1",
         "low_rotation_fraction": "1", "specimen_volume": "m^3", "boundary_sigma_base": "Pa"}


def _series_of(run_dir: Path) -> tuple[dict, dict]:
    """(time series {name: array}, scenario dict) of the run's results.h5 (empty if none)."""
    p = run_dir / "results.h5"
    if not p.exists():
        return {}, {}
    try:
        with h5py.File(p, "r") as f:
            ts = {k: v[()] for k, v in f["time_series"].items()} if "time_series" in f else {}
            sc = yaml.safe_load(str(f.attrs.get("scenario", ""))) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise AnalysisError(f"{p}: cannot be read ({exc})") from None
    return ts, sc if isinstance(sc, dict) else {}


def _at(ts: dict, name: str, step: int) -> float:
    """A time-series column at ``step``, interpolated over its finite records (NaN where
    the column is absent or not yet recorded)."""
    if name not in ts or ts[name].ndim != 1:
        return float("nan")
    s, v = ts["step"], ts[name]
    ok = np.isfinite(v)
    if not ok.any() or step < s[ok][0] or step > s[ok][-1]:
        return float("nan")
    return float(np.interp(step, s[ok], v[ok]))


def _base_stress(snap, sc: dict) -> float:
    """A triaxial's base-plate stress [Pa]: the base's normal force over pi R^2 (NaN
    for other runs)."""
    pr = sc.get("protocol") or {}
    params = pr.get("params") or {}
    if pr.get("type") != "triaxial" or "base" not in params:
        return float("nan")
    w = int(params["base"])
    r = float((params.get("preparation") or {}).get("radius", np.nan))
    f = snap.walls.get("force")
    if f is None or w >= len(f):
        return float("nan")
    return float(abs(np.dot(f[w], snap.walls["axis"][w])) / (np.pi * r * r))


def default_groups(sc: dict) -> list[str] | None:
    g = ((sc.get("protocol") or {}).get("params") or {}).get("clast_group")
    return [g] if isinstance(g, str) else None


def _pick(files: list[Path], ts: dict) -> tuple[list[Path], list[float]]:
    """The snapshots analysed and their axial strains (see the module doc)."""
    steps = [int(p.stem.split("_")[-1]) for p in files]
    if "axial_strain" not in ts or not np.isfinite(ts["axial_strain"]).any():
        return files, [float("nan")] * len(files)
    first = int(ts["step"][np.isfinite(ts["axial_strain"])][0])
    before = [k for k, s in enumerate(steps) if s < first]
    keep = ([before[-1]] if before else []) + [k for k, s in enumerate(steps) if s >= first]
    eps = [0.0 if steps[k] < first else _at(ts, "axial_strain", steps[k]) for k in keep]
    return [files[k] for k in keep], eps


def analyze_run(run_dir: str | Path, groups: list[str] | None = None,
                sliding_tolerance: float = 1e-3, zone: float = 1.0 / 3.0,
                rotation_threshold: float = 0.28, bins: int = 18,
                omega: np.ndarray | None = None, write: bool = True) -> dict:
    """Analyse every snapshot of ``run_dir`` (module doc); returns {"series": {...},
    "final": {...}, "omega": ..., "label": ...} and writes ``RUN_DIR/analysis.h5``."""
    d = Path(run_dir)
    files = snapshot_files(d)
    if not files:
        raise AnalysisError(f"{d}: no snapshots (snapshots/snapshot_*.h5) to analyse: give a "
                            "run folder of demrun, or set outputs.snapshot_every / a stage's "
                            "snapshot_every")
    if not (0.0 < zone <= 0.5):
        raise AnalysisError(f"zone = {zone}: the PSR zones are fractions of the height in (0, 0.5]")
    if not (0.0 <= rotation_threshold <= np.pi):
        raise AnalysisError(f"rotation threshold = {rotation_threshold} rad: give an angle in "
                            "[0, pi] (the paper's 0.28)")
    if not (0.0 <= sliding_tolerance < 1.0):
        raise AnalysisError(f"sliding tolerance = {sliding_tolerance}: give a value in [0, 1)")
    ts, sc = _series_of(d)
    groups = groups if groups is not None else default_groups(sc)
    files, eps = _pick(files, ts)
    omega = np.linspace(0.0, np.pi, 181) if omega is None else np.asarray(omega, float)
    rows: dict[str, list] = {k: [] for k in UNITS}
    ref = None
    final: dict = {}
    for path, e in zip(files, eps, strict=True):
        snap = read_snapshot(path)
        sel = snap.bodies_of(groups)
        if not sel.any():
            raise AnalysisError(f"{path}: no clasts in groups {groups}")
        if ref is None:
            ref, ref_sel = snap, sel
        elif not np.array_equal(sel, ref_sel):
            raise AnalysisError(f"{path}: its clasts are not those of the first analysed snapshot "
                                f"({ref.path.name}: {int(ref_sel.sum())} clasts, here "
                                f"{int(sel.sum())}); analyse runs whose clasts stay the same")
        pts = micro.clast_contact_points(snap, sel)
        pairs = micro.clast_pairs(snap, sel, pts)
        co = micro.coordination(snap, sel, pairs)
        sig = micro.particle_stress(snap)
        ps = micro.psr(sig, snap, sel, zone)
        vol = _at(ts, "specimen_volume", snap.step)
        fb = micro.fabric(pts["normal"])
        axes = micro.major_axes(snap, sel)
        ang = micro.rotation_angles(ref.orientation[sel], snap.orientation[sel])
        v = snap.body_volume[sel]
        row = {"step": snap.step, "time": snap.time, "axial_strain": e,
               "coordination_number": co["coordination_number"],
               "coordination_number_no_rattlers": co["coordination_number_no_rattlers"],
               "p_c4": co["p_c4"], "sliding_percent": micro.sliding_percent(pts, sliding_tolerance),
               "clast_contacts": co["clast_contacts"], "rattlers": co["rattlers"],
               "psr": ps["psr"], "sigma_zz_top": ps["sigma_zz_top"],
               "sigma_zz_bottom": ps["sigma_zz_bottom"],
               "average_stress": (micro.average_stress(sig, snap, sel, vol) if np.isfinite(vol)
                                  else np.full((3, 3), np.nan)),
               "boundary_sigma_1": _at(ts, "sigma_1", snap.step),
               "boundary_sigma_3": _at(ts, "confining_pressure", snap.step),
               "boundary_sigma_base": _base_stress(snap, sc),
               "fabric": fb["fabric"], "fabric_anisotropy": fb["anisotropy"],
               "rose_xy": micro.rose(axes, "xy", bins), "rose_xz": micro.rose(axes, "xz", bins),
               "rose_yz": micro.rose(axes, "yz", bins),
               "rotation_fraction": micro.rotation_distribution(ang, v, omega),
               "low_rotation_fraction": 1.0 - float(micro.rotation_distribution(
                   ang, v, np.array([rotation_threshold]))[0]),
               "specimen_volume": vol}
        for k in UNITS:
            rows[k].append(row[k])
        net = micro.strong_network(snap, pairs)
        tag = "first" if snap is ref else "last"
        for k in ("start", "end", "force"):
            final[f"network_{tag}_{k}"] = net[k]
        if snap is ref:  # a run of one snapshot: its last is its first
            for k in ("start", "end", "force"):
                final[f"network_last_{k}"] = net[k]
        last, last_ang = snap, ang
    sl = micro.slice_displacements(last, ref, ref_sel)
    final.update({"rotation": last_ang, "volume": last.body_volume[ref_sel],
                  "slice_x": sl["x"], "slice_z": sl["z"], "slice_dx": sl["dx"],
                  "slice_dz": sl["dz"]})
    series = {k: np.asarray(v, dtype=float) for k, v in rows.items()}
    out = {"series": series, "final": final, "omega": omega, "label": run_label(d, sc),
           "dir": d, "groups": groups}
    if write:
        write_analysis(d / "analysis.h5", out, sliding_tolerance, zone, rotation_threshold)
    return out


def run_label(d: Path, sc: dict) -> str:
    """A run's legend: its confining pressure for a triaxial, else its folder name."""
    p = ((sc.get("protocol") or {}).get("params") or {}).get("confining_pressure")
    try:  # YAML reads 1.25e4 (no sign in the exponent) as a string
        return f"sigma_c = {float(p) / 1e3:g} kPa"
    except (TypeError, ValueError):
        return d.name


def write_analysis(path: Path, out: dict, tol: float, zone: float, threshold: float) -> None:
    from dem_core.io.results import atomic_h5, stamp

    def fill(f):
        stamp(f)
        f.attrs["run"] = str(out["dir"])
        f.attrs["groups"] = json.dumps(out["groups"])
        f.attrs["sliding_tolerance"] = tol
        f.attrs["zone"] = zone
        f.attrs["rotation_threshold"] = threshold
        g = f.create_group("series")
        for k, v in out["series"].items():
            g.create_dataset(k, data=v).attrs["units"] = UNITS[k]
        f.create_dataset("omega", data=out["omega"]).attrs["units"] = "rad"
        fg = f.create_group("final")
        for k, v in out["final"].items():
            unit = ("rad" if k == "rotation" else "m^3" if k == "volume" else
                    "N" if k.endswith("force") else "m")
            fg.create_dataset(k, data=np.asarray(v)).attrs["units"] = unit

    atomic_h5(path, fill)


def run_dirs(target: str | Path) -> list[Path]:
    """The run folders under ``target``: itself when it holds snapshots, else its
    sub-folders that do (the runs of a sweep, e.g. a triaxial's pressures), in name order."""
    t = Path(target)
    if not t.is_dir():
        raise AnalysisError(f"{t}: no such folder (give the --out folder of a demrun run)")
    if snapshot_files(t):
        return [t]
    subs = sorted(p for p in t.iterdir() if p.is_dir() and snapshot_files(p)
                  and p.name != "shared")
    if not subs:
        raise AnalysisError(f"{t}: neither it nor its sub-folders hold snapshots "
                            "(snapshots/snapshot_*.h5)")
    return subs
