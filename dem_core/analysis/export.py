"""A run's snapshots as files that ParaView and OVITO open (written with meshio).

Per snapshot and kind, ``<kind>_<step>.vtu`` (or ``.xdmf`` with its ``.h5``):

* ``pebbles``: points with ``radius`` [m], ``body``, ``group``, ``velocity`` [m/s]
  (glyph them as spheres scaled by ``radius``);
* ``clasts``: one point per body at its centre of mass: ``body``, ``mass`` [kg],
  ``volume`` [m^3], ``orientation`` (quaternion w, x, y, z; in XDMF ``orientation_w`` and
  ``orientation_xyz``), ``major_axis`` (unit), ``pebbles``;
* ``surface_<name>``: a membrane as triangles over its particles, with ``node_force`` [N]
  (the contact forces the other particles exert on each node) and ``particle`` (its
  index in ``pebbles``);
* ``contacts`` (snapshots with contact forces): a line between the two pebble centres
  per contact, cell data ``force`` [N] (on the first pebble), ``force_magnitude``,
  ``group_i``, ``group_j``, ``body_i``, ``body_j`` (to keep, say, the clast-clast ones);
* ``walls``: each wall as triangles (a plane as a square over the scene's extent, a disk,
  a cylinder over its length or the scene's height), cell data ``wall``.

One collection per kind gathers the snapshots in time: ``<kind>.pvd`` (ParaView;
OVITO reads the ``.vtu`` series) or, for XDMF, ``<kind>.xdmf`` (a temporal collection).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from dem_core.analysis.micro import major_axes
from dem_core.analysis.snapshot import AnalysisError, Snapshot, read_snapshot, snapshot_files
from dem_core.measures import forces_from_outside

FORMATS = ("vtu", "xdmf")
SEGMENTS = 48  # polygon sides of a disk or cylinder


def _meshio():
    try:
        import meshio
    except ImportError:  # pragma: no cover - a dependency of the package
        raise AnalysisError("demrun export needs meshio: pip install meshio") from None
    return meshio


def pebbles(snap: Snapshot):
    m = _meshio()
    n = len(snap.radius)
    return m.Mesh(snap.position, [("vertex", np.arange(n).reshape(-1, 1))],
                  point_data={"radius": snap.radius, "body": snap.body.astype(np.int64),
                              "group": snap.group.astype(np.int64), "velocity": snap.velocity})


def clasts(snap: Snapshot):
    m = _meshio()
    nb = snap.n_bodies
    every = np.ones(nb, dtype=bool)
    return m.Mesh(snap.body_position, [("vertex", np.arange(nb).reshape(-1, 1))],
                  point_data={"body": np.arange(nb, dtype=np.int64), "mass": snap.body_mass,
                              "volume": snap.body_volume, "orientation": snap.orientation,
                              "major_axis": major_axes(snap, every),
                              "pebbles": snap.body_pebbles.astype(np.int64)})


def node_forces(snap: Snapshot, nodes: np.ndarray) -> np.ndarray:
    """(len(nodes), 3) [N] the contact forces on each node from particles not in ``nodes``."""
    if snap.contacts is None:
        return np.zeros((len(nodes), 3))
    return forces_from_outside(snap.contacts["contact_pairs"], snap.contacts["contact_force"],
                               nodes, len(snap.radius))


def surface(snap: Snapshot, name: str):
    m = _meshio()
    tri = np.asarray(snap.surfaces[name]).reshape(-1, 3)
    nodes, local = np.unique(tri, return_inverse=True)
    return m.Mesh(snap.position[nodes], [("triangle", local.reshape(-1, 3))],
                  point_data={"node_force": node_forces(snap, nodes),
                              "particle": nodes.astype(np.int64)})


def contacts(snap: Snapshot):
    m = _meshio()
    c = snap.need_contacts()
    ij = c["contact_pairs"].reshape(-1, 2)
    k = len(ij)
    pts = np.concatenate([snap.position[ij[:, 0]], snap.position[ij[:, 1]]]) if k else np.zeros((0, 3))
    lines = np.c_[np.arange(k), np.arange(k, 2 * k)]
    f = c["contact_force"].reshape(-1, 3)
    cd = {"force": [f], "force_magnitude": [np.linalg.norm(f, axis=1)]}
    for end, col in (("i", 0), ("j", 1)):
        cd[f"group_{end}"] = [snap.group[ij[:, col]].astype(np.int64)]
        cd[f"body_{end}"] = [snap.body[ij[:, col]].astype(np.int64)]
    return m.Mesh(pts, [("line", lines)], cell_data=cd)


def _frame(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = axis / np.linalg.norm(axis)
    t = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    t /= np.linalg.norm(t)
    return t, np.cross(a, t)


def wall_triangles(snap: Snapshot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, triangles, wall id of each triangle) of every wall still present."""
    w = snap.walls
    lo = snap.position.min(axis=0) - snap.radius.max()
    hi = snap.position.max(axis=0) + snap.radius.max()
    span = float(np.linalg.norm(hi - lo))
    centre = 0.5 * (lo + hi)
    pts, tris, ids = [], [], []
    n0 = 0
    ang = np.linspace(0.0, 2 * np.pi, SEGMENTS, endpoint=False)
    for k, kind in enumerate(np.asarray(w.get("kind", []))):
        if kind < 0:
            continue
        p, a = np.asarray(w["point"][k], float), np.asarray(w["axis"][k], float)
        t, u = _frame(a)
        ext = float(w["extent"][k])
        if kind == 0:  # plane: a square over the scene, centred on the scene's projection
            c = centre - np.dot(centre - p, a) * a
            h = 0.5 * span
            q = np.array([c + h * (sx * t + sy * u) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
            tri = np.array([[0, 1, 2], [0, 2, 3]])
        elif kind == 1:  # disk of radius extent: a fan
            r = ext if np.isfinite(ext) else 0.5 * span
            q = np.vstack([p, p + r * (np.cos(ang)[:, None] * t + np.sin(ang)[:, None] * u)])
            tri = np.array([[0, 1 + i, 1 + (i + 1) % SEGMENTS] for i in range(SEGMENTS)])
        else:  # cylinder of |radius| over its length (or the scene's extent along it)
            r = abs(float(w["radius"][k]))
            if np.isfinite(ext):
                z0, z1 = -ext, ext
            else:
                s = (snap.position - p) @ a
                z0, z1 = float(s.min() - snap.radius.max()), float(s.max() + snap.radius.max())
            ring = r * (np.cos(ang)[:, None] * t + np.sin(ang)[:, None] * u)
            q = np.vstack([p + z0 * a + ring, p + z1 * a + ring])
            i = np.arange(SEGMENTS)
            j = (i + 1) % SEGMENTS
            tri = np.vstack([np.c_[i, j, SEGMENTS + i], np.c_[j, SEGMENTS + j, SEGMENTS + i]])
        pts.append(q)
        tris.append(tri + n0)
        ids.append(np.full(len(tri), k, dtype=np.int64))
        n0 += len(q)
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    return np.vstack(pts), np.vstack(tris), np.concatenate(ids)


def walls(snap: Snapshot):
    m = _meshio()
    pts, tri, ids = wall_triangles(snap)
    return m.Mesh(pts, [("triangle", tri)], cell_data={"wall": [ids]})


def meshes(snap: Snapshot) -> dict:
    """{kind: meshio.Mesh} of one snapshot (module doc)."""
    out = {"pebbles": pebbles(snap), "clasts": clasts(snap)}
    for name in snap.surfaces:
        out[f"surface_{name}"] = surface(snap, name)
    if snap.contacts is not None:
        out["contacts"] = contacts(snap)
    if len(snap.walls.get("kind", [])) and np.any(np.asarray(snap.walls["kind"]) >= 0):
        out["walls"] = walls(snap)
    return out


def _xdmf_attributes(mesh) -> None:
    """XDMF attributes are scalars, 3-vectors or 3x3 tensors: a quaternion is split into
    ``orientation_w`` and the vector ``orientation_xyz``."""
    q = mesh.point_data.pop("orientation", None)
    if q is not None:
        mesh.point_data["orientation_w"] = np.ascontiguousarray(q[:, 0])
        mesh.point_data["orientation_xyz"] = np.ascontiguousarray(q[:, 1:])


def _collection(path: Path, entries: list[tuple[float, str]], fmt: str) -> None:
    if fmt == "vtu":
        root = ET.Element("VTKFile", type="Collection", version="0.1")
        col = ET.SubElement(root, "Collection")
        for t, name in entries:
            ET.SubElement(col, "DataSet", timestep=repr(t), group="", part="0", file=name)
    else:
        root = ET.Element("Xdmf", Version="3.0", attrib={"xmlns:xi": "http://www.w3.org/2001/XInclude"})
        dom = ET.SubElement(root, "Domain")
        grid = ET.SubElement(dom, "Grid", Name="series", GridType="Collection",
                             CollectionType="Temporal")
        for t, name in entries:
            g = ET.SubElement(grid, "Grid", Name=name, GridType="Collection")
            ET.SubElement(g, "Time", Value=repr(t))
            ET.SubElement(g, "xi:include", href=name,
                          xpointer="xpointer(//Xdmf/Domain/Grid)")
    ET.ElementTree(root).write(path, xml_declaration=True, encoding="utf-8")


def export_run(run_dir: str | Path, out: str | Path | None = None, fmt: str = "vtu") -> dict:
    """Write every snapshot of ``run_dir`` (module doc) into ``out`` (default
    ``RUN_DIR/export``); returns {"collections": [paths], "files": n, "snapshots": k}."""
    if fmt not in FORMATS:
        raise AnalysisError(f"format {fmt!r}: choose one of {', '.join(FORMATS)}")
    files = snapshot_files(run_dir)
    if not files:
        raise AnalysisError(f"{run_dir}: no snapshots (snapshots/snapshot_*.h5) to export")
    m = _meshio()
    dest = Path(out) if out is not None else Path(run_dir) / "export"
    dest.mkdir(parents=True, exist_ok=True)
    series: dict[str, list[tuple[float, str]]] = {}
    n = 0
    for path in files:
        snap = read_snapshot(path)
        for kind, mesh in meshes(snap).items():
            if fmt == "xdmf":
                _xdmf_attributes(mesh)
            name = f"{kind}_{snap.step:010d}.{fmt}"
            m.write(dest / name, mesh)
            series.setdefault(kind, []).append((snap.time, name))
            n += 1
    cols = []
    for kind, entries in series.items():
        p = dest / f"{kind}.{'pvd' if fmt == 'vtu' else 'xdmf'}"
        _collection(p, entries, fmt)
        cols.append(p)
    return {"collections": cols, "files": n, "snapshots": len(files)}
