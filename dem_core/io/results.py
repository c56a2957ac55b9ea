"""Crash-safe HDF5 results.

Layout of ``OUT/results.h5`` (h5py, every dataset with a ``units`` attribute):

* attributes: ``scenario`` (the resolved scenario as YAML), ``versions`` (JSON of the
  library versions), ``status`` (``running``, ``completed``, ``interrupted``,
  ``blew_up``), ``message``;
* ``/time_series/<name>``: one row per record (``time`` [s], ``step``,
  ``kinetic_energy`` [J], ``unbalanced_force_ratio`` [-], ``contacts``, ``wall_force``
  [N] of shape (records, walls, 3)), and the columns that boundaries and the protocol
  offer (e.g. ``servo_stress`` [Pa]);
* ``/stages``: one row per finished stage;
* ``/results/<name>``: the headline results of a protocol (scalars and curves), printed
  by ``demrun`` at the end;
* ``/profile`` (``demrun --profile``): ``row``, ``seconds`` [s] and ``calls`` of each
  kernel and hook of the step (:mod:`dem_core.profile`), attributes ``steps`` and
  ``step_seconds``.

Snapshots go to ``OUT/snapshots/snapshot_<step>.h5``, enough to analyse the scene from
the file alone (:mod:`dem_core.analysis`), attributes ``time`` [s], ``step``,
``group_names`` (JSON list: group id -> name):

* per particle (pebble): ``position`` [m], ``velocity`` [m/s], ``radius`` [m],
  ``group``, ``body`` (the index of its body: the pebbles of a clast share one);
* per body: ``body_position`` (centre of mass) [m], ``body_velocity`` [m/s],
  ``orientation`` (quaternion w, x, y, z, body -> world), ``body_mass`` [kg],
  ``body_volume`` [m^3], ``body_inertia`` (principal moments) [kg m^2], ``body_axes``
  (nb, 3, 3): row k the world direction of principal axis k, ``body_pebbles``,
  ``body_mass_scale`` (mass scaling's factor on the real mass and inertia; 1: real);
* ``walls/``: ``kind`` (names in its attribute ``kinds``; -1 removed), ``point`` [m],
  ``axis``, ``radius`` [m], ``extent`` [m], ``velocity`` [m/s], ``force`` [N];
* ``surfaces/<name>/triangles`` (t, 3) particle indices, outward winding (a membrane);
* with ``outputs.contact_forces``, every force-carrying contact: ``contact_pairs``
  (i, j), ``contact_point`` [m], ``contact_normal`` (unit, i to j), ``contact_force``
  [N] (the force on i), ``contact_friction`` (the pair's Coulomb mu; NaN for a law
  without one), and for walls ``wall_contact_pairs`` (wall, particle),
  ``wall_contact_point``, ``wall_contact_normal`` (particle to wall),
  ``wall_contact_force`` (on the particle), ``wall_contact_friction``, and the bonds:
  ``bond_pairs``, ``bond_force`` (on i).

Crash safety: a file is never modified in place.  It is written whole to
``NAME.tmp`` and moved over ``NAME`` with ``os.replace`` (atomic on POSIX), so a crash or
a kill at any moment leaves the previous complete file.  ``results.h5`` is small (time
series and results), so rewriting it at each flush is cheap.  A kill (SIGKILL, power
loss) in the middle of a write can leave that ``NAME.tmp`` behind: it is never read, and
the next writer into the folder (a new run with ``--overwrite`` or a ``--restart``)
removes it.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import h5py
import numpy as np

SERIES_UNITS = {
    "time": "s", "step": "1", "kinetic_energy": "J", "unbalanced_force_ratio": "1",
    "contacts": "1", "wall_force": "N",
}


#: the distributions whose versions can change a result (recorded in every output file)
VERSIONED = ("numpy", "numba", "llvmlite", "scipy", "trimesh", "h5py", "pydantic", "pyyaml")


def versions() -> dict:
    """{name: version} of this package, Python and every dependency that shapes a result
    (read from the installed metadata: nothing is imported)."""
    from importlib import metadata

    import dem_core

    out = {"dem_geomech": dem_core.__version__, "python": platform.python_version(),
           "machine": platform.machine()}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def stamp(f) -> None:
    """Write the ``versions`` attribute (JSON of :func:`versions`) on an open h5py file."""
    f.attrs["versions"] = json.dumps(versions())


def atomic_h5(path: Path, fill) -> None:
    """Write an HDF5 file whole: ``fill(f)`` into ``NAME.tmp``, then moved over ``NAME``
    (atomic on POSIX); on any failure the temporary file is removed and the previous
    file is left as it was."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with h5py.File(tmp, "w") as f:
            fill(f)
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Remove the ``*.h5.tmp`` files that a killed writer left in ``folder`` and its
    ``snapshots/`` (see the module doc); returns what was removed."""
    removed = []
    for sub in (folder, folder / "snapshots"):
        for tmp in sub.glob("*.h5.tmp") if sub.is_dir() else ():
            try:
                tmp.unlink()
                removed.append(tmp)
            except OSError:
                pass
    return removed


def format_value(value) -> str:
    """A result for the terminal: scalars to 6 digits, short arrays in full, long ones by
    their shape (the file has them whole)."""
    a = np.asarray(value)
    if a.ndim == 0:
        return f"{a.item():.6g}" if a.dtype.kind in "fiu" else str(a.item())
    if a.size <= 12 and a.dtype.kind in "fiu":
        return "[" + ", ".join(f"{x:.6g}" for x in a.ravel()) + "]"
    if a.size <= 12:
        return "[" + ", ".join(str(x) for x in a.ravel()) + "]"
    return f"array of shape {a.shape} (in the file)"


def _friction(sim, pairs_groups: np.ndarray) -> np.ndarray:
    """The Coulomb friction coefficient of each (group, group) row (NaN where the law has
    none or no law covers the pair)."""
    out = np.full(len(pairs_groups), np.nan)
    if not len(pairs_groups):
        return out
    keys, inv = np.unique(pairs_groups, axis=0, return_inverse=True)
    for k, (g1, g2) in enumerate(keys):
        found = sim.contact_params(int(g1), int(g2))
        mu = getattr(found[1], "friction_coefficient", None) if found is not None else None
        out[inv.ravel() == k] = np.nan if mu is None else float(mu)
    return out


def write_snapshot(f, sim, contacts: bool = False, scene: dict | None = None) -> None:
    """Fill an open h5py file with one snapshot of ``sim`` (layout: module doc)."""
    from dem_core.kernels.rotation import rotate_many
    from dem_core.kernels.walls import KIND_NAMES

    st = sim.state
    scene = scene or {}
    stamp(f)
    f.attrs["time"] = sim.time
    f.attrs["step"] = sim.step_count
    f.attrs["group_names"] = json.dumps(list(scene.get("group_names", [])))
    nb = st.n_bodies
    q = st.body_orientation  # NaN where not integrated (Simulation.sphere_orientation)
    if st.spheres_only and not getattr(sim, "sphere_orientation", True):
        q = np.full_like(q, np.nan)
    axes = np.stack([rotate_many(q, np.tile(e, (nb, 1))) for e in np.eye(3)],
                    axis=1)  # row k: the world direction of principal axis k
    for name, arr, unit in (
            ("position", st.position, "m"), ("velocity", st.velocity, "m/s"),
            ("radius", st.radius, "m"), ("group", st.group, "1"), ("body", st.body, "1"),
            ("body_position", st.body_position, "m"), ("body_velocity", st.body_velocity, "m/s"),
            ("orientation", q, "1"), ("body_mass", st.body_mass, "kg"),
            ("body_volume", st.body_volume, "m^3"), ("body_inertia", st.body_inertia, "kg m^2"),
            ("body_mass_scale", st.body_mass_scale, "1"),
            ("body_axes", axes, "1"), ("body_pebbles", np.diff(st.body_start), "1")):
        f.create_dataset(name, data=arr).attrs["units"] = unit
    w = f.create_group("walls")
    w.attrs["kinds"] = json.dumps(KIND_NAMES)
    for name, arr, unit in (("kind", sim.wall_kind, "1"), ("point", sim.wall_point, "m"),
                            ("axis", sim.wall_axis, "1"), ("radius", sim.wall_radius, "m"),
                            ("extent", sim.wall_extent, "m"),
                            ("velocity", sim.wall_velocity, "m/s"),
                            ("force", sim.wall_force, "N")):
        w.create_dataset(name, data=np.asarray(arr)).attrs["units"] = unit
    sg = f.create_group("surfaces")
    for name, tri in scene.get("surfaces", {}).items():
        sg.create_group(name).create_dataset("triangles", data=np.asarray(tri, np.int64))
    if contacts:
        c = sim.contact_forces()
        for name, unit in (("contact_pairs", "1"), ("contact_point", "m"),
                           ("contact_normal", "1"), ("contact_force", "N"),
                           ("wall_contact_pairs", "1"), ("wall_contact_point", "m"),
                           ("wall_contact_normal", "1"), ("wall_contact_force", "N"),
                           ("bond_pairs", "1"), ("bond_force", "N")):
            f.create_dataset(name, data=c[name]).attrs["units"] = unit
        ij, wp = c["contact_pairs"], c["wall_contact_pairs"]
        f.create_dataset("contact_friction", data=_friction(sim, st.group[ij]))
        f.create_dataset("wall_contact_friction", data=_friction(
            sim, np.c_[st.group[wp[:, 1]], sim.wall_group[wp[:, 0]]]))


class OutputExists(FileExistsError):
    pass


class ResultsWriteError(OSError):
    """``results.h5`` could not be written; the file on disk is the last complete version,
    marked ``failed`` with the reason where that could still be written."""


def _stack(rows: list, empty_shape: tuple) -> np.ndarray:
    """Rows of a column as one array; rows whose length changed (a wall added or removed
    during the run) are padded with NaN to the longest."""
    if not rows:
        return np.zeros(empty_shape)
    arrays = [np.asarray(r, dtype=float) for r in rows]
    shapes = {a.shape for a in arrays}
    if len(shapes) == 1:
        return np.stack(arrays)
    ndim = max(a.ndim for a in arrays)
    arrays = [a.reshape(a.shape + (1,) * (ndim - a.ndim)) if a.ndim else a.reshape((1,) * ndim)
              for a in arrays]
    full = tuple(max(a.shape[d] for a in arrays) for d in range(ndim))
    out = np.full((len(arrays),) + full, np.nan)
    for k, a in enumerate(arrays):
        out[(k,) + tuple(slice(0, n) for n in a.shape)] = a
    return out


class ResultsWriter:
    """Collects a run's records in memory and writes them atomically (see module doc)."""

    def __init__(self, out_dir: str | Path, scenario_text: str, overwrite: bool = False,
                 flush_seconds: float = 10.0, _initial=None, keep_files: bool = False):
        self.dir = Path(out_dir)
        self.path = self.dir / "results.h5"
        if self.path.exists() and not overwrite:
            raise OutputExists(
                f"{self.path} exists: choose another --out directory, or pass --overwrite to "
                "replace it")
        self.dir.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(self.dir)
        if overwrite and _initial is None and not keep_files:  # a new run replaces the old one
            import shutil

            shutil.rmtree(self.dir / "snapshots", ignore_errors=True)
            (self.dir / "checkpoint.h5").unlink(missing_ok=True)
        self.scenario_text = scenario_text
        self.flush_seconds = float(flush_seconds)
        self.series: dict[str, list] = {k: [] for k in SERIES_UNITS}
        self.units = dict(SERIES_UNITS)
        self.stages: list[dict] = []
        if _initial is not None:
            self.series, self.stages, self.units = _initial
        self.results: dict[str, tuple[object, str]] = {}
        self.status = "running"
        self.message = ""
        self._last_flush = 0.0
        #: () -> {"group_names": [...], "surfaces": {name: (t, 3) particle indices}}: what a
        #: snapshot says about the scene beyond the simulation (set by the runner)
        self.describe = None
        #: a dem_core.profile.Profile whose rows each flush writes to /profile
        self.profile = None
        self.flush()

    @classmethod
    def resume(cls, out_dir: str | Path, flush_seconds: float = 10.0,
               upto_step: int | None = None, stages_before: int | None = None) -> ResultsWriter:
        """Continue the results of an interrupted run (its records are read back; those
        after ``upto_step``, the checkpoint's step, are dropped, and so are the summaries
        of stage ``stages_before`` and later, the checkpoint's stage: a killed run may
        have recorded, or ended its stage, past its last checkpoint)."""
        path = Path(out_dir) / "results.h5"
        with h5py.File(path, "r") as f:
            text = str(f.attrs["scenario"])
            steps = f["time_series"]["step"][()]
            keep = len(steps) if upto_step is None else int(np.searchsorted(steps, upto_step, "right"))
            ts = f["time_series"]
            series = {k: list(ts[k][()][:keep]) for k in ts}
            units = {k: str(ts[k].attrs["units"]) for k in ts}
            stages = []
            sg = f["stages"]
            keys = list(sg)
            for r in range(len(sg[keys[0]]) if keys else 0):
                stages.append({k: (sg[k][r].decode() if isinstance(sg[k][r], bytes) else sg[k][r])
                               for k in keys})
            if stages_before is not None:
                stages = stages[:stages_before]
        w = cls(out_dir, text, overwrite=True, flush_seconds=flush_seconds, _initial=(series, stages, units))
        return w

    def record(self, sim, extra: dict | None = None) -> None:
        """Append one row (a second record of the same step is ignored).  ``extra``:
        {name: (value, units)} columns offered by boundaries and the protocol; a column
        that appears late is padded with NaN for the earlier rows."""
        s = self.series
        if s["step"] and s["step"][-1] == sim.step_count:
            return
        n_before = len(s["step"])
        for name, (value, unit) in (extra or {}).items():
            if name not in s:
                s[name] = [np.full(np.shape(value), np.nan)] * n_before
                self.units[name] = unit
            s[name].append(np.array(value, dtype=float))
        for name in s:
            if name not in SERIES_UNITS and len(s[name]) == n_before:  # not offered now
                s[name].append(np.full(np.shape(s[name][-1]), np.nan) if s[name] else np.nan)
        s["time"].append(sim.time)
        s["step"].append(sim.step_count)
        s["kinetic_energy"].append(sim.state.kinetic_energy())
        s["unbalanced_force_ratio"].append(sim.unbalanced_force_ratio)
        s["contacts"].append(sim.n_contacts)
        s["wall_force"].append(sim.wall_force.copy())
        if time.monotonic() - self._last_flush > self.flush_seconds:
            self.flush()

    def snapshot(self, sim, contacts: bool = False) -> Path:
        """Write ``snapshots/snapshot_<step>.h5`` (see the module doc); ``self.describe``,
        when set, gives ``{"group_names": [...], "surfaces": {name: triangles}}``."""
        path = self.dir / "snapshots" / f"snapshot_{sim.step_count:010d}.h5"
        path.parent.mkdir(exist_ok=True)
        scene = self.describe() if self.describe is not None else {}

        def fill(f):
            write_snapshot(f, sim, contacts, scene)

        atomic_h5(path, fill)
        return path

    def add_stage(self, summary: dict) -> None:
        self.stages.append(summary)
        self.flush()

    def set_result(self, name: str, value, units: str) -> None:
        self.results[name] = (value, units)

    def close(self, status: str, message: str = "") -> None:
        self.status, self.message = status, message
        self.flush()

    def flush(self) -> None:
        def fill(f):
            f.attrs["scenario"] = self.scenario_text
            stamp(f)
            f.attrs["status"] = self.status
            f.attrs["message"] = self.message
            g = f.create_group("time_series")
            for name, rows in self.series.items():
                if name == "wall_force":
                    data = _stack(rows, (0, 0, 3))
                elif name in ("step", "contacts"):
                    data = np.asarray(rows, dtype=np.int64)
                else:
                    data = _stack(rows, (0,))
                d = g.create_dataset(name, data=data)
                d.attrs["units"] = self.units[name]
            sg = f.create_group("stages")
            for key in self.stages[0] if self.stages else ():
                vals = [st[key] for st in self.stages]
                if isinstance(vals[0], str):
                    sg.create_dataset(key, data=np.array(vals, dtype=h5py.string_dtype()))
                else:
                    sg.create_dataset(key, data=np.asarray(vals, dtype=float))
            rg = f.create_group("results")
            for name, (value, units) in self.results.items():
                d = rg.create_dataset(name, data=value)
                d.attrs["units"] = units
            if self.profile is not None:
                rows = self.profile.rows()
                pg = f.create_group("profile")
                pg.attrs["steps"] = self.profile.steps
                pg.attrs["step_seconds"] = self.profile.step_seconds
                pg.create_dataset("row", data=np.array([r[0] for r in rows],
                                                       dtype=h5py.string_dtype()))
                pg.create_dataset("seconds", data=np.array([r[1] for r in rows])).attrs["units"] = "s"
                pg.create_dataset("calls", data=np.array([r[2] for r in rows], dtype=np.int64))

        try:
            atomic_h5(self.path, fill)
        except Exception as exc:  # noqa: BLE001 - a full disk, a ragged plugin column, ...
            reason = (f"{self.path} could not be written ({type(exc).__name__}: {exc}); the file "
                      "holds the last complete version")
            self._mark_failed(reason)
            raise ResultsWriteError(reason) from exc
        self._last_flush = time.monotonic()

    def _mark_failed(self, reason: str) -> None:
        """Set status 'failed' and the reason on the file on disk (in place: two small
        attributes), so that what a reader finds says why the series stops there."""
        self.status, self.message = "failed", reason
        try:
            with h5py.File(self.path, "r+") as f:
                f.attrs["status"] = "failed"
                f.attrs["message"] = reason
        except Exception:  # noqa: BLE001 - nothing more can be done on this disk
            pass
