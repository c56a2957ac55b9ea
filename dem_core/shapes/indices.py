"""The four shape indices of a clast surface (paper section 2.3, Eq. 1-6), all in SI units.

- `elongation_flatness`: EI = I/L, FI = S/L (Eq. 3-4) from the box along the eigenvectors of
  the Minkowski tensor (Eq. 1-2, `minkowski_tensor`).
- `roundness`: Rd = mean(r_i) / R_insc (Eq. 5) from the largest inscribed sphere
  (`inscribed_sphere`) and the radii of curvature of the corner regions, from a
  least-squares fit of the shape operator to the surface normals.
- `roughness`: Rg (Eq. 6), the area-weighted mean distance between the degree-20 and the
  degree-5 spherical-harmonic expansions of the radius, over the equivalent radius.
- `shape_indices`: all of them at once, sharing the inscribed sphere.

Every function accepts a `trimesh.Trimesh` or a `ClastMesh` (closed, outward wound) and first
works on a copy centred at its centre of volume and scaled to unit equivalent diameter, so
that no absolute size or position enters (scans sit far from the origin in 32-bit floats;
trimesh's tolerances are absolute): lengths are returned in the input's units (metres for a
`ClastMesh`) and ratios are scale-free. Resolutions are given per equivalent diameter or per
inscribed radius, never in metres.

Measured cost (one core of the 2-core development machine, shared; the three scanned stones
of 3.7k, 12.5k and 11.9k faces): `shape_indices` takes 0.2-0.4 s, 0.6-0.9 s and 0.9-1.3 s:
inscribed sphere 0.15-0.7 s, roughness 0.1-0.4 s, roundness 0.02-0.17 s, EI/FI < 5 ms
(loading the ASCII PLY: 0.05-0.3 s more).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import trimesh
from scipy import ndimage, optimize
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from dem_core.shapes.mesh import ClastMesh

#: eigenvalue gap of the trace-1 Minkowski tensor below which two principal directions are
#: taken as undefined (equal eigenvalues): EI/FI then use the minimum-area rectangle in the
#: degenerate plane, or the minimum-volume box when all three are equal
DEGENERATE_EIGENVALUE_GAP = 2.0e-3
#: default voxel count along the equivalent diameter for the inscribed-sphere search
VOXELS_PER_DIAMETER = 40
#: radius of the surface window for curvature fits, as a fraction of R_insc
CURVATURE_WINDOW = 0.1
#: a surface point is a corner point where its radius of curvature < (1 - this) * R_insc
CORNER_TOLERANCE = 0.05
#: the window is at least this many facet sizes (coarse meshes), and at most MAX_WINDOW R_insc
RESOLUTION_FACTOR = 2.5
MAX_WINDOW = 0.5
#: the corner radius r_i is this area-weighted quantile of the local radii in the corner
CORNER_QUANTILE = 0.5
#: a corner covers at least this many window footprints (pi h^2 each): the curvature at a
#: sample is a fit over the disc of radius h around it, so a smaller group is a fluctuation
#: of the fit, not a resolved corner
MIN_CORNER_FOOTPRINTS = 1.0
#: default spherical-harmonic degrees of the 'original' and the 'benchmark' surface (Eq. 6)
HIGH_DEGREE = 20
LOW_DEGREE = 5
#: fraction of the surface hidden from the centroid (not star-shaped) above which Rg warns
HIDDEN_AREA_WARNING = 0.02
# quadrature on each face for the spherical-harmonic projection: the 3-point rule exact for
# quadratics (barycentric points (2/3, 1/6, 1/6) and permutations, equal weights)
_FACE_RULE_POINTS = np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])
_FACE_RULE_WEIGHTS = np.full(3, 1 / 3)
_CHUNK = 8192


# ---------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------
def _as_trimesh(mesh: trimesh.Trimesh | ClastMesh) -> trimesh.Trimesh:
    if isinstance(mesh, ClastMesh):
        return mesh.mesh
    if isinstance(mesh, trimesh.Trimesh):
        return mesh
    raise TypeError(f"expected a trimesh.Trimesh or ClastMesh, got {type(mesh).__name__}")


def _normalised(mesh: trimesh.Trimesh | ClastMesh) -> tuple[trimesh.Trimesh, np.ndarray, float]:
    """Copy centred at the centre of volume and scaled to unit equivalent diameter.

    Returns (mesh, centre [input units], scale [input length per normalised length]).
    """
    source = _as_trimesh(mesh)
    vertices = np.asarray(source.vertices, dtype=np.float64)
    shift = vertices.mean(axis=0)
    work = trimesh.Trimesh(vertices - shift, np.asarray(source.faces), process=False)
    volume = float(work.volume)
    if not volume > 0.0:
        raise ValueError(
            f"mesh volume is {volume:.6g}; shape indices need a closed, outward-wound surface "
            "(load it with dem_core.shapes.mesh.load_mesh)"
        )
    centre = np.asarray(work.center_mass, dtype=np.float64)
    scale = (6.0 * volume / math.pi) ** (1.0 / 3.0)
    unit = trimesh.Trimesh((work.vertices - centre) / scale, work.faces, process=False)
    return unit, centre + shift, scale


def _is_normalised(mesh: trimesh.Trimesh) -> bool:
    return bool(mesh.metadata.get("_dem_normalised", False))


def _prepare(mesh) -> tuple[trimesh.Trimesh, np.ndarray, float]:
    if isinstance(mesh, trimesh.Trimesh) and _is_normalised(mesh):
        return mesh, np.zeros(3), 1.0
    unit, centre, scale = _normalised(mesh)
    unit.metadata["_dem_normalised"] = True
    return unit, centre, scale


class _TriangleDistance:
    """Exact distances and closest points from a point to each of a set of triangles
    (n, 3, 3); the per-triangle constants are computed once for repeated calls."""

    def __init__(self, triangles: np.ndarray):
        self.a = triangles[:, 0]
        self.ab = triangles[:, 1] - self.a
        self.ac = triangles[:, 2] - self.a
        normal = np.cross(self.ab, self.ac)
        nn = np.einsum("ij,ij->i", normal, normal)
        self.valid = nn > 0.0
        self.normal_over_nn = normal / np.where(self.valid, nn, 1.0)[:, None]
        self.unit_normal = normal / np.sqrt(np.where(self.valid, nn, 1.0))[:, None]
        self.edges = [(triangles[:, k], triangles[:, (k + 1) % 3] - triangles[:, k]) for k in range(3)]
        self.edge_length2 = [np.einsum("ij,ij->i", d, d) for _, d in self.edges]

    def closest(self, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance (n,), closest point (n, 3)) from `point` (3,) to each triangle."""
        ap = point - self.a
        v = np.einsum("ij,ij->i", np.cross(ap, self.ac), self.normal_over_nn)
        w = np.einsum("ij,ij->i", np.cross(self.ab, ap), self.normal_over_nn)
        inside = self.valid & (v >= 0.0) & (w >= 0.0) & (v + w <= 1.0)
        height = np.einsum("ij,ij->i", ap, self.unit_normal)
        best = np.where(inside, np.abs(height), np.inf)
        nearest = point - height[:, None] * self.unit_normal
        for (start, d), dd in zip(self.edges, self.edge_length2):
            rel = point - start
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(dd > 0.0, np.clip(np.einsum("ij,ij->i", rel, d) / dd, 0.0, 1.0), 0.0)
            foot = start + t[:, None] * d
            gap = np.linalg.norm(point - foot, axis=1)
            closer = gap < best
            best = np.where(closer, gap, best)
            nearest = np.where(closer[:, None], foot, nearest)
        return best, nearest

    def __call__(self, point: np.ndarray) -> float:
        return float(self.closest(point)[0].min())


