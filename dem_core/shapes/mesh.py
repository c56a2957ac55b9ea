"""Loading scanned clast meshes (STL, PLY, OBJ) into one closed body in SI metres.

`load_mesh` reads a file with trimesh, repairs what can be repaired without guessing
geometry (duplicate vertices, degenerate and duplicate faces, inconsistent winding, inward
normals, holes of at most `MAX_HOLE_EDGES` edges), checks that the result is one closed
body, and scales it to metres. Every failure is a `MeshError` that names the file and says
what to do. The winding and hole repairs are our own: trimesh's `fix_winding` and
`fill_holes` need networkx, which this project does not depend on.

Units (``units='auto'``): a file carries no unit, so it is guessed per file from its size.
A clast is taken to be between about 1 mm and 1 m long, so a largest bounding-box extent over
`MM_GUESS_THRESHOLD` (2.0) file units would be over 2 m if read as metres: the file is read
as millimetres, otherwise as metres. The rule fails for boulders over 2 m long written in
metres (read as mm) and for grains under 2 mm long written in millimetres (read as m); pass
``units='m'`` or ``units='mm'`` for those. `ClastMesh.units_guessed` records that the guess
was made.

The mesh keeps the file's position (scaled); shape tools centre it themselves.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order

#: file suffixes `load_mesh` accepts
SUPPORTED_SUFFIXES = (".stl", ".ply", ".obj")
#: largest bounding-box extent [file units] above which ``units='auto'`` reads millimetres
MM_GUESS_THRESHOLD = 2.0
#: boundary loops of at most this many edges are closed by the repair ("small holes")
MAX_HOLE_EDGES = 8
_UNIT_SCALE = {"m": 1.0, "mm": 1.0e-3}


class MeshError(ValueError):
    """A clast mesh file that cannot be used; the message names the file and the remedy."""


@dataclass
class ClastMesh:
    """One closed clast surface in metres.

    mesh: closed, outward-wound triangle mesh [m]; path: the file it came from; units: the
    file units applied ('m' or 'mm'); units_guessed: True when `units` was guessed from the
    size; repairs: what the repair step changed, one human-readable line each.
    """

    mesh: trimesh.Trimesh
    path: str
    units: str
    units_guessed: bool
    repairs: list[str] = field(default_factory=list)

    @property
    def volume(self) -> float:
        """Enclosed volume [m^3]."""
        return float(self.mesh.volume)

    @property
    def area(self) -> float:
        """Surface area [m^2]."""
        return float(self.mesh.area)

    @property
    def centroid(self) -> np.ndarray:
        """Centre of volume [m], shape (3,)."""
        return np.asarray(self.mesh.center_mass, dtype=float)

    @property
    def equivalent_diameter(self) -> float:
        """Diameter of the sphere of equal volume [m]: (6 V / pi)^(1/3)."""
        return float((6.0 * self.volume / np.pi) ** (1.0 / 3.0))


def _open_edge_count(mesh: trimesh.Trimesh) -> int:
    """Number of edges used by exactly one face."""
    if len(mesh.faces) == 0:
        return 0
    return len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))


def _body_count(mesh: trimesh.Trimesh) -> int:
    """Number of edge-connected groups of faces."""
    if len(mesh.faces) == 0:
        return 0
    groups = trimesh.graph.connected_components(
        mesh.face_adjacency, nodes=np.arange(len(mesh.faces)), min_len=1
    )
    return len(groups)


def _read(path: str) -> trimesh.Trimesh:
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a bad file's RuntimeWarnings say nothing more
            loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as error:  # trimesh raises many kinds for a bad file
        # trimesh's message for an unreadable text file is an import error of an optional
        # text-encoding helper; the user's problem is the file, not a missing package
        detail = ("not a mesh it can parse" if isinstance(error, ImportError)
                  else f"{type(error).__name__}: {error}")
        raise MeshError(
            f"{path}: cannot be read as a mesh ({detail}); "
            "check that the file is a valid STL, PLY or OBJ triangle mesh and re-export it"
        ) from None
    if isinstance(loaded, trimesh.Scene):  # force='mesh' normally concatenates already
        geometries = [g for g in loaded.geometry.values() if isinstance(g, trimesh.Trimesh)]
        loaded = trimesh.util.concatenate(geometries) if geometries else None
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(
            f"{path}: holds no triangle mesh (read as {type(loaded).__name__}); "
            "export the clast surface as a closed triangle mesh (STL, PLY or OBJ)"
        )
    return loaded


def _orient_faces(mesh: trimesh.Trimesh) -> int:
    """Make the winding consistent over each connected body (in place): a breadth-first
    walk over the face adjacency flips every face whose shared edge runs the same way as
    in its neighbour. Returns the number of faces flipped. (trimesh.repair.fix_winding
    would do the same but needs networkx, which this project does not depend on.)"""
    faces = mesh.faces
    pairs = mesh.face_adjacency
    if len(pairs) == 0:
        return 0
    shared = mesh.face_adjacency_edges

    def runs_forward(face_index):
        f = faces[face_index]
        u, v = shared[:, 0][:, None], shared[:, 1][:, None]
        return np.any((f == u) & (np.roll(f, -1, axis=1) == v), axis=1)

    same_way = runs_forward(pairs[:, 0]) == runs_forward(pairs[:, 1])
    n = len(faces)
    graph = coo_matrix((same_way.astype(np.int8) + 1, (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr()
    graph = graph.maximum(graph.T)
    flip = np.zeros(n, dtype=bool)
    seen = np.zeros(n, dtype=bool)
    for root in range(n):
        if seen[root]:
            continue
        order, parent = breadth_first_order(graph, root, directed=False, return_predecessors=True)
        seen[order] = True
        for face in order[1:]:
            flip[face] = flip[parent[face]] ^ (graph[face, parent[face]] == 2)
    if flip.sum() > n // 2:  # flip the minority: the outward check below fixes the sign
        flip = ~flip
    if flip.any():
        flipped = faces.copy()
        flipped[flip] = flipped[flip][:, ::-1]
        mesh.faces = flipped
    return int(flip.sum())


def _fill_small_holes(mesh: trimesh.Trimesh, max_edges: int) -> tuple[int, int]:
    """Close boundary loops of at most `max_edges` edges with a fan of triangles around the
    loop's centroid (in place), wound like the faces around the hole. Returns (holes
    filled, holes left). (trimesh.repair.fill_holes needs networkx.)"""
    faces = mesh.faces
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = directed.min(axis=1) * (len(mesh.vertices) + 1) + directed.max(axis=1)
    unique, counts = np.unique(key, return_counts=True)
    boundary = directed[np.isin(key, unique[counts == 1])]
    if len(boundary) == 0:
        return 0, 0
    following: dict[int, int] = {}
    branching = set()
    for a, b in boundary:
        if int(a) in following:
            branching.add(int(a))
        following[int(a)] = int(b)
    loops, done = [], set()
    for start in following:
        if start in done:
            continue
        loop, vertex = [], start
        while vertex in following and vertex not in done:
            done.add(vertex)
            loop.append(vertex)
            vertex = following[vertex]
        if vertex == start:
            loops.append(loop)
        else:
            loops.append(None)  # an open chain: not a simple loop
    vertices = [np.asarray(mesh.vertices)]
    new_faces = [faces]
    filled = left = 0
    next_index = len(mesh.vertices)
    for loop in loops:
        if loop is None or len(loop) > max_edges or branching.intersection(loop or []):
            left += 1
            continue
        if len(loop) == 3:
            new_faces.append(np.array([[loop[2], loop[1], loop[0]]]))
        else:
            vertices.append(mesh.vertices[loop].mean(axis=0)[None, :])
            ring = np.array(loop)
            new_faces.append(np.column_stack([np.roll(ring, -1), ring, np.full(len(ring), next_index)]))
            next_index += 1
        filled += 1
    if filled:
        mesh.vertices = np.concatenate(vertices)
        mesh.faces = np.concatenate(new_faces)
    return filled, left


def _repair(mesh: trimesh.Trimesh) -> list[str]:
    """Repair in place; returns what changed."""
    repairs: list[str] = []
    n_vertices = len(mesh.vertices)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    if len(mesh.vertices) < n_vertices:
        repairs.append(f"merged {n_vertices - len(mesh.vertices)} duplicate vertices")
    keep = mesh.nondegenerate_faces()
    if not keep.all():
        repairs.append(f"removed {int((~keep).sum())} degenerate faces")
        mesh.update_faces(keep)
    unique = mesh.unique_faces()
    if unique.sum() < len(mesh.faces):
        repairs.append(f"removed {len(mesh.faces) - int(unique.sum())} duplicate faces")
        mesh.update_faces(unique)
    n_vertices = len(mesh.vertices)
    mesh.remove_unreferenced_vertices()
    if len(mesh.vertices) < n_vertices:
        repairs.append(f"removed {n_vertices - len(mesh.vertices)} unreferenced vertices")
    if len(mesh.faces) == 0:
        return repairs
    flipped = _orient_faces(mesh)
    if flipped:
        repairs.append(f"flipped {flipped} faces to make the winding consistent")
    if not mesh.is_watertight:
        filled, _ = _fill_small_holes(mesh, MAX_HOLE_EDGES)
        if filled:
            repairs.append(f"filled {filled} small holes (at most {MAX_HOLE_EDGES} edges each)")
    if mesh.is_watertight and mesh.is_winding_consistent and float(mesh.volume) < 0.0:
        mesh.invert()
        repairs.append("flipped all faces so that the normals point outward")
    return repairs


#: the sizes of a clast a mesh may have once in metres (largest extent) [m]
MIN_CLAST_SIZE = 1e-4
MAX_CLAST_SIZE = 10.0


def load_mesh(path: str | os.PathLike, units: str = "auto", repair: bool = True) -> ClastMesh:
    """Read one clast surface and return it closed, outward-wound and in metres.

    path: an STL, PLY or OBJ file (a file with several geometries is concatenated);
    units: 'auto' (guess from the size, see the module docstring), 'm' or 'mm';
    repair: clean/orient/fill/flip as described in the module docstring (False: only check;
    duplicate vertices are merged either way, since an STL file has none shared).
    Raises MeshError (naming the file) for a missing, unreadable or empty file, non-finite
    vertices, several disconnected bodies, or a surface that stays open after repair.
    """
    path = os.fspath(path)
    if units not in ("auto", *_UNIT_SCALE):
        raise MeshError(f"{path}: units={units!r} is not one of 'auto', 'm', 'mm'")
    if not os.path.isfile(path):
        raise MeshError(f"{path}: no such file; check the path (relative to {os.getcwd()})")
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise MeshError(
            f"{path}: unsupported format {suffix or '(no suffix)'!r}; "
            f"export the clast as one of {', '.join(SUPPORTED_SUFFIXES)}"
        )
    mesh = _read(path)
    if len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        with open(path, "rb") as f:
            head = f.read(16)
        other = {b"ply": ".ply", b"solid": ".stl", b"v ": ".obj", b"#": ".obj"}
        guess = next((ext for tag, ext in other.items() if head.startswith(tag) and ext != suffix), None)
        if not head:
            raise MeshError(f"{path}: the file is empty (0 bytes); re-export the clast surface")
        if guess:
            raise MeshError(f"{path}: no faces read as {suffix}: the file looks like a {guess} "
                            f"file; rename it to {os.path.splitext(path)[0]}{guess}")
        raise MeshError(f"{path}: the mesh is empty (no faces); re-export the clast surface")
    if not np.all(np.isfinite(mesh.vertices)):
        n_bad = int((~np.isfinite(mesh.vertices).all(axis=1)).sum())
        raise MeshError(
            f"{path}: {n_bad} vertices have non-finite (NaN or inf) coordinates; "
            "re-export the mesh from the scanning software"
        )
    mesh.vertices = np.asarray(mesh.vertices, dtype=np.float64)

    if repair:
        repairs = _repair(mesh)
    else:  # STL is a triangle soup: shared vertices are needed to see the topology at all
        mesh.merge_vertices(merge_tex=True, merge_norm=True)
        repairs = []
    if len(mesh.faces) == 0:
        raise MeshError(f"{path}: no valid faces left after removing degenerate ones; re-export it")
    if not mesh.is_watertight:
        raise MeshError(
            f"{path}: the surface is not closed ({_open_edge_count(mesh)} open edges"
            f"{' after repair' if repair else ''}), so its volume is undefined; "
            "re-export a closed (watertight) mesh, e.g. fill the holes in the scanning software"
        )
    n_bodies = _body_count(mesh)
    if n_bodies > 1:
        raise MeshError(
            f"{path}: holds {n_bodies} disconnected bodies, but a clast is one body; "
            "save each clast in its own file (or remove stray fragments)"
        )
    import warnings

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        volume = float(mesh.volume)
    if abs(volume) < 1e-30 or not np.isfinite(volume):
        raise MeshError(f"{path}: the mesh encloses no volume (a flat sheet, a single triangle, "
                        "or faces that index the wrong vertices); re-export a closed clast surface")
    if not mesh.is_winding_consistent or not volume > 0.0:
        raise MeshError(
            f"{path}: the face winding is inconsistent or the volume is not positive "
            f"({volume:.6g}); re-export the mesh with outward normals"
        )

    if units == "auto":
        largest = float(np.max(mesh.extents))
        applied = "mm" if largest > MM_GUESS_THRESHOLD else "m"
        guessed = True
    else:
        applied, guessed = units, False
    scale = _UNIT_SCALE[applied]
    if scale != 1.0:
        mesh.apply_scale(scale)
    size = float(np.max(mesh.extents))
    if not MIN_CLAST_SIZE <= size <= MAX_CLAST_SIZE:
        raise MeshError(
            f"{path}: {size:.3g} m across in {applied}{' (guessed)' if guessed else ''}, outside "
            f"{MIN_CLAST_SIZE * 1000:g} mm .. {MAX_CLAST_SIZE:g} m, the sizes of rock clasts: "
            "give the file's units with --units m or --units mm (or rescale the mesh)")
    return ClastMesh(mesh=mesh, path=path, units=applied, units_guessed=guessed, repairs=repairs)


def mass_properties(cm: ClastMesh | trimesh.Trimesh, density: float = 1.0) -> dict:
    """Rigid-body properties of a homogeneous clast about its centroid.

    density [kg/m^3]. Returns volume [m^3], mass [kg], centroid [m] (3,), inertia [kg m^2]
    (3, 3) in the mesh frame, principal_moments [kg m^2] (3,) ascending, and principal_axes
    (3, 3): a proper rotation (det = +1) whose columns are the principal axes in the mesh frame,
    so inertia = principal_axes @ diag(principal_moments) @ principal_axes.T.
    """
    mesh = cm.mesh if isinstance(cm, ClastMesh) else cm
    origin = np.asarray(mesh.vertices.mean(axis=0))  # centre first: scans sit far from 0
    local = trimesh.Trimesh(mesh.vertices - origin, mesh.faces, process=False)
    props = trimesh.triangles.mass_properties(local.triangles, density=1.0)
    volume = float(props.volume)
    centre_local = np.asarray(props.center_mass)
    inertia = np.asarray(props.inertia, dtype=float) * density  # about centre_local
    inertia = 0.5 * (inertia + inertia.T)
    moments, axes = np.linalg.eigh(inertia)  # ascending
    if np.linalg.det(axes) < 0.0:
        axes[:, 2] = -axes[:, 2]
    return dict(
        volume=volume,
        mass=volume * density,
        centroid=centre_local + origin,
        inertia=inertia,
        principal_moments=moments,
        principal_axes=axes,
    )
