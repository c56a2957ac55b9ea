"""Synthetic crushed-rock meshes with set shape statistics (issue 4, item 6), for users
without scans.

A clast is built in four steps, each tied to one shape index:

1. *Form* (EI, FI, Eq. 3-4): a convex polyhedron cut by ``n_cuts`` random planes from an
   ellipsoid of semi-axes a >= b >= c: each plane is tangent to the ellipsoid (support
   distance ``h(n) = sqrt(a^2 nx^2 + b^2 ny^2 + c^2 nz^2)``) pushed inwards by a random
   fraction up to ``cut_depth``, plus six planes bounding the axes, so the crushed facets
   keep the ellipsoid's proportions.  b/a and c/a are then corrected by measuring the
   extents along the principal directions until EI and FI are met (a few iterations).
2. *Corners* (Rd, Eq. 5): every edge and corner is rounded to one radius rho: the
   polyhedron is eroded by rho (each plane moved in by rho) and dilated by a ball of rho
   (the convex hull of balls at the eroded vertices is exactly that Minkowski sum), which
   keeps the faces and so the largest inscribed sphere R_insc (a linear programme over the
   planes).  Corners of radius rho give Rd = rho / R_insc, so rho = Rd R_insc.
3. *Surface*: a geodesic sphere of ``subdivisions`` levels is projected radially onto the
   rounded body (ray-plane distances to its convex hull: exact for a convex body).
4. *Texture* (Rg, Eq. 6): each vertex moves radially by ``Rg R_eq f(u)``, where f is a sum
   of random real spherical harmonics of degrees 6..12 (above the benchmark degree 5 of
   :func:`~dem_core.shapes.indices.roughness`, below its degree 20, and gentle enough
   not to fold the surface) normalised to mean |f| = 1, so the mean deviation over the
   equivalent radius is Rg.

Steps 1-4 set the geometry; the indices *as measured* by :mod:`dem_core.shapes.indices`
differ from it: the measured Rg includes the form's own content above degree 5 (about
0.03 for these polyhedra), and the measured Rd counts every region curved more sharply
than the inscribed sphere, so a texture in the Rg band (whose bumps have radii of
curvature ~ R^2 / (l^2 A) for degree l and amplitude A, i.e. 0.1-0.3 R) reads as corners.
Measured EI and FI match the targets (the correction loop measures them); with
``match="indices"`` (default) the texture amplitude is corrected in quadrature from the
measured Rg until it is within ``tolerance``; Rd stays the *geometric* value (every edge
and corner rounded to Rd R_insc).  On an untextured clast the measured Rd rises
monotonically with it (0.22, 0.27, 0.34, 0.43 for 0.1-0.4); on a textured one it is
dominated by the texture (0.34-0.39 for the same inputs at Rg = 0.08): the measured
indices are in ``mesh.metadata["shape_indices"]``.  ``match="geometry"`` skips the Rg
correction (faster).
Everything is seeded (``numpy.random.default_rng(seed)``).
"""

from __future__ import annotations

import math

import numpy as np

#: the paper's ranges of the shape indices of its 100 clasts (section 2.3, Fig. 5)
PAPER_RANGES = {"EI": (0.5, 1.0), "FI": (0.5, 1.0), "Rd": (0.2, 0.4), "Rg": (0.05, 0.14)}


def _vertices(normals, h):
    """Vertices of the convex polyhedron {x : n_k . x <= h_k} (origin inside)."""
    from scipy.spatial import HalfspaceIntersection

    hs = HalfspaceIntersection(np.c_[normals, -h], np.zeros(3))
    return hs.intersections


def _inscribed(normals, h):
    """Largest inscribed sphere of {n_k . x <= h_k}: (radius, centre), by LP."""
    from scipy.optimize import linprog

    A = np.c_[normals, np.ones(len(normals))]
    res = linprog(c=[0, 0, 0, -1], A_ub=A, b_ub=h, bounds=[(None, None)] * 3 + [(0, None)])
    return float(res.x[3]), res.x[:3]


def _ball_points(n_points):
    k = np.arange(n_points) + 0.5
    phi = np.arccos(1 - 2 * k / n_points)
    th = math.pi * (1 + 5**0.5) * k
    return np.c_[np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)]