def _maximise_clearance(distance: _TriangleDistance, start: np.ndarray, step: float,
                        tolerance: float) -> tuple[float, np.ndarray]:
    """Local maximum of the distance to the surface from an interior start point.

    Max-min problem solved by sequential linear programming: the distances to the nearly
    nearest triangles are linearised (gradient = unit vector from the closest point) and
    max t s.t. d_f + g_f . dx >= t, |dx|_inf <= trust is solved (scipy linprog, HiGHS); the
    trust radius grows on success, halves on failure, and never exceeds half the clearance,
    so the point cannot leave the body. Stops when the trust radius is below `tolerance`.
    """
    x = np.asarray(start, dtype=float)
    d, near = distance.closest(x)
    clearance = float(d.min())
    trust = min(step, 0.5 * clearance)
    for _ in range(200):
        if trust < tolerance:
            break
        active = d < clearance + 2.0 * math.sqrt(3.0) * trust
        gradient = (x - near[active]) / np.maximum(d[active], 1e-300)[:, None]
        a_ub = np.hstack([-gradient, np.ones((len(gradient), 1))])
        result = optimize.linprog(
            c=[0.0, 0.0, 0.0, -1.0], A_ub=a_ub, b_ub=d[active],
            bounds=[(-trust, trust)] * 3 + [(None, None)], method="highs",
        )
        if result.status != 0:
            trust *= 0.5
            continue
        candidate = x + result.x[:3]
        d_new, near_new = distance.closest(candidate)
        if d_new.min() > clearance:
            x, d, near, clearance = candidate, d_new, near_new, float(d_new.min())
            trust = min(2.0 * trust, step, 0.5 * clearance)
        else:
            trust *= 0.5
    return clearance, x


