"""A snapshot file read back (``OUT/snapshots/snapshot_<step>.h5``, layout in
:mod:`dem_core.io.results`): every array the micro analysis and the viewer export need,
SI units."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from dem_core.errors import InputError

#: what a snapshot must hold for the analysis (written since snapshots hold bodies)
REQUIRED = ("position", "velocity", "radius", "group", "body", "body_position",
            "orientation", "body_mass", "body_volume", "body_inertia", "body_axes",
            "body_pebbles")
CONTACT_KEYS = ("contact_pairs", "contact_point", "contact_normal", "contact_force",
                "contact_friction", "wall_contact_pairs", "wall_contact_point",
                "wall_contact_normal", "wall_contact_force", "wall_contact_friction",
                "bond_pairs", "bond_force")


class AnalysisError(InputError):
    """A run or snapshot that cannot be analysed; the message names the file and the fix."""


@dataclass
class Snapshot:
    """One snapshot's arrays (n pebbles, nb bodies; see :mod:`dem_core.io.results`)."""

    path: Path | None
    step: int
    time: float  # [s]
    group_names: list[str]
    position: np.ndarray  # (n, 3) [m]
    velocity: np.ndarray  # (n, 3) [m/s]
    radius: np.ndarray  # (n,) [m]
    group: np.ndarray  # (n,) group id
    body: np.ndarray  # (n,) body index
    body_position: np.ndarray  # (nb, 3) [m] centre of mass
    orientation: np.ndarray  # (nb, 4) quaternion (w, x, y, z), body -> world
    body_mass: np.ndarray  # (nb,) [kg]
    body_volume: np.ndarray  # (nb,) [m^3]
    body_inertia: np.ndarray  # (nb, 3) [kg m^2] principal moments
    body_axes: np.ndarray  # (nb, 3, 3): row k the world direction of principal axis k
    body_pebbles: np.ndarray  # (nb,)
    walls: dict = field(default_factory=dict)  # kind, point, axis, radius, extent, velocity, force
    surfaces: dict = field(default_factory=dict)  # name -> (t, 3) particle indices
    contacts: dict | None = None  # CONTACT_KEYS (None: written without contact forces)

    @property
    def n_bodies(self) -> int:
        return int(self.body_mass.shape[0])

    @property
    def body_start(self) -> np.ndarray:
        out = np.zeros(self.n_bodies + 1, dtype=np.int64)
        np.cumsum(self.body_pebbles, out=out[1:])
        return out

    @property
    def body_group(self) -> np.ndarray:
        """(nb,) the group of each body's first pebble."""
        return self.group[self.body_start[:-1]]

    def group_id(self, name: str) -> int:
        if name not in self.group_names:
            raise AnalysisError(f"{self.path}: no group {name!r} in this scene (its groups: "
                                f"{', '.join(self.group_names) or 'none named'})")
        return self.group_names.index(name)

    def bodies_of(self, groups: list[str] | None) -> np.ndarray:
        """(nb,) bool: the bodies whose first pebble is in one of ``groups`` (None: every
        body that is not part of a surface, i.e. not a membrane particle)."""
        if groups is None:
            sel = np.ones(self.n_bodies, dtype=bool)
            for tri in self.surfaces.values():
                sel[np.unique(self.body[np.asarray(tri).ravel()])] = False
            return sel
        ids = [self.group_id(g) for g in groups]
        return np.isin(self.body_group, ids)

    def need_contacts(self) -> dict:
        if self.contacts is None:
            raise AnalysisError(f"{self.path}: the snapshot holds no contact forces; run the "
                                "scenario with 'outputs: {contact_forces: true}'")
        return self.contacts


def read_snapshot(path: str | Path) -> Snapshot:
    """Read one snapshot file; an unreadable file or one without the body arrays raises
    :class:`AnalysisError` saying which and what to do."""
    p = Path(path)
    try:
        with h5py.File(p, "r") as f:
            missing = [k for k in REQUIRED if k not in f]
            if missing:
                what = ("not a dem-geomech snapshot" if "position" not in f else
                        "written before snapshots held bodies (no " + ", ".join(missing) + ")")
                raise AnalysisError(f"{p}: {what}; run the scenario again with this version "
                                    "to analyse it")
            arr = {k: f[k][()] for k in REQUIRED}
            walls = {k: v[()] for k, v in f["walls"].items()} if "walls" in f else {}
            surfaces = ({k: g["triangles"][()] for k, g in f["surfaces"].items()}
                        if "surfaces" in f else {})
            contacts = None
            if "contact_pairs" in f:
                contacts = {k: f[k][()] for k in CONTACT_KEYS if k in f}
                if "contact_friction" not in contacts:
                    contacts["contact_friction"] = np.full(len(contacts["contact_pairs"]), np.nan)
            step, time = int(f.attrs["step"]), float(f.attrs["time"])
            names = json.loads(f.attrs.get("group_names", "[]"))
    except AnalysisError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise AnalysisError(f"{p}: cannot be read as a snapshot ({exc}); it may be cut short: "
                            "delete it or run the scenario again") from None
    return Snapshot(p, step, time, names, walls=walls, surfaces=surfaces, contacts=contacts,
                    **arr)


def snapshot_files(run_dir: str | Path) -> list[Path]:
    """The snapshot files of a run folder in step order."""
    d = Path(run_dir) / "snapshots"
    return sorted(d.glob("snapshot_*.h5")) if d.is_dir() else []