def _rounded_hull(normals, h, rho, ball_points=96):
    from scipy.spatial import ConvexHull

    v = _vertices(normals, h - rho)
    pts = (v[:, None, :] + rho * _ball_points(ball_points)[None]).reshape(-1, 3) if rho > 0 else v
    hull = ConvexHull(pts)
    return hull.equations[:, :3], -hull.equations[:, 3]  # n . x <= d


def _radial_projection(directions, fn, fd, centre):
    """Distance from ``centre`` along each unit direction to the convex hull n.x <= d."""
    dd = fd - fn @ centre
    cos = directions @ fn.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cos > 1e-12, dd[None, :] / cos, np.inf)
    return t.min(axis=1)


def _real_sph_harm(l, m, theta, phi):
    from scipy.special import sph_harm_y

    y = sph_harm_y(l, abs(m), theta, phi)
    if m > 0:
        return math.sqrt(2) * y.real
    if m < 0:
        return math.sqrt(2) * y.imag
    return y.real


def _texture(directions, rng, degrees=(6, 12)):
    theta = np.arccos(np.clip(directions[:, 2], -1, 1))
    phi = np.arctan2(directions[:, 1], directions[:, 0])
    f = np.zeros(len(directions))
    for l in range(degrees[0], degrees[1] + 1):
        for m in range(-l, l + 1):
            f += rng.normal() * _real_sph_harm(l, m, theta, phi)
    return f


def synthetic_clast(EI: float = 0.75, FI: float = 0.6, Rd: float = 0.3, Rg: float = 0.08,
                    equivalent_diameter: float = 0.04, seed: int = 0, n_cuts: int = 14,
                    cut_depth: float = 0.25, subdivisions: int = 5, iterations: int = 8,
                    match: str = "indices", rounds: int = 5, tolerance: float = 0.01):
    """A crushed-rock mesh (``trimesh.Trimesh``, metres, watertight) aiming at the given
    indices (module docstring).  EI, FI in (0, 1] with FI <= EI; Rd in (0, 1]; Rg >= 0 [-];
    equivalent_diameter [m].  ``tolerance``: absolute, on the measured Rd and Rg."""
    if match not in ("indices", "geometry"):
        raise ValueError("match must be 'indices' or 'geometry'")
    args = dict(EI=EI, FI=FI, equivalent_diameter=equivalent_diameter, seed=seed,
                n_cuts=n_cuts, cut_depth=cut_depth, subdivisions=subdivisions,
                iterations=iterations)
    mesh = _build_clast(Rd=Rd, Rg=Rg, **args)
    if match == "geometry":
        return mesh
    from dem_core.shapes.indices import shape_indices

    import warnings

    rg_in = Rg
    best = None
    for _ in range(rounds):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            ind = shape_indices(mesh)
        err = abs(ind["Rg"] - Rg)
        if best is None or err < best[0]:
            best = (err, mesh, ind)
        if err <= tolerance or Rg == 0:
            break
        rg_in = float(math.sqrt(max(0.0, rg_in**2 + Rg**2 - ind["Rg"] ** 2)))
        mesh = _build_clast(Rd=Rd, Rg=rg_in, **args)
    err, mesh, ind = best
    mesh.metadata["shape_indices"] = {k: float(ind[k]) for k in ("EI", "FI", "Rd", "Rg")}
    return mesh


