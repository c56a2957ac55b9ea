"""``demrun shapes``, ``demrun clump`` and ``demrun synth``: the shape tools on the
command line (dispatched from :mod:`dem_core.cli`)."""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from dem_core.argtypes import (
    Formatter,
    finite_float,
    positive_float,
    positive_int,
    seed as seed_number,
    unit_interval,
    workers,
)
from dem_core.io.paths import check_output_folder

MESH_SUFFIXES = (".stl", ".ply", ".obj")
#: columns of shape_indices.csv/.h5 and their units
COLUMNS = {"file": "", "units": "", "EI": "1", "FI": "1", "Rd": "1", "Rg": "1",
           "volume": "m^3", "equivalent_diameter": "m", "area": "m^2", "L": "m", "I": "m",
           "S": "m", "R_insc": "m"}


def _mesh_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES and p.is_file())


def _indices_of(job):
    """One mesh -> one row (runs in a worker process for --workers > 1)."""
    path, units = job
    from dem_core.shapes.indices import shape_indices
    from dem_core.shapes.mesh import MeshError, load_mesh

    import warnings

    try:
        with warnings.catch_warnings():  # a bad mesh's numpy warnings say nothing the error does not
            warnings.simplefilter("ignore", RuntimeWarning)
            cm = load_mesh(path, units=units)
            ind = shape_indices(cm)
    except MeshError as exc:
        return {"file": Path(path).name, "error": str(exc)}
    row = {"file": Path(path).name,
           "units": cm.units + (" (guessed)" if cm.units_guessed else "")}
    for k in COLUMNS:
        if k not in row:
            row[k] = float(ind[k])
    row["repairs"] = "; ".join(cm.repairs)
    return row