def _winding_number(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Generalised winding number of each point (m, 3) w.r.t. a closed surface (n, 3, 3).

    Sum of the signed solid angles of the triangles (Van Oosterom & Strackee) over 4 pi:
    1 inside, 0 outside. Cost O(m n); meant for a few points.
    """
    out = np.empty(len(points))
    for k, p in enumerate(points):
        a, b, c = triangles[:, 0] - p, triangles[:, 1] - p, triangles[:, 2] - p
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        numerator = np.einsum("ij,ij->i", a, np.cross(b, c))
        denominator = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc
                       + np.einsum("ij,ij->i", a, c) * lb + np.einsum("ij,ij->i", b, c) * la)
        out[k] = np.sum(2.0 * np.arctan2(numerator, denominator)) / (4.0 * math.pi)
    return out


def _column_crossings(
    triangles: np.ndarray, origin: np.ndarray, spacing: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where the lines x = origin_x + i spacing, y = origin_y + j spacing (parallel to z)
    cross the triangles (n, 3, 3).

    The triangles are rasterised onto the (x, y) lattice: returns (face, i, j, z) per
    crossing. Lines through an edge or a vertex exactly are not handled (callers shift the
    lattice by irrational fractions of the spacing). Cost O(faces + crossings).
    """
    xy = (triangles[:, :, :2] - origin[:2]) / spacing  # in lattice units
    i0 = np.ceil(xy[:, :, 0].min(axis=1)).astype(np.int64)
    i1 = np.floor(xy[:, :, 0].max(axis=1)).astype(np.int64)
    j0 = np.ceil(xy[:, :, 1].min(axis=1)).astype(np.int64)
    j1 = np.floor(xy[:, :, 1].max(axis=1)).astype(np.int64)
    ni = np.maximum(i1 - i0 + 1, 0)
    nj = np.maximum(j1 - j0 + 1, 0)
    counts = ni * nj
    owner = np.repeat(np.arange(len(triangles)), counts)
    local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    ii = i0[owner] + local // nj[owner]
    jj = j0[owner] + local % nj[owner]
    px, py = ii.astype(np.float64), jj.astype(np.float64)
    a, b, c = xy[owner, 0], xy[owner, 1], xy[owner, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        v = ((px - a[:, 0]) * (c[:, 1] - a[:, 1]) - (py - a[:, 1]) * (c[:, 0] - a[:, 0])) / det
        w = ((b[:, 0] - a[:, 0]) * (py - a[:, 1]) - (b[:, 1] - a[:, 1]) * (px - a[:, 0])) / det
        u = 1.0 - v - w
    hit = (det != 0.0) & (u >= 0.0) & (v >= 0.0) & (w >= 0.0)
    z = triangles[owner, :, 2]
    height = u * z[:, 0] + v * z[:, 1] + w * z[:, 2]
    return owner[hit], ii[hit], jj[hit], height[hit]


_JITTER = np.array([0.1234567, 0.2718281, 0.3141592])


def _interior_voxels(mesh: trimesh.Trimesh, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Boolean grid (nx, ny, nz) of voxel centres inside a closed mesh, and the grid origin.

    Voxel centre (i, j, k) is origin + spacing * (i, j, k). Each column of centres along z is
    a ray (`_column_crossings`); a centre is inside when an odd number of crossings of its
    column lies below it. The grid is shifted by irrational fractions of a voxel so that
    columns do not pass exactly through edges of axis-aligned test shapes. O(faces + voxels).
    """
    lo, hi = mesh.bounds
    origin = lo - spacing * (1.0 + _JITTER)
    nx, ny, nz = (int(s) for s in np.ceil((hi - origin) / spacing).astype(int) + 2)
    _, ii, jj, height = _column_crossings(mesh.triangles, origin, spacing)
    column = ii * ny + jj
    depth = nz * spacing
    keys = np.sort(column + 0.5 * (height - origin[2]) / depth)
    column_start = np.searchsorted(keys, np.arange(nx * ny, dtype=np.float64))
    zc = 0.5 * (np.arange(nz) * spacing) / depth
    grid_keys = np.arange(nx * ny, dtype=np.float64)[:, None] + zc[None, :]
    below = np.searchsorted(keys, grid_keys.ravel()).reshape(nx * ny, nz) - column_start[:, None]
    return (below % 2 == 1).reshape(nx, ny, nz), origin


def _body_frame(mesh: trimesh.Trimesh) -> np.ndarray:
    """Rotation (3, 3), columns = principal axes of inertia of a centred mesh, each signed so
    that the area-weighted third moment of the surface along it is positive. It turns with
    the body, so a lattice laid in it samples the same surface points in any orientation
    (for shapes with distinct moments and no mirror symmetry; others differ only by noise).
    """
    inertia = trimesh.triangles.mass_properties(mesh.triangles, center_mass=np.zeros(3)).inertia
    _, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    third = np.einsum("i,ij->j", mesh.area_faces, (mesh.triangles_center @ axes) ** 3)
    axes = axes * np.where(third < 0.0, -1.0, 1.0)
    if np.linalg.det(axes) < 0.0:
        axes[:, 2] = -axes[:, 2]
    return axes


def _facet_scale(mesh: trimesh.Trimesh) -> float:
    """Typical facet size [length]: the median over facets of sqrt(facet area), where a
    facet is a group of coplanar adjacent faces (so subdividing a mesh does not change it)."""
    area = mesh.area_faces
    grouped = np.zeros(len(area), dtype=bool)
    sizes = []
    for group in mesh.facets:
        grouped[group] = True
        sizes.append(area[group].sum())
    sizes = np.concatenate([np.asarray(sizes, dtype=float), area[~grouped]])
    return float(np.sqrt(np.median(sizes)))


def _surface_samples(mesh: trimesh.Trimesh, cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Surface samples for the curvature fit: points (n, 3), unit normals (n, 3), areas (n,).

    Each facet (coplanar adjacent faces) no larger than `cell` is one sample at its
    centroid with its normal (the polyhedron's normal is best there, and a subdivided mesh
    has the same facets); larger facets are cut into pieces under `cell`. Samples are then
    merged per cube of side `cell` of a grid laid in the body frame (area-weighted centroid
    and normal), which bounds the cost on fine meshes and turns with the body.
    """
    area = mesh.area_faces
    facet_of = np.arange(len(area))
    for k, group in enumerate(mesh.facets):
        facet_of[group] = len(area) + k
    _, facet_of = np.unique(facet_of, return_inverse=True)
    n_facets = int(facet_of.max()) + 1
    facet_area = np.bincount(facet_of, weights=area, minlength=n_facets)
    small = np.sqrt(facet_area) <= cell
    centre = mesh.triangles_center
    normal = mesh.face_normals

    def by_facet(values):
        return np.stack([np.bincount(facet_of, weights=area * x, minlength=n_facets)
                         for x in values.T], axis=1)

    points = [by_facet(centre)[small] / facet_area[small, None]]
    normals = [by_facet(normal)[small]]
    weights = [facet_area[small]]
    big_faces = np.flatnonzero(~small[facet_of])
    if len(big_faces):
        vertices, faces = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces[big_faces],
                                                           max_edge=cell)
        pieces = trimesh.Trimesh(vertices, faces, process=False)
        points.append(pieces.triangles_center)
        normals.append(pieces.face_normals * pieces.area_faces[:, None])
        weights.append(pieces.area_faces)
    points, normals, weights = np.concatenate(points), np.concatenate(normals), np.concatenate(weights)
    key = np.floor(points @ _body_frame(mesh) / cell + 0.5).astype(np.int64)
    _, owner = np.unique(key, axis=0, return_inverse=True)
    owner = owner.ravel()
    cell_area = np.bincount(owner, weights=weights)
    cell_point = np.stack([np.bincount(owner, weights=weights * x) for x in points.T], axis=1)
    cell_normal = np.stack([np.bincount(owner, weights=x) for x in normals.T], axis=1)
    cell_normal /= np.linalg.norm(cell_normal, axis=1)[:, None]
    return cell_point / cell_area[:, None], cell_normal, cell_area


def _tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.where(np.abs(normals[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(normals, helper)
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    return t1, np.cross(normals, t1)


def _principal_curvatures(points, normals, weights, window):
    """Principal curvatures (k1 >= k2) [1/length] at surface samples, convex positive.

    The shape operator S (dn = S dx in the tangent plane) is fitted by weighted least squares
    to all neighbours within `window`: weights = sample area * (1 - d^2/window^2)^2, and only
    neighbours whose normal is within 120 degrees (excluding the far side of thin plates).
    The fit is exact on planes, spheres and cylinders of any radius larger than the window
    resolves; it smooths whatever is smaller than the window (the paper's surface smoothing).
    Samples with too few neighbours get NaN.
    """
    tree = cKDTree(points)
    pairs = tree.query_pairs(window, output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    keep = np.einsum("ij,ij->i", normals[i], normals[j]) > -0.5
    i, j = i[keep], j[keep]
    t1, t2 = _tangent_frames(normals)
    d = points[j] - points[i]
    dn = normals[j] - normals[i]
    u = np.einsum("ij,ij->i", d, t1[i])
    v = np.einsum("ij,ij->i", d, t2[i])
    a = np.einsum("ij,ij->i", dn, t1[i])
    b = np.einsum("ij,ij->i", dn, t2[i])
    w = weights[j] * (1.0 - np.einsum("ij,ij->i", d, d) / window**2) ** 2
    n = len(points)

    def total(x):
        return np.bincount(i, weights=w * x, minlength=n)

    # weighted least squares with a free offset (the sample's own facet normal is not
    # trusted): centred moments over the window, the sample itself included at d = 0
    sw = total(np.ones_like(u)) + weights
    mean_u, mean_v, mean_a, mean_b = (total(x) / sw for x in (u, v, a, b))

    def centred(x, y, mean_x, mean_y):
        return total(x * y) - sw * mean_x * mean_y

    cuu, cvv = centred(u, u, mean_u, mean_u), centred(v, v, mean_v, mean_v)
    cuv = centred(u, v, mean_u, mean_v)
    cau, cav = centred(a, u, mean_a, mean_u), centred(a, v, mean_a, mean_v)
    cbu, cbv = centred(b, u, mean_b, mean_u), centred(b, v, mean_b, mean_v)
    # unknowns (s11, s12, s22); rows [u, v, 0] -> a and [0, u, v] -> b
    m11, m12, m22, m23, m33 = cuu, cuv, cuu + cvv, cuv, cvv
    r1, r2, r3 = cau, cav + cbu, cbv
    normal_matrix = np.zeros((n, 3, 3))
    normal_matrix[:, 0, 0], normal_matrix[:, 0, 1], normal_matrix[:, 1, 0] = m11, m12, m12
    normal_matrix[:, 1, 1], normal_matrix[:, 1, 2], normal_matrix[:, 2, 1] = m22, m23, m23
    normal_matrix[:, 2, 2] = m33
    rhs = np.stack([r1, r2, r3], axis=1)
    count = np.bincount(i, minlength=n)
    scale = np.trace(normal_matrix, axis1=1, axis2=2)
    ok = (count >= 4) & (scale > 0.0)
    conditioned = normal_matrix[ok] + 1e-9 * scale[ok, None, None] * np.eye(3)
    s = np.full((n, 3), np.nan)
    s[ok] = np.linalg.solve(conditioned, rhs[ok][:, :, None])[:, :, 0]
    mean = 0.5 * (s[:, 0] + s[:, 2])
    spread = np.sqrt((0.5 * (s[:, 0] - s[:, 2])) ** 2 + s[:, 1] ** 2)
    return mean + spread, mean - spread


def _weighted_quantile(values: np.ndarray, weights: np.ndarray, quantile: float) -> float:
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order])
    return float(values[order][min(np.searchsorted(cumulative, quantile * cumulative[-1]), len(values) - 1)])


def real_spherical_harmonics(theta: np.ndarray, phi: np.ndarray, degree: int) -> np.ndarray:
    """Orthonormal real spherical harmonics up to `degree`, shape ((degree + 1)^2, n).

    Row l^2 + l + m holds degree l, order m (m < 0: sin |m| phi, m > 0: cos m phi), so the
    first (L + 1)^2 rows span degrees <= L. Fully normalised associated Legendre functions
    by the standard stable recurrences (no factorials); the sign convention is irrelevant
    here (the basis only spans the fit).
    """
    x, y = np.cos(theta), np.sin(theta)
    basis = np.empty(((degree + 1) ** 2, len(theta)))
    diagonal = np.full(len(theta), math.sqrt(1.0 / (4.0 * math.pi)))
    for m in range(degree + 1):
        if m > 0:
            diagonal = math.sqrt((2.0 * m + 1.0) / (2.0 * m)) * y * diagonal
            azimuth_cos = math.sqrt(2.0) * np.cos(m * phi)
            azimuth_sin = math.sqrt(2.0) * np.sin(m * phi)
        previous, current = None, diagonal
        for l in range(m, degree + 1):
            if l == m + 1:
                previous, current = current, math.sqrt(2.0 * m + 3.0) * x * current
            elif l > m + 1:
                alpha = math.sqrt((4.0 * l * l - 1.0) / (l * l - m * m))
                beta = math.sqrt(((l - 1.0) ** 2 - m * m) / (4.0 * (l - 1.0) ** 2 - 1.0))
                previous, current = current, alpha * (x * current - beta * previous)
            if m == 0:
                basis[l * l + l] = current
            else:
                np.multiply(current, azimuth_cos, out=basis[l * l + l + m])
                np.multiply(current, azimuth_sin, out=basis[l * l + l - m])
    return basis


def _outermost_radius(mesh: trimesh.Trimesh, directions: np.ndarray) -> np.ndarray:
    """Distance from the origin to the farthest surface crossing along each unit direction.

    Each triangle is tested (Moller-Trumbore) only against the directions inside the cone
    from the origin that contains it. Directions with no hit get 0.
    """
    tri = mesh.triangles
    centre = tri.mean(axis=1)
    centre_dir = centre / np.linalg.norm(centre, axis=1)[:, None]
    vertex_dir = tri / np.linalg.norm(tri, axis=2)[:, :, None]
    cos_half = np.clip(np.min(np.einsum("ikj,ij->ik", vertex_dir, centre_dir), axis=1), -1.0, 1.0)
    chord = np.sqrt(np.maximum(2.0 - 2.0 * cos_half, 0.0)) * (1.0 + 1e-9) + 1e-12
    near = cKDTree(directions).query_ball_point(centre_dir, r=chord)
    lengths = np.fromiter((len(x) for x in near), dtype=np.int64, count=len(near))
    owner = np.repeat(np.arange(len(tri)), lengths)
    ray = np.fromiter((k for x in near for k in x), dtype=np.int64, count=int(lengths.sum()))
    a, b, c = tri[owner, 0], tri[owner, 1], tri[owner, 2]
    e1, e2, d = b - a, c - a, directions[ray]
    pvec = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, pvec)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        tvec = -a
        uu = np.einsum("ij,ij->i", tvec, pvec) * inv
        qvec = np.cross(tvec, e1)
        vv = np.einsum("ij,ij->i", d, qvec) * inv
        t = np.einsum("ij,ij->i", e2, qvec) * inv
    eps = 1e-9
    hit = (det != 0.0) & (uu >= -eps) & (vv >= -eps) & (uu + vv <= 1.0 + eps) & (t > 0.0)
    radius = np.zeros(len(directions))
    np.maximum.at(radius, ray[hit], t[hit])
    return radius


# ---------------------------------------------------------------------------------------
# Eq. 1-4: Minkowski tensor, elongation and flatness
# ---------------------------------------------------------------------------------------
def minkowski_tensor(mesh: trimesh.Trimesh | ClastMesh) -> np.ndarray:
    """Minkowski tensor Omega_ij = (1/S_M) sum_k s^k T_i^k T_j^k (paper Eq. 1), shape (3, 3).

    s^k: area of face k, T^k: its unit normal, S_M: total area. Symmetric, trace 1,
    dimensionless; independent of position and size.
    """
    tri = np.asarray(_as_trimesh(mesh).triangles, dtype=np.float64)
    tri = tri - tri.reshape(-1, 3).mean(axis=0)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # 2 s^k T^k
    twice_area = np.linalg.norm(cross, axis=1)
    keep = twice_area > 0.0
    cross, twice_area = cross[keep], twice_area[keep]
    # s n n^T = (|c|/2) (c/|c|)(c/|c|)^T = c c^T / (2 |c|)
    omega = np.einsum("ki,kj->ij", cross / twice_area[:, None], cross) * 0.5
    return omega / (0.5 * twice_area.sum())


def elongation_flatness(
    mesh: trimesh.Trimesh | ClastMesh, degenerate_gap: float = DEGENERATE_EIGENVALUE_GAP
) -> dict:
    """Elongation EI = I/L and flatness FI = S/L (paper Eq. 3-4).

    Principal directions are the eigenvectors q_a, q_b, q_c of the Minkowski tensor (Eq. 2);
    L >= I >= S are the extents of the box along them (the projections of the vertices).
    Where two eigenvalues of the trace-1 tensor differ by less than `degenerate_gap` their
    eigenvectors are undefined (any pair in the plane is an eigenbasis: a 2x1x1 box, a
    spheroid): the distinct eigenvector is kept and the two others are the sides of the
    minimum-area rectangle of the projection on its normal plane. When all three are equal
    (a cube, a sphere, any shape with cubic or icosahedral symmetry) the directions come from
    the minimum-volume oriented box (trimesh.bounds.oriented_bounds, a box with one face on a
    convex-hull face). Both fallbacks give the exact box for boxes and ellipsoids in any
    orientation, which are exactly the cases where the Minkowski directions are the box's
    own axes. For irregular clasts the Minkowski box and the minimum-volume box differ (the
    former is the paper's definition; see the report on the scanned stones).

    Returns EI, FI, L, I, S [length], axes (3, 3) whose columns are the L, I, S directions,
    eigenvalues (3,) of the tensor (descending) and method ('minkowski', 'minkowski_axis' or
    'min_volume_box').
    """
    unit, _, scale = _prepare(mesh)
    omega = minkowski_tensor(unit)
    values, vectors = np.linalg.eigh(omega)  # ascending
    gaps = np.diff(values)
    small = gaps < degenerate_gap
    points = np.asarray(unit.vertices)
    if not small.any():
        axes, method = vectors, "minkowski"
    elif small.all():
        to_box, _ = trimesh.bounds.oriented_bounds(points)
        axes, method = np.asarray(to_box[:3, :3]).T, "min_volume_box"
    else:
        distinct = 2 if small[0] else 0
        pair = [k for k in range(3) if k != distinct]
        plane = vectors[:, pair]
        to_rect, _ = trimesh.bounds.oriented_bounds_2D(points @ plane)
        rect = np.asarray(to_rect[:2, :2]).T  # columns: rectangle sides in plane coordinates
        axes = np.column_stack([vectors[:, distinct], plane @ rect[:, 0], plane @ rect[:, 1]])
        method = "minkowski_axis"
    projected = points @ axes
    extents = projected.max(axis=0) - projected.min(axis=0)
    order = np.argsort(extents)[::-1]
    L, I, S = (float(e) for e in extents[order] * scale)
    return dict(EI=I / L, FI=S / L, L=L, I=I, S=S, axes=axes[:, order],
                eigenvalues=values[::-1], method=method)


# ---------------------------------------------------------------------------------------
# Eq. 5: inscribed sphere and roundness
# ---------------------------------------------------------------------------------------
def inscribed_sphere(
    mesh: trimesh.Trimesh | ClastMesh, voxels_per_diameter: int = VOXELS_PER_DIAMETER
) -> tuple[float, np.ndarray]:
    """Largest inscribed sphere: (radius R_insc [length], centre (3,) [length]).

    The paper (section 2.3) voxelises the clast and takes the voxel with the *minimum sum of
    distances* to the surface; that criterion finds a central point (a geometric median of
    the surface), not the centre of the largest inscribed sphere. As specified for this
    project we take instead the maximum of the Euclidean distance transform of the voxelised
    interior (scipy.ndimage.distance_transform_edt), `voxels_per_diameter` voxels along the
    equivalent diameter, then refine the best few local maxima below the voxel size by
    maximising the exact point-to-surface distance (`_maximise_clearance`, sequential linear
    programming), keeping the result only if it is inside (winding number). The radius is
    then exact to the optimiser tolerance (1e-6 of the equivalent diameter), independent of
    orientation and voxel count. The grid is refined automatically where the interior is
    under three voxels deep (thin flakes).
    """
    unit, centre, scale = _prepare(mesh)
    radius, point = _inscribed_unit(unit, voxels_per_diameter)
    return radius * scale, point * scale + centre


def _inscribed_unit(unit: trimesh.Trimesh, voxels_per_diameter: int) -> tuple[float, np.ndarray]:
    for _ in range(4):  # thin flakes: refine the grid until the interior is a few voxels deep
        spacing = 1.0 / float(voxels_per_diameter)
        inside, origin = _interior_voxels(unit, spacing)
        distance = ndimage.distance_transform_edt(inside) * spacing
        if distance.max() >= 3.0 * spacing:
            break
        voxels_per_diameter *= 2
    if not inside.any():
        raise ValueError("no interior voxel found; is the mesh closed and outward wound?")
    peaks = (distance == ndimage.maximum_filter(distance, size=3)) & inside
    index = np.argwhere(peaks)
    order = np.argsort(distance[peaks])[::-1]
    tri = unit.triangles
    tri_centre = tri.mean(axis=1)
    tri_reach = np.max(np.linalg.norm(tri - tri_centre[:, None, :], axis=2), axis=1)
    exact = _TriangleDistance(tri)
    chosen: list[np.ndarray] = []
    best_radius, best_point = -1.0, None
    top = distance[peaks][order[0]]
    for k in order:
        value = distance[tuple(index[k])]
        if value < top - 2.0 * spacing or len(chosen) >= 4:
            break
        start = origin + index[k] * spacing
        if any(np.linalg.norm(start - c) < 0.25 * top for c in chosen):
            continue
        chosen.append(start)
        # the optimum lies within ~a voxel of the start, and the EDT is within a voxel of
        # the exact distance: farther triangles cannot be the nearest
        near = np.linalg.norm(tri_centre - start, axis=1) - tri_reach < value + 4.0 * spacing
        local = _TriangleDistance(tri[near])

        _, point = _maximise_clearance(local, start, spacing, 1e-6)
        if np.linalg.norm(point - start) > 3.0 * spacing:  # left the filtered neighbourhood
            point = start
        if _winding_number(point[None, :], tri)[0] > 0.5:
            radius = exact(point)
            if radius > best_radius:
                best_radius, best_point = radius, point
    if best_point is None:
        raise ValueError("no interior voxel found; is the mesh closed and outward wound?")
    return best_radius, best_point


def roundness(
    mesh: trimesh.Trimesh | ClastMesh,
    window: float = CURVATURE_WINDOW,
    corner_tolerance: float = CORNER_TOLERANCE,
    voxels_per_diameter: int = VOXELS_PER_DIAMETER,
    inscribed_radius: float | None = None,
) -> dict:
    """Wadell roundness in 3D, Rd = (1/N_C) sum_i r_i / R_insc (paper Eq. 5).

    The paper follows Wang (2020): surface smoothing, corner identification, sphere fitting.
    Here, with R_insc from `inscribed_sphere` and a window h = `window` * R_insc (but at
    least RESOLUTION_FACTOR facet sizes, see below, and at most MAX_WINDOW * R_insc):
    1. samples: each facet (coplanar faces) is one sample at its centroid with its normal;
       facets larger than h/2 are cut into pieces; samples are merged per h/2 cube of a grid
       laid in the body frame (`_surface_samples`). Subdividing the mesh leaves the samples
       unchanged, rotating it turns them with it;
    2. smoothing and curvature in one step: the shape operator is fitted by weighted least
       squares to the normals within h of each sample (`_principal_curvatures`); its largest
       principal curvature k1 gives the local corner radius r = 1/k1, the radius of the
       largest sphere that touches the smoothed surface there from inside. The fit is exact
       on the spherical corners *and* on the cylindrical edges of a rounded shape, where a
       sphere fitted to a whole corner region is not (an edge is no sphere, and the edges
       and corners of a rounded cube form one connected region);
    3. corner points: r < (1 - `corner_tolerance`) R_insc (Wadell: corners are sharper than
       the inscribed sphere). Corners: groups of corner samples connected within h, of area
       at least MIN_CORNER_FOOTPRINTS * pi h^2. r at a sample comes from the disc of radius
       h around it, so a group smaller than one such footprint is a fluctuation of the fit,
       not a resolved corner. (The former bound, pi (h/2)^2, let such specks through: on the
       scans they were 0.3-0.8 pi h^2 each, at r = 0.7-0.9 R_insc, up to 12 of 13 corners,
       and they raised the plain mean from 0.43-0.52 to 0.69-0.75.);
    4. r_i: the area-weighted median of r over the corner (robust to the band of width ~h at
       its rim, where the window sees both the corner and the flatter surface around it),
       capped at R_insc.
    Rd is the plain mean of r_i / R_insc (Eq. 5). A surface whose radius of curvature is
    nowhere below (1 - tolerance) R_insc (a sphere, any uniformly curved shape) has no corners
    and Rd = 1 by definition.

    Resolution: corners sharper than about h are not resolved (they read as ~h). A mesh can
    only show curvature over a few facets, so on coarse meshes h grows to RESOLUTION_FACTOR
    times the median facet size (sqrt of facet area; 0.15-0.26 R_insc on the 3.7k-12.5k face
    scans); `window` in the result says which h was used.

    Smoothing scale and roughness: the smoothing is the fit of step 2, a low-pass at the
    scale h (0.1 R_insc by default, in the input's length units as `window`): relief narrower
    than h is averaged out, curvature over more than h is kept. It is not, and cannot be, a
    filter that drops the relief Eq. 6 calls roughness: Eq. 6 counts spherical-harmonic
    degrees 6-20, wavelengths 2 pi R_eq / l = 0.3-1 R_eq, i.e. ~0.5-2 R_insc, wider than the
    corners to be kept (r = 0.2-0.4 R_insc), and at Rg >= 0.05 its crests are curved more
    sharply than the inscribed sphere (a degree-l relief of amplitude A R_eq has crest radii
    ~ R_eq / (l^2 A); median local radius 0.3-0.4 R_insc on a sphere textured at degrees
    6-12, Rg = 0.05-0.1): they are corners by Wadell's definition and count as such. A
    low-pass wide enough to flatten them flattens corners of the same size first (tried:
    heat-kernel smoothing of the surface by sigma before this method): at sigma = 0.1 R_insc
    a 0.2 R_insc fillet already reads 39 % too round while textured clasts (Rg 0.05-0.1)
    still read 0.38-0.62 whatever their corner radius (0.05-0.4 R_insc); at 0.2-0.45 R_insc
    every clast, textured or not, reads 0.4-0.8 whatever its corners. On a rough clast Rd
    therefore measures the sharpness of its relief as much as that of its edges (see
    dem_core.shapes.synthetic).

    Returns Rd, Rd_area_weighted (corners weighted by their area: less sensitive to small
    corners just below the threshold), R_insc [length], corner_radii (n,) [length],
    corner_areas (n,) [length^2], n_corners, corner_area_fraction, window h [length].
    """
    unit, _, scale = _prepare(mesh)
    if inscribed_radius is None:
        radius, _ = _inscribed_unit(unit, voxels_per_diameter)
    else:
        radius = inscribed_radius / scale
    h = min(max(window * radius, RESOLUTION_FACTOR * _facet_scale(unit)), MAX_WINDOW * radius)
    cell = 0.5 * h
    points, normals, weights = _surface_samples(unit, cell)
    k1, _ = _principal_curvatures(points, normals, weights, h)
    with np.errstate(divide="ignore", invalid="ignore"):
        local_radius = np.where(k1 > 0.0, 1.0 / np.where(k1 > 0.0, k1, 1.0), np.inf)
    corner = np.isfinite(local_radius) & (local_radius < (1.0 - corner_tolerance) * radius)
    radii: list[float] = []
    areas: list[float] = []
    if corner.any():
        index = np.flatnonzero(corner)
        pairs = cKDTree(points[index]).query_pairs(2.0 * cell, output_type="ndarray")
        same_side = np.einsum("ij,ij->i", normals[index[pairs[:, 0]]], normals[index[pairs[:, 1]]]) > 0.0
        pairs = pairs[same_side]
        n = len(index)
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        order = np.argsort(label, kind="stable")
        groups = np.split(index[order], np.flatnonzero(np.diff(label[order])) + 1)
        minimum_area = MIN_CORNER_FOOTPRINTS * math.pi * h**2
        for group in groups:
            group_area = float(weights[group].sum())
            if group_area < minimum_area:
                continue
            areas.append(group_area)
            radii.append(min(_weighted_quantile(local_radius[group], weights[group], CORNER_QUANTILE),
                             radius))
    corner_radii = np.asarray(radii) * scale
    if radii:
        rd = float(np.mean(radii) / radius)
        rd_area = float(np.sum(np.asarray(radii) * np.asarray(areas)) / np.sum(areas) / radius)
    else:
        rd = rd_area = 1.0
    return dict(Rd=rd, Rd_area_weighted=rd_area, R_insc=radius * scale, corner_radii=corner_radii,
                corner_areas=np.asarray(areas) * scale**2, n_corners=len(radii),
                corner_area_fraction=float(np.sum(areas) / weights.sum()), window=h * scale)


# ---------------------------------------------------------------------------------------
# Eq. 6: roughness
# ---------------------------------------------------------------------------------------
def roughness(
    mesh: trimesh.Trimesh | ClastMesh, high_degree: int = HIGH_DEGREE, low_degree: int = LOW_DEGREE
) -> dict:
    """Roughness Rg = (4 pi / (3 V))^(1/3) (1/S_M) sum_i Delta d_i S_i (paper Eq. 6).

    The radius r(theta, phi) about the centre of volume is expanded in real spherical
    harmonics up to `high_degree` (the 'original' surface) and up to `low_degree` (the
    'benchmark' smooth surface). The basis is orthonormal on the sphere, so the least-squares
    fit is the projection c_lm = integral of r Y_lm dOmega, computed by quadrature over the
    mesh (3 points per face, each weighted by the solid angle it subtends); the benchmark is
    then the truncation of the same expansion, and r_high - r_low is the part of r in degrees
    low_degree + 1 .. high_degree. Delta d_i = |r_high - r_low| along the direction of the
    centroid of face i. The paper's 'volume of the deviation over the area of the element'
    is this radial distance for deviations small against the radius. (4 pi / (3 V))^(1/3) is
    1 / R_eq, so Rg is the area-weighted mean deviation over the equivalent radius.

    Degrees: 5 keeps the form (a few lobes; degree l has wavelength ~ 2 pi R / l) in the
    benchmark; 20 keeps features down to ~ pi R / 20 (0.16 R), what a scan of a few thousand
    faces resolves. Degree 30 was tried: on the 3.7k-face stone Rg then moved 15 % when the
    mesh was subdivided (the scan's own facets start to count as texture), against 0.2 % at
    degree 20. Faces longer than the shortest kept wavelength are split for the
    quadrature (a 12-face box gets enough points). A smooth but elongated shape is not
    'rough' yet has form above degree 5 (an ellipsoid 3:2:1.5 gives Rg = 0.008).

    Clasts are assumed star-shaped about the centroid. Faces that face the centroid (rays
    from the centroid meet the surface more than once) are detected; the radius along every
    direction is then the outermost crossing (ray casting; the signed solid angles of the
    layers along a ray sum to one, so the quadrature stays exact), and a RuntimeWarning is
    issued when more than HIDDEN_AREA_WARNING of the area is hidden that way.

    Returns Rg, high_degree, low_degree, star_shaped, hidden_area_fraction,
    mean_deviation [length], coefficients ((high + 1)^2,) [length].
    """
    unit, _, scale = _prepare(mesh)
    if low_degree < 0 or high_degree <= low_degree:
        raise ValueError(f"need 0 <= low_degree < high_degree, got {low_degree}, {high_degree}")
    # faces longer than the shortest kept wavelength (pi R_eq / high) are split, so
    # that the 3-point face quadrature resolves every harmonic kept
    vertices, faces = trimesh.remesh.subdivide_to_size(unit.vertices, unit.faces,
                                                       max_edge=math.pi * 0.5 / high_degree)
    work = trimesh.Trimesh(vertices, faces, process=False)
    tri = work.triangles
    area = work.area_faces
    normals = work.face_normals
    centre = tri.mean(axis=1)
    hidden = np.einsum("ij,ij->i", normals, centre) <= 1e-9 * np.linalg.norm(centre, axis=1)
    star = not hidden.any()
    hidden_fraction = float(area[hidden].sum() / area.sum())
    if hidden_fraction > HIDDEN_AREA_WARNING:
        warnings.warn(
            f"clast is not star-shaped about its centroid: {hidden_fraction:.1%} of the area "
            "faces the centroid; Rg uses the outermost surface along each direction",
            RuntimeWarning, stacklevel=2,
        )
    high, low = high_degree, low_degree
    # quadrature points on every face: (faces, points, 3)
    points = np.einsum("qk,fkj->fqj", _FACE_RULE_POINTS, tri)
    distance = np.linalg.norm(points, axis=2)
    direction = points / distance[:, :, None]
    radius = distance
    if not star:
        radius = np.maximum(_outermost_radius(work, direction.reshape(-1, 3)).reshape(distance.shape),
                            distance)
    # signed solid angle per point: dOmega = (n . x) / |x|^3 dA; layers along a ray sum to one
    solid_angle = (_FACE_RULE_WEIGHTS[None, :] * area[:, None]
                   * np.einsum("fj,fqj->fq", normals, points) / distance**3)
    direction = direction.reshape(-1, 3)
    theta = np.arccos(np.clip(direction[:, 2], -1.0, 1.0))
    phi = np.arctan2(direction[:, 1], direction[:, 0])
    n_points, k_low, k_high = len(direction), (low + 1) ** 2, (high + 1) ** 2
    chunks = [slice(start, start + _CHUNK) for start in range(0, n_points, _CHUNK)]
    # the basis is orthonormal on the sphere: least squares = projection, by quadrature
    coefficient = np.zeros(k_high)
    for chunk in chunks:
        coefficient += real_spherical_harmonics(theta[chunk], phi[chunk], high) @ \
            (radius.ravel()[chunk] * solid_angle.ravel()[chunk])
    detail = np.concatenate([np.zeros(k_low), coefficient[k_low:]])  # r_high - r_low
    # Delta d_i along the direction of each face centroid
    centre_dir = centre / np.linalg.norm(centre, axis=1)[:, None]
    theta_c = np.arccos(np.clip(centre_dir[:, 2], -1.0, 1.0))
    phi_c = np.arctan2(centre_dir[:, 1], centre_dir[:, 0])
    face_deviation = np.empty(len(area))
    for chunk in (slice(start, start + _CHUNK) for start in range(0, len(area), _CHUNK)):
        face_deviation[chunk] = np.abs(detail @ real_spherical_harmonics(theta_c[chunk], phi_c[chunk], high))
    mean_deviation = float(np.sum(face_deviation * area) / area.sum())
    equivalent_radius = 0.5  # unit equivalent diameter: (3 V / (4 pi))^(1/3) = 1/2
    return dict(Rg=mean_deviation / equivalent_radius, high_degree=high, low_degree=low,
                star_shaped=star, hidden_area_fraction=hidden_fraction,
                mean_deviation=mean_deviation * scale, coefficients=coefficient * scale)


# ---------------------------------------------------------------------------------------
# all at once
# ---------------------------------------------------------------------------------------
def shape_indices(
    mesh: trimesh.Trimesh | ClastMesh,
    voxels_per_diameter: int = VOXELS_PER_DIAMETER,
    window: float = CURVATURE_WINDOW,
    high_degree: int = HIGH_DEGREE,
    low_degree: int = LOW_DEGREE,
) -> dict:
    """EI, FI (Eq. 1-4), Rd (Eq. 5), Rg (Eq. 6) and the sizes they come from.

    Returns EI, FI, Rd, Rg, L, I, S [length], R_insc [length], volume [length^3],
    area [length^2], equivalent_diameter [length], n_corners, Rd_area_weighted,
    obb_method (how the EI/FI box was oriented) and star_shaped.
    """
    unit, _, scale = _prepare(mesh)
    ef = elongation_flatness(unit)
    radius, _ = _inscribed_unit(unit, voxels_per_diameter)
    rd = roundness(unit, window=window, inscribed_radius=radius)
    rg = roughness(unit, high_degree=high_degree, low_degree=low_degree)
    return dict(
        EI=ef["EI"], FI=ef["FI"], Rd=rd["Rd"], Rg=rg["Rg"],
        L=ef["L"] * scale, I=ef["I"] * scale, S=ef["S"] * scale,
        R_insc=radius * scale, volume=float(unit.volume) * scale**3,
        area=float(unit.area) * scale**2, equivalent_diameter=scale, n_corners=rd["n_corners"],
        Rd_area_weighted=rd["Rd_area_weighted"], obb_method=ef["method"], star_shaped=rg["star_shaped"],
    )