def _build_clast(EI, FI, Rd, Rg, equivalent_diameter, seed, n_cuts, cut_depth, subdivisions,
                 iterations):
    import trimesh

    for name, v, lo, hi in (("EI", EI, 0.0, 1.0), ("FI", FI, 0.0, 1.0), ("Rd", Rd, 0.0, 1.0),
                            ("Rg", Rg, -1e-12, 0.5)):
        if not lo < v <= hi:
            raise ValueError(f"{name} = {v} is outside ({lo:g}, {hi:g}]")
    if FI > EI:
        raise ValueError(f"FI = {FI} exceeds EI = {EI}: S <= I, so FI = S/L <= EI = I/L")
    if not equivalent_diameter > 0:
        raise ValueError("equivalent_diameter must be > 0 [m]")
    rng = np.random.default_rng(seed)
    unit_n = rng.normal(size=(n_cuts, 3))
    unit_n /= np.linalg.norm(unit_n, axis=1)[:, None]
    depth = rng.uniform(0.0, cut_depth, n_cuts)
    tex_rng_state = rng.integers(0, 2**63 - 1)
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    u = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1)[:, None]
    f = _texture(u, np.random.default_rng(tex_rng_state)) if Rg > 0 else np.zeros(len(u))
    b_over_a, c_over_a = EI, FI
    for _ in range(iterations):
        normals = np.vstack([unit_n, np.eye(3), -np.eye(3)])
        h = np.sqrt(normals[:, 0] ** 2 + (b_over_a * normals[:, 1]) ** 2
                    + (c_over_a * normals[:, 2]) ** 2) * np.r_[1.0 - depth, np.ones(6)]
        r_insc, centre = _inscribed(normals, h)
        fn, fd = _rounded_hull(normals, h, Rd * r_insc)
        t = _radial_projection(u, fn, fd, centre)
        mesh = trimesh.Trimesh(centre + u * t[:, None], sphere.faces, process=False)
        if Rg > 0:  # texture: radial displacement of mean |.| = Rg * R_eq
            r_eq = (3.0 * mesh.volume / (4.0 * math.pi)) ** (1.0 / 3.0)
            w = _vertex_areas(mesh)
            g = f / (np.sum(np.abs(f) * w) / np.sum(w))
            mesh = trimesh.Trimesh(mesh.vertices + (Rg * r_eq * g)[:, None] * u, sphere.faces,
                                   process=False)
        L, I, S = _principal_extents(mesh.vertices, mesh.faces)
        if abs(I / L - EI) < 2e-3 and abs(S / L - FI) < 2e-3:
            break
        # correct the axis ratios towards the targets (extents scale ~ with the axes)
        b_over_a = min(1.0, b_over_a * EI / (I / L))
        c_over_a = min(b_over_a, c_over_a * FI / (S / L))
    # scale to the equivalent diameter, centre on the centroid
    mesh.apply_translation(-mesh.center_mass)
    d_eq = (6.0 * mesh.volume / math.pi) ** (1.0 / 3.0)
    mesh.apply_scale(equivalent_diameter / d_eq)
    return mesh


def _vertex_areas(mesh) -> np.ndarray:
    w = np.zeros(len(mesh.vertices))
    np.add.at(w, mesh.faces.ravel(), np.repeat(mesh.area_faces / 3.0, 3))
    return w


def _principal_extents(points, faces):
    """Sorted extents (L, I, S) along the eigenvectors of the Minkowski tensor (Eq. 1)."""
    tri = points[faces]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(cr, axis=1)
    n = cr / np.maximum(area, 1e-300)[:, None]
    omega = (area[:, None, None] * n[:, :, None] * n[:, None, :]).sum(0) / area.sum()
    _, vec = np.linalg.eigh(omega)
    proj = points @ vec
    return np.sort(proj.max(0) - proj.min(0))[::-1]


def synthetic_set(count: int, seed: int = 0, ranges: dict | None = None,
                  equivalent_diameter: float = 0.04, **kwargs):
    """Yield ``count`` clasts as (targets, clast seed, mesh), their indices drawn uniformly
    in ``ranges`` (default: the paper's, :data:`PAPER_RANGES`; FI is drawn at most EI)."""
    rng = np.random.default_rng(seed)
    rg = {**PAPER_RANGES, **(ranges or {})}
    for _ in range(count):
        ei = rng.uniform(*rg["EI"])
        fi = rng.uniform(rg["FI"][0], min(rg["FI"][1], ei)) if rg["FI"][0] < ei else ei
        target = {"EI": ei, "FI": fi, "Rd": rng.uniform(*rg["Rd"]), "Rg": rng.uniform(*rg["Rg"])}
        clast_seed = int(rng.integers(0, 2**31 - 1))
        yield target, clast_seed, synthetic_clast(**target, equivalent_diameter=equivalent_diameter,
                                                  seed=clast_seed, **kwargs)