def _write_table(rows: list[dict], out: Path) -> None:
    import h5py
    import numpy as np

    with open(out / "shape_indices.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([k + (f" [{u}]" if u and u != "1" else "") for k, u in COLUMNS.items()])
        for r in rows:
            w.writerow([r[k] if isinstance(r[k], str) else f"{r[k]:.6g}" for k in COLUMNS])
    tmp = out / "shape_indices.h5.tmp"
    from dem_core.io.results import stamp

    with h5py.File(tmp, "w") as f:
        stamp(f)
        for k, u in COLUMNS.items():
            vals = [r[k] for r in rows]
            data = np.array(vals, dtype=h5py.string_dtype()) if isinstance(vals[0], str) else np.array(vals)
            f.create_dataset(k, data=data).attrs["units"] = u or "text"
    tmp.replace(out / "shape_indices.h5")


def plot_histograms(rows: list[dict], path: Path) -> None:
    """The paper's Fig. 5: histograms of EI, FI, Rd and Rg."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.ticker import MaxNLocator

    fig, axes = plt.subplots(2, 2, figsize=(8, 6))
    # fixed ranges, so that two folders' figures compare at a glance: EI, FI and Rd run
    # over 0..1; Rg over the paper's 0..0.2 (wider when a clast is rougher)
    for ax, key, lab, hi in zip(axes.ravel(), ("EI", "FI", "Rd", "Rg"),
                                ("elongation index EI [-]", "flatness index FI [-]",
                                 "roundness Rd [-]", "roughness Rg [-]"), (1.0, 1.0, 1.0, 0.2)):
        v = np.array([r[key] for r in rows])
        hi = max(hi, float(v.max()))
        ax.hist(v, bins=np.linspace(0.0, hi, 21), color="0.6", edgecolor="k")
        ax.set_xlim(0.0, hi)
        ax.set_xlabel(lab)
        ax.set_ylabel("number of clasts")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_title(f"{key}: mean {v.mean():.3f}, range {v.min():.3f}-{v.max():.3f}", fontsize=9)
    fig.suptitle(f"Shape indices of {len(rows)} clasts")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def shapes_main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="demrun shapes", formatter_class=Formatter,
                                 description="Shape indices (EI, FI, Rd, Rg; paper Eq. 1-6) of "
                                             "every mesh (STL, PLY, OBJ) in a folder.")
    ap.add_argument("folder", type=Path, help="folder of mesh files")
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--units", choices=("m", "mm", "auto"), default="auto",
                    help="units of the mesh files (auto: guessed per file from its size, "
                         "and reported)")
    ap.add_argument("--workers", type=workers, default=1, help="processes")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar or lines")
    args = ap.parse_args(argv)
    if not args.folder.is_dir():
        print(f"demrun shapes: {args.folder} is not a folder", file=sys.stderr)
        return 2
    files = _mesh_files(args.folder)
    if not files:
        print(f"demrun shapes: no mesh files ({', '.join(MESH_SUFFIXES)}) in {args.folder}",
              file=sys.stderr)
        return 2
    from dem_core.executor import default_executor
    from dem_core.progress import progress_bar

    check_output_folder(args.out, create=True)
    bar = progress_bar(len(files), "shapes", "mesh", not args.no_progress)
    ex = default_executor(args.workers)
    try:
        rows = ex.map(_indices_of, [(str(f), args.units) for f in files], progress=lambda: bar.update(1))
    finally:
        ex.close()
        bar.close()
    good = [r for r in rows if "error" not in r]
    for r in rows:
        if "error" in r:
            print(f"demrun shapes: skipped: {r['error']}", file=sys.stderr)
        else:
            print(f"  {r['file']}: units {r['units']}, EI {r['EI']:.3f}, FI {r['FI']:.3f}, "
                  f"Rd {r['Rd']:.3f}, Rg {r['Rg']:.3f}, d_eq {r['equivalent_diameter'] * 1e3:.1f} mm"
                  + (f"; repaired: {r['repairs']}" if r["repairs"] else ""))
    if not good:
        print("demrun shapes: no mesh could be used (each is named above with what is wrong)",
              file=sys.stderr)
        return 2
    _write_table(good, args.out)
    plot_histograms(good, args.out / "shape_histograms.png")
    print(f"written: {args.out / 'shape_indices.csv'}, {args.out / 'shape_indices.h5'}, "
          f"{args.out / 'shape_histograms.png'} ({len(good)} of {len(rows)} meshes)")
    return 0 if len(good) == len(rows) else 1


def clump_main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(
        formatter_class=Formatter, prog="demrun clump",
        description="Clump template(s) from mesh(es) by bubble packing with the paper's "
                    "'distance' and 'ratio' (section 3.1); prints N_p and R_f (Eq. 7).  "
                    "Several values of --distance/--ratio run a sweep and write the Fig. 7 "
                    "table and plot.")
    ap.add_argument("meshes", nargs="+", type=Path, help="mesh files or folders of meshes")
    ap.add_argument("--distance", type=finite_float, nargs="+", default=[100.0],
                    help="angular smoothness in degrees, 0 < D < 180")
    ap.add_argument("--ratio", type=finite_float, nargs="+", default=[0.2],
                    help="smallest/largest pebble radius, 0 < R <= 1")
    ap.add_argument("--units", choices=("m", "mm", "auto"), default="auto",
                    help="units of the mesh coordinates (auto: guessed per file, and said)")
    ap.add_argument("--sphere", action="store_true",
                    help="one pebble per clast: the sphere of the mesh's volume (N_p = 1, the "
                         "coarsest clast resolution); --distance and --ratio do not apply")
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar or lines")
    args = ap.parse_args(argv)
    if args.sphere and (len(args.distance) > 1 or len(args.ratio) > 1):
        print("demrun clump: --sphere makes one template per mesh; give no --distance or "
              "--ratio sweep with it", file=sys.stderr)
        return 2
    for d in args.distance:
        if not 0 < d < 180:
            print(f"demrun clump: --distance {d}: must be between 0 and 180 degrees "
                  "(the paper uses 80..160)", file=sys.stderr)
            return 2
    for r in args.ratio:
        if not 0 < r <= 1:
            print(f"demrun clump: --ratio {r}: must be in (0, 1] (the paper uses 0.1..0.5)",
                  file=sys.stderr)
            return 2
    files = []
    for m in args.meshes:
        files += _mesh_files(m) if m.is_dir() else [m]
    if not files:
        print(f"demrun clump: no mesh files ({', '.join(MESH_SUFFIXES)}) in "
              f"{', '.join(str(m) for m in args.meshes)}", file=sys.stderr)
        return 2
    from dem_core.progress import track
    from dem_core.shapes.clump import bubble_pack, equal_volume_sphere, filling_rate, save_template
    from dem_core.shapes.mesh import MeshError, load_mesh

    import warnings

    meshes = []
    for f in files:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                meshes.append(load_mesh(f, units=args.units))
        except MeshError as exc:
            print(f"demrun clump: {exc}", file=sys.stderr)
            return 2
    check_output_folder(args.out, create=True)
    combos = [(d, r) for d in args.distance for r in args.ratio]
    if len(combos) > 1:  # the Fig. 7 study: the table and the plot, no template files
        from dem_core.shapes.clump import plot_sweep, sweep, write_sweep_csv

        print(f"sweep over {len(combos)} (distance, ratio) pairs and {len(meshes)} mesh(es)")
        table = sweep([cm.mesh for cm in meshes], distances=args.distance, ratios=args.ratio)
        for k in range(len(table["distance"])):
            print(f"  distance {table['distance'][k]:g}, ratio {table['ratio'][k]:g}: "
                  f"N_p = {table['n_pebbles'][k]:.1f}, R_f = {100 * table['filling_rate'][k]:.1f} %, "
                  f"{table['seconds'][k]:.2f} s per template")
        write_sweep_csv(table, args.out / "clump_sweep.csv")
        plot_sweep(table, args.out / "clump_sweep.png")
        print(f"written: {args.out / 'clump_sweep.csv'}, {args.out / 'clump_sweep.png'}")
        return 0
    d, r = combos[0]
    temps = []
    for cm in track(meshes, "clump", "template", not args.no_progress):
        t = (equal_volume_sphere(cm.mesh, source=Path(cm.path).name) if args.sphere else
             bubble_pack(cm.mesh, distance=d, ratio=r, source=Path(cm.path).name))
        path = save_template(t, args.out / f"{Path(cm.path).stem}.clump.h5")
        temps.append(t)
        print(f"  {path.name}: N_p = {t.n_pebbles}, DT/DS = {t.filling_rate:.4f}, "
              f"volume {t.volume:.4g} m^3, d_eq {t.equivalent_diameter * 1e3:.1f} mm, "
              f"{t.build_seconds:.2f} s")
    n_p = sum(t.n_pebbles for t in temps) / len(temps)
    print(("spheres of equal volume" if args.sphere else f"distance {d:g}, ratio {r:g}") +
          f": N_p = {n_p:.1f} pebbles (mean), R_f = "
          f"{100 * filling_rate(temps):.1f} % (Eq. 7, mean DT/DS over {len(temps)} mesh(es)); "
          f"templates in {args.out}")
    return 0


def synth_main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(
        formatter_class=Formatter, prog="demrun synth",
        description="Synthetic crushed-rock meshes (STL) with shape indices drawn in set "
                    "ranges (default: the paper's EI, FI 0.5-1.0, Rd 0.2-0.4, Rg 0.05-0.14).")
    ap.add_argument("--count", type=positive_int, default=10, help="meshes to write")
    ap.add_argument("--seed", type=seed_number, default=0, help="random seed, 0 .. 2^32 - 1 (the same "
                                                       "seed, the same meshes)")
    ap.add_argument("--equivalent-diameter", type=positive_float, default=0.04,
                    help="diameter of the sphere of equal volume [m]")
    for key in ("EI", "FI", "Rd", "Rg"):
        ap.add_argument(f"--{key}", type=unit_interval, nargs=2, metavar=("MIN", "MAX"), default=None,
                        help=f"range of {key} to draw from (default: the paper's)")
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar or lines")
    args = ap.parse_args(argv)
    for key in ("EI", "FI", "Rd", "Rg"):
        lo_hi = getattr(args, key)
        if lo_hi is not None and lo_hi[0] > lo_hi[1]:
            ap.error(f"--{key} {lo_hi[0]:g} {lo_hi[1]:g}: MIN must not exceed MAX")
    if args.count > 10000:
        ap.error(f"--count {args.count}: at most 10000 meshes per call (each takes seconds)")
    if not 1e-4 <= args.equivalent_diameter <= 5.0:
        ap.error(f"--equivalent-diameter {args.equivalent_diameter:g} m: a clast is 0.1 mm to 5 m "
                 "(the value is in metres)")
    from dem_core.progress import track
    from dem_core.shapes.synthetic import PAPER_RANGES, synthetic_set, targets_met

    ranges = {k: tuple(getattr(args, k) or PAPER_RANGES[k]) for k in PAPER_RANGES}
    check_output_folder(args.out, create=True)
    clasts = synthetic_set(args.count, seed=args.seed, ranges=ranges,
                           equivalent_diameter=args.equivalent_diameter)
    with open(args.out / "targets.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["file", "EI", "FI", "Rd", "Rg", "equivalent_diameter [m]", "seed",
                    "EI_measured", "FI_measured", "Rd_measured", "Rg_measured", "met", "texture"])
        missed = []
        try:
            for k, (t, seed, mesh) in enumerate(track(clasts, "synth", "mesh", not args.no_progress,
                                                      total=args.count)):
                name = f"synthetic_{k:04d}.stl"
                mesh.export(args.out / name)
                got = mesh.metadata["shape_indices"]
                met = targets_met(t, got)
                if not met:
                    missed.append(name)
                w.writerow([name] + [f"{t[x]:.4f}" for x in ("EI", "FI", "Rd", "Rg")]
                           + [f"{args.equivalent_diameter:.6g}", seed]
                           + [f"{got[x]:.4f}" for x in ("EI", "FI", "Rd", "Rg")]
                           + [int(met), mesh.metadata["synthetic"]["texture_shape"]])
        except ValueError as exc:
            print(f"demrun synth: {exc}", file=sys.stderr)
            return 2
    print(f"written: {args.count} meshes and targets.csv in {args.out}; measured indices "
          f"within tolerance of their targets for {args.count - len(missed)} of {args.count}"
          + (f" (missed: {', '.join(missed)})" if missed else ""))
    return 0
