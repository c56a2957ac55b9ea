"""Synthetic crushed-rock meshes with set shape statistics (issue 4, item 6), for users
without scans.

A clast is built in four steps, each tied to one shape index:

1. *Form* (EI, FI, Eq. 3-4): a convex polyhedron cut by ``n_cuts`` random planes from an
   ellipsoid of semi-axes a >= b >= c: each plane is tangent to the ellipsoid (support
   distance ``h(n) = sqrt(a^2 nx^2 + b^2 ny^2 + c^2 nz^2)``) pushed inwards by a random
   fraction up to ``cut_depth``, plus six planes bounding the axes, so the crushed facets
   keep the ellipsoid's proportions.  b/a and c/a are then corrected (secant steps in
   logs) by measuring the extents along the principal directions until EI and FI are met;
   the closest of ``iterations`` trials is kept.  Last (after step 4), the mesh is
   stretched along its measured I and S directions (:func:`_polish_form`): a stretch
   along a principal direction scales that extent exactly, so EI and FI land within ~1e-3
   whatever the texture added (tall peaks move the extents by up to 0.05, which the
   ellipsoid's correction alone did not follow).
2. *Corners* (Rd, Eq. 5): every edge and corner is rounded to one radius rho: the
   polyhedron is eroded by rho (each plane moved in by rho) and dilated by a ball of rho
   (the convex hull of balls at the eroded vertices is exactly that Minkowski sum), which
   keeps the faces and so the largest inscribed sphere R_insc (a linear programme over the
   planes).  Geometrically, corners of radius rho give Rd = rho / R_insc.
3. *Surface*: a geodesic sphere of ``subdivisions`` levels is projected radially onto the
   rounded body (ray-plane distances to its convex hull: exact for a convex body).
4. *Texture* (Rg, Eq. 6): each vertex moves radially by ``A R_eq f(u)``, where f is a random
   sum of real spherical harmonics of degrees 6..20 (above the benchmark degree 5 of
   :func:`~dem_core.shapes.indices.roughness` and up to its degree 20, so all of it counts)
   weighted by a Gaussian window of width 2 degrees around a centre degree l_t, normalised
   to mean |f| = 1: the mean deviation over the equivalent radius is A.

The indices *as measured* by :mod:`dem_core.shapes.indices` (what ``demrun shapes``
reports) differ from the geometry: the measured Rg includes the form's own content above
degree 5 (about 0.03 for these polyhedra), and the measured Rd counts every region curved
more sharply than the inscribed sphere.  A texture in Eq. 6's band at Rg >= 0.05 has crests
of radius ~ R_eq / (l_t^2 A), 0.1-0.5 R_insc, wider (wavelength 0.5-2 R_insc) than the
corners, so they are corners by Wadell's definition and no smoothing separates them (see
:func:`~dem_core.shapes.indices.roundness`): on a textured clast the measured Rd is set by
the texture's sharpness, not by rho (0.34-0.41 for any rho / R_insc in 0.1-0.4 with the
former fixed band 6..12).  So with ``match="indices"`` (default) the generator measures
each mesh and corrects (up to ``rounds`` times) the texture amplitude A from the measured
Rg (in quadrature) and the centre degree l_t from the measured Rd (a secant step in logs:
finer relief, sharper crests, lower Rd: the measured Rd falls from ~0.45 at l_t = 6 to
~0.22 at l_t = 20, ~ l_t^-0.65 in between); rho stays Rd R_insc.  On an untextured clast (Rg = 0)
the corner radius is the knob instead (measured Rd 0.20, 0.27, 0.35, 0.43 for
rho / R_insc = 0.05, 0.2, 0.3, 0.4).  The closest mesh is returned, with its measured
indices in ``mesh.metadata["shape_indices"]``; a RuntimeWarning says when a target was
missed.

Sharp and deep relief (low Rd at high Rg) is out of the smooth texture's reach: its crests
sharpen only with the centre degree, and amplitude x degree is capped (MAX_TEXTURE_SLOPE,
beyond which the surface overhangs as seen from its centroid and the measured Rg stops
rising).  When the smooth search misses, a second search uses a *peaked* texture,
``max(f, 0)^2`` (isolated outward peaks, sharp at any degree, the rest of the surface
left alone), with the same knobs; the closer of the two meshes is returned and
``mesh.metadata["synthetic"]["texture_shape"]`` says which.  Its response is noisier
(the measured Rd jumps between ~0.2 and ~0.3 with small changes of degree and amplitude),
so it gets ``PEAKED_EXTRA_ROUNDS`` more rounds.  Where it misses too, a third search uses
the mean of the two fields (each normalised), which reads between them.  The measured Rd
of a textured clast is a step function of the knobs (it jumps, e.g. 0.34 -> 0.57, where
two corners merge into one region or one splits), so a round that comes out worse than
the best so far is not stepped from: the next step starts from the best knobs, half as
far.  Where every search misses on one draw of the texture's random coefficients, the
searches run again on the next draw (up to ``texture_draws``, default TEXTURE_DRAWS;
``mesh.metadata["synthetic"]["texture_draw"]``).  Tried and dropped: ridge networks
(``-|f|``, ``max(0, 1 - |f|)``): their crests join into one corner and read Rd 0.3-0.56
at Rg >= 0.11; correcting the form targets of the peaked searches by the measured EI, FI
(it met no more points and lost two; the final stretch replaced it).

Reachable region (default 5 subdivisions, 20480 faces; tolerances 0.01 on EI, FI, Rg and
0.03 on Rd; ``benchmarks/synthetic_reach.py``): on the grid Rd = 0.2, 0.25, ..., 0.4 x
Rg = 0.05, 0.08, 0.11, 0.14 on three forms (EI, FI, seed = 0.75, 0.6, 3; 0.9, 0.75, 8;
0.6, 0.5, 5) every one of the 60 points is met (41 with the smooth texture alone, 51
with the three textures before the form's final stretch, 59 before the second draw);
41 by the smooth texture, 18 peaked, 1 blend, 1 of them on the second draw.  On the
corners of the paper's box (Rd 0.2, 0.4 x Rg 0.05, 0.14 on the forms 0.5, 0.5; 1.0, 0.5;
0.98, 0.95 and 0.75, 0.62): 16 of 16.  Out of reach: Rd below ~0.15 at Rg 0.14 (sharper
relief needs harmonics above degree 20, beyond Eq. 6's band).  A clast takes 1-8 s where
the smooth texture meets it, 5-32 s where the peaked or blended one does, ~110 s on a
second draw (median 3.7 s, 90th percentile 18 s, largest 110 s over the 60 points, one
core).
``match="geometry"`` builds one mesh with
rho = Rd R_insc and A = Rg at ``texture_degree`` (default 9, about the former band 6..12)
and measures nothing but the form (faster).  Everything is seeded (``numpy.random.default_rng(seed)``).
"""

from __future__ import annotations

import functools
import math

import numpy as np

#: the paper's ranges of the shape indices of its 100 clasts (section 2.3, Fig. 5)
PAPER_RANGES = {"EI": (0.5, 1.0), "FI": (0.5, 1.0), "Rd": (0.2, 0.4), "Rg": (0.05, 0.14)}
#: spherical-harmonic degrees of the texture: above the benchmark degree (5) of Eq. 6 and
#: up to its high degree (20), so all of the texture counts in the measured Rg
TEXTURE_DEGREES = (6, 20)
#: standard deviation [degrees] of the texture's spectral window around its centre degree
TEXTURE_BANDWIDTH = 2.0
#: range of the texture's centre degree
TEXTURE_DEGREE_RANGE = (6.0, 20.0)
#: centre degree when Rd is not matched (match="geometry"): about the former band 6..12
DEFAULT_TEXTURE_DEGREE = 9.0
#: -d ln(measured Rd) / d ln(texture centre degree) on textured clasts (first guess of the
#: Rd correction; measured over Rg 0.05-0.14, module docstring)
RD_DEGREE_SLOPE = 0.65
#: cap on texture amplitude * centre degree (~ the texture's slope): at 2.5 the surface
#: already overhangs as seen from its centroid over ~15 % of its area; beyond it the
#: measured Rg hardly rises with the amplitude any more while Eq. 6's ray casting slows down
MAX_TEXTURE_SLOPE = 2.5
#: d ln(measured Rd) / d ln(corner radius / R_insc) on untextured clasts (0.20-0.43 for 0.05-0.4)
RD_CORNER_SLOPE = 0.4
#: range of the corner radius / R_insc when it is the Rd knob (untextured clasts)
CORNER_RATIO_RANGE = (0.02, 1.0)
#: largest b/a of the ellipsoid the planes are tangent to, in the EI/FI correction: above 1
#: when the cuts leave the body longer along x than the ellipsoid (EI near 1)
MAX_AXIS_RATIO = 1.25
#: peaked texture (the fallback for sharp, deep relief): measured Rg / amplitude, about
#: (1.9-3 over degrees 9-15, amplitudes 0.04-0.1), and the centre degree it starts from
PEAKED_RG_GAIN = 2.2
#: blended texture (half smooth, half peaked; the third search): measured Rg / amplitude
#: (~1.25 at degree 15), and its Rd ~ 0.23 (l / 15)^-0.9 at degrees 15-18
BLEND_RG_GAIN = 1.25
#: peaked texture: measured Rd ~ 0.2 (l / 15)^-0.9 (0.17-0.2 at l = 15, ~0.3 at l = 7-10):
#: the first guess of its centre degree and its secant's default slope
PEAKED_RD_SLOPE = 0.9
#: rounds without progress after which a search gives up (the peaked texture's response
#: is noisier: it gets more)
STALL_ROUNDS = {"smooth": 3, "peaked": 5, "blend": 5}
#: rounds the peaked search gets beyond ``rounds``
PEAKED_EXTRA_ROUNDS = 6
#: draws of the texture's random coefficients tried in turn where every search misses
TEXTURE_DRAWS = 3
#: default tolerance on the measured Rd (absolute)
RD_TOLERANCE = 0.03
#: tolerance on the measured EI and FI (absolute) below which a round counts as matched
FORM_TOLERANCE = 0.01
#: default tolerance on the measured Rg (absolute)
RG_TOLERANCE = 0.01
#: the default tolerances of every index (absolute), as :func:`targets_met` applies them
TOLERANCES = {"EI": FORM_TOLERANCE, "FI": FORM_TOLERANCE, "Rd": RD_TOLERANCE, "Rg": RG_TOLERANCE}


def targets_met(target: dict, measured: dict) -> bool:
    """Whether measured indices (``mesh.metadata["shape_indices"]`` or
    :func:`~dem_core.shapes.indices.shape_indices`) are within the default
    :data:`TOLERANCES` of their targets (dicts with keys EI, FI, Rd, Rg)."""
    return all(abs(measured[k] - target[k]) <= tol for k, tol in TOLERANCES.items())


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


@functools.lru_cache(maxsize=2)
def _texture_basis(subdivisions: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Geodesic sphere of ``subdivisions`` levels and the real spherical harmonics of the
    texture's degrees at its vertices: (faces, unit directions (n, 3), basis (k, n), degree
    of each basis row (k,)).  Cached (36 MB at the default 5 levels); read-only."""
    import trimesh

    from dem_core.shapes.indices import real_spherical_harmonics

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    u = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1)[:, None]
    low, high = TEXTURE_DEGREES
    theta = np.arccos(np.clip(u[:, 2], -1.0, 1.0))
    phi = np.arctan2(u[:, 1], u[:, 0])
    basis = real_spherical_harmonics(theta, phi, high)[low**2:]  # rows l^2 + l + m, l >= low
    degree = np.floor(np.sqrt(np.arange(low**2, (high + 1) ** 2))).astype(np.int64)
    out = (np.asarray(sphere.faces), u, basis, degree)
    for a in out:
        a.setflags(write=False)
    return out


def _texture(basis: np.ndarray, degree: np.ndarray, z: np.ndarray, centre_degree: float) -> np.ndarray:
    """Random field sum_lm w_l z_lm Y_lm at the basis points: z_lm standard normal (fixed by
    the seed), w_l = exp(-(l - centre_degree)^2 / (2 TEXTURE_BANDWIDTH^2)) over the degrees
    TEXTURE_DEGREES, so the field changes continuously with ``centre_degree``."""
    weight = np.exp(-0.5 * ((degree - centre_degree) / TEXTURE_BANDWIDTH) ** 2)
    return (z * weight) @ basis


def _initial_texture_degree(Rd: float) -> float:
    """First guess of the texture's centre degree for a measured Rd: on the default clasts
    the measured Rd is ~ 0.4 (l / 9)^-0.65 (module docstring)."""
    return float(np.clip(9.0 * (Rd / 0.4) ** (-1.0 / RD_DEGREE_SLOPE), *TEXTURE_DEGREE_RANGE))


def _validate(EI, FI, Rd, Rg, equivalent_diameter) -> None:
    for name, v, lo, hi in (("EI", EI, 0.0, 1.0), ("FI", FI, 0.0, 1.0), ("Rd", Rd, 0.0, 1.0),
                            ("Rg", Rg, -1e-12, 0.5)):
        if not lo < v <= hi:
            raise ValueError(f"{name} = {v} is outside ({lo:g}, {hi:g}]")
    if FI > EI:
        raise ValueError(f"FI = {FI} exceeds EI = {EI}: S <= I, so FI = S/L <= EI = I/L")
    if not equivalent_diameter > 0:
        raise ValueError("equivalent_diameter must be > 0 [m]")


def _log_secant(x: float, y: float, target: float, previous: tuple[float, float] | None,
                default_slope: float, bounds: tuple[float, float], reach: float = 1.0) -> float:
    """Next value of a positive knob x for a measured positive y(x) to reach ``target``:
    a secant step in (ln x, ln y) from the previous (x, y), or the slope ``default_slope``
    d ln y / d ln x when the secant is missing or has the wrong sign or a size outside
    [0.3, 3] times the default; steps are limited to a factor e^0.5, x stays in ``bounds``."""
    slope = default_slope
    if previous is not None and abs(math.log(x / previous[0])) > 1e-6:
        secant = (math.log(y) - math.log(previous[1])) / (math.log(x) - math.log(previous[0]))
        if 0.3 <= secant / default_slope <= 3.0:
            slope = secant
    step = reach * float(np.clip((math.log(target) - math.log(y)) / slope, -0.5, 0.5))
    return float(np.clip(x * math.exp(step), *bounds))


def synthetic_clast(EI: float = 0.75, FI: float = 0.6, Rd: float = 0.3, Rg: float = 0.08,
                    equivalent_diameter: float = 0.04, seed: int = 0, n_cuts: int = 14,
                    cut_depth: float = 0.25, subdivisions: int = 5, iterations: int = 8,
                    match: str = "indices", rounds: int = 8, tolerance: float = RG_TOLERANCE,
                    rd_tolerance: float = RD_TOLERANCE, texture_degree: float | None = None,
                    texture_draws: int = TEXTURE_DRAWS):
    """A crushed-rock mesh (``trimesh.Trimesh``, metres, watertight) aiming at the given
    indices (module docstring).  EI, FI in (0, 1] with FI <= EI; Rd in (0, 1]; Rg >= 0 [-];
    equivalent_diameter [m].

    ``match="indices"``: up to ``rounds`` meshes are built and measured
    (:func:`~dem_core.shapes.indices.shape_indices`, as ``demrun shapes`` does); the texture
    amplitude is corrected from the measured Rg (target ``tolerance``, absolute) and the
    texture's centre degree from the measured Rd (target ``rd_tolerance``, absolute; on an
    untextured clast, Rg = 0, the corner radius instead); where that misses, a peaked
    and a blended texture are tried too, and then other draws of the texture's
    coefficients, up to ``texture_draws`` (module docstring).  The closest mesh is returned;
    a RuntimeWarning says when Rd or Rg missed its tolerance (targets outside the reachable
    region, module docstring).  ``texture_degree`` (6-20) fixes the centre degree instead
    (Rd is then not matched).  ``match="geometry"``: one mesh, corners rounded to
    Rd R_insc, texture amplitude Rg R_eq at ``texture_degree`` (default
    DEFAULT_TEXTURE_DEGREE); nothing is measured.

    The measured indices are in ``mesh.metadata["shape_indices"]``, the generator's inputs
    (corner_ratio = rho / R_insc, texture_amplitude, texture_degree, rounds,
    texture_shape, texture_draw) in ``mesh.metadata["synthetic"]``.  Deterministic for a given seed.
    """
    if match not in ("indices", "geometry"):
        raise ValueError("match must be 'indices' or 'geometry'")
    _validate(EI, FI, Rd, Rg, equivalent_diameter)
    if texture_degree is not None and not (TEXTURE_DEGREE_RANGE[0] <= texture_degree
                                           <= TEXTURE_DEGREE_RANGE[1]):
        raise ValueError(f"texture_degree = {texture_degree} is outside {TEXTURE_DEGREE_RANGE}")
    args = dict(EI=EI, FI=FI, equivalent_diameter=equivalent_diameter, seed=seed,
                n_cuts=n_cuts, cut_depth=cut_depth, subdivisions=subdivisions,
                iterations=iterations)
    if match == "geometry":
        degree = DEFAULT_TEXTURE_DEGREE if texture_degree is None else texture_degree
        mesh = _build_clast(corner_ratio=Rd, amplitude=Rg, texture_degree=degree, **args)
        mesh.metadata["synthetic"] = dict(corner_ratio=Rd, texture_amplitude=Rg,
                                          texture_degree=float(degree), rounds=0,
                                          texture_shape="smooth", texture_draw=0)
        return mesh
    import warnings

    from dem_core.shapes.indices import shape_indices

    # the knob that moves the measured Rd: the texture's centre degree on a textured clast
    # (its bumps are the corners), the corner radius on an untextured one
    if texture_degree is not None:
        knob = None
    elif Rg > 0:
        knob, default_slope, bounds = "texture_degree", -RD_DEGREE_SLOPE, TEXTURE_DEGREE_RANGE
    else:
        knob, default_slope, bounds = "corner_ratio", RD_CORNER_SLOPE, CORNER_RATIO_RANGE

    def search(state, shape, amplitude_rule, slope, rounds, draw):
        """Up to ``rounds`` meshes with one texture shape and draw of its coefficients:
        (best, meshes built), best = (misfit, mesh, indices, knobs used)."""
        best, previous, tried, built, stalled, reach = None, None, set(), 0, 0, 1.0
        state["amplitude"] = float(min(state["amplitude"], MAX_TEXTURE_SLOPE / state["texture_degree"]))
        for k in range(rounds):
            key = (state["corner_ratio"], state["amplitude"], state["texture_degree"])
            if key in tried:  # the knobs are at their bounds: nothing new to build
                break
            tried.add(key)
            built += 1
            mesh = _build_clast(**state, **args, texture_shape=shape, texture_draw=draw)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                ind = shape_indices(mesh)
            rd_miss = abs(ind["Rd"] - Rd) / rd_tolerance if knob is not None else 0.0
            rg_miss = abs(ind["Rg"] - Rg) / tolerance if Rg > 0 else 0.0
            form_miss = max(abs(ind["EI"] - EI), abs(ind["FI"] - FI)) / FORM_TOLERANCE
            misfit = max(rd_miss, rg_miss, form_miss)
            stalled = 0 if best is None or misfit < best[0] - 0.05 else stalled + 1
            improved = best is None or misfit < best[0]
            if improved:
                best = (misfit, mesh, ind, dict(state, rounds=k + 1, texture_shape=shape,
                                                texture_draw=draw))
            if misfit <= 1.0 or stalled >= STALL_ROUNDS[shape]:  # matched, or no progress
                break
            if not improved:
                # a worse round (the measured Rd jumps where corners merge or split): step
                # again from the best knobs so far, half as far
                reach *= 0.5
                base = {name: best[3][name] for name in ("corner_ratio", "amplitude", "texture_degree")}
                base_ind = best[2]
                latest = (state[knob], max(ind["Rd"], 1e-3)) if knob is not None else None
            else:
                reach = 1.0
                base, base_ind, latest = dict(state), ind, previous
            state = dict(base)
            if knob is not None:
                x, y = base[knob], max(base_ind["Rd"], 1e-3)
                state[knob] = _log_secant(x, y, Rd, latest, slope, bounds, reach)
                previous = (x, y)
            if Rg > 0:
                amplitude = amplitude_rule(base["amplitude"], base_ind["Rg"])
                if amplitude > 0 and reach < 1.0:
                    amplitude = base["amplitude"] * (amplitude / base["amplitude"]) ** reach
                state["amplitude"] = float(min(amplitude, MAX_TEXTURE_SLOPE / state["texture_degree"]))
        return best, built

    # smooth texture; the amplitude corrected in quadrature (the form adds its own ~0.03)
    smooth_start = dict(corner_ratio=Rd, amplitude=Rg,
                        texture_degree=(_initial_texture_degree(Rd) if texture_degree is None
                                        else float(texture_degree)))
    if knob == "corner_ratio":
        smooth_start["corner_ratio"] = float(np.clip(Rd, *bounds))
    searches = [("smooth", smooth_start, lambda a, rg: math.sqrt(max(0.0, a**2 + Rg**2 - rg**2)),
                 default_slope if knob is not None else 0.0, rounds)]
    if knob == "texture_degree":
        # sharp and deep relief (low Rd at high Rg) is out of the smooth texture's reach:
        # isolated peaks instead, then, where those miss too, the blend of the two (it reads
        # between them); their Rg is a fixed multiple of the amplitude, corrected in
        # proportion, their Rd ~ rd_at_15 (l / 15)^-PEAKED_RD_SLOPE
        for shape, rg_gain, rd_at_15 in (("peaked", PEAKED_RG_GAIN, 0.2),
                                         ("blend", BLEND_RG_GAIN, 0.23)):
            degree = 15.0 * (Rd / rd_at_15) ** (-1.0 / PEAKED_RD_SLOPE)
            searches.append((shape, dict(corner_ratio=Rd, amplitude=Rg / rg_gain,
                                         texture_degree=float(np.clip(degree, *TEXTURE_DEGREE_RANGE))),
                             lambda a, rg: a * Rg / max(rg, 1e-3), -PEAKED_RD_SLOPE,
                             rounds + PEAKED_EXTRA_ROUNDS))
    # the measured Rd of a textured clast jumps where corners merge or split, so where every
    # search misses on one draw of the texture's coefficients, the next draw gets its turn
    best, built = None, 0
    for draw in range(texture_draws if Rg > 0 else 1):
        for shape, state, rule, slope, n_rounds in searches:
            found, more = search(dict(state), shape, rule, slope, n_rounds, draw)
            built += more
            if best is None or found[0] < best[0]:
                best = found
            if best[0] <= 1.0:
                break
        if best[0] <= 1.0:
            break
    misfit, mesh, ind, used = best
    mesh.metadata["shape_indices"] = {key: float(ind[key]) for key in ("EI", "FI", "Rd", "Rg")}
    mesh.metadata["synthetic"] = dict(corner_ratio=used["corner_ratio"],
                                      texture_amplitude=used["amplitude"],
                                      texture_degree=used["texture_degree"], rounds=used["rounds"],
                                      texture_shape=used["texture_shape"],
                                      texture_draw=used["texture_draw"])
    if misfit > 1.0:
        warnings.warn(
            f"synthetic clast (seed {seed}): measured EI, FI, Rd, Rg = {ind['EI']:.3f}, "
            f"{ind['FI']:.3f}, {ind['Rd']:.3f}, {ind['Rg']:.3f} for targets {EI:g}, {FI:g}, "
            f"{Rd:g}, {Rg:g} (tolerances {FORM_TOLERANCE:g}, {FORM_TOLERANCE:g}, "
            f"{rd_tolerance:g}, {tolerance:g}) after {built} rounds; see "
            "dem_core.shapes.synthetic for the reachable region",
            RuntimeWarning, stacklevel=2)
    return mesh


def _build_clast(EI, FI, corner_ratio, amplitude, texture_degree, equivalent_diameter, seed,
                 n_cuts, cut_depth, subdivisions, iterations, texture_shape="smooth",
                 texture_draw=0):
    """One mesh: form matched to EI, FI (steps 1 and 3 of the module docstring), every edge
    and corner rounded to corner_ratio * R_insc (step 2), radial texture of mean |.| =
    amplitude * R_eq centred on degree texture_degree (step 4), ``texture_shape`` "smooth"
    (the field f), "peaked" (max(f, 0)^2: isolated outward peaks, module docstring) or
    "blend" (the mean of the two, each normalised)."""
    import trimesh

    rng = np.random.default_rng(seed)
    unit_n = rng.normal(size=(n_cuts, 3))
    unit_n /= np.linalg.norm(unit_n, axis=1)[:, None]
    depth = rng.uniform(0.0, cut_depth, n_cuts)
    tex_rng_state = rng.integers(0, 2**63 - 1)
    faces, u, basis, degree = _texture_basis(subdivisions)
    if amplitude > 0:
        z = np.random.default_rng(tex_rng_state if texture_draw == 0
                                  else (int(tex_rng_state), texture_draw)).normal(size=len(basis))
        f = _texture(basis, degree, z, texture_degree)
        if texture_shape in ("peaked", "blend"):
            peaks = np.maximum(f, 0.0) ** 2
            if texture_shape == "peaked":
                f = peaks
            else:  # half smooth, half peaked, each of mean |.| = 1
                f = 0.5 * f / np.mean(np.abs(f)) + 0.5 * peaks / np.mean(np.abs(peaks))
    else:
        f = np.zeros(len(u))
    normals = np.vstack([unit_n, np.eye(3), -np.eye(3)])
    ratios = np.array([EI, FI])  # b/a and c/a of the ellipsoid the planes are tangent to
    best, previous = None, None
    for _ in range(iterations):
        h = np.sqrt(normals[:, 0] ** 2 + (ratios[0] * normals[:, 1]) ** 2
                    + (ratios[1] * normals[:, 2]) ** 2) * np.r_[1.0 - depth, np.ones(6)]
        r_insc, centre = _inscribed(normals, h)
        fn, fd = _rounded_hull(normals, h, corner_ratio * r_insc)
        t = _radial_projection(u, fn, fd, centre)
        mesh = trimesh.Trimesh(centre + u * t[:, None], faces, process=False)
        if amplitude > 0:  # texture: radial displacement of mean |.| = amplitude * R_eq
            r_eq = (3.0 * mesh.volume / (4.0 * math.pi)) ** (1.0 / 3.0)
            w = _vertex_areas(mesh)
            g = f / (np.sum(np.abs(f) * w) / np.sum(w))
            mesh = trimesh.Trimesh(mesh.vertices + (amplitude * r_eq * g)[:, None] * u, faces,
                                   process=False)
        L, I, S = _principal_extents(mesh.vertices, mesh.faces)
        measured = np.array([I / L, S / L])
        miss = float(np.max(np.abs(measured - [EI, FI])))
        if best is None or miss < best[0]:
            best = (miss, mesh)
        if miss < 2e-3:
            break
        # correct the axis ratios towards the targets: a secant step in logs per ratio (the
        # texture and the cuts add to the extents, so they follow the axes less than 1:1)
        gain = np.ones(2)
        if previous is not None:
            d_ratio = np.log(ratios / previous[0])
            with np.errstate(divide="ignore", invalid="ignore"):
                secant = np.log(measured / previous[1]) / d_ratio
            gain = np.where((np.abs(d_ratio) > 1e-9) & (secant > 0.2) & (secant < 2.0), secant, 1.0)
        previous = (ratios.copy(), measured)
        step = np.clip(np.log(np.array([EI, FI]) / measured) / gain, -0.3, 0.3)
        ratios = ratios * np.exp(step)
        ratios[0] = min(MAX_AXIS_RATIO, ratios[0])
        ratios[1] = min(ratios[0], ratios[1])
    mesh = best[1]
    mesh = _polish_form(mesh, EI, FI)
    # scale to the equivalent diameter, centre on the centroid
    mesh.apply_translation(-mesh.center_mass)
    d_eq = (6.0 * mesh.volume / math.pi) ** (1.0 / 3.0)
    mesh.apply_scale(equivalent_diameter / d_eq)
    return mesh


def _polish_form(mesh, EI, FI, steps=4, tolerance=1e-3):
    """Stretch ``mesh`` along its measured I and S directions (Eq. 1-4, as
    :func:`~dem_core.shapes.indices.elongation_flatness` measures them) until I/L = EI and
    S/L = FI: a stretch along a principal direction scales that extent exactly and leaves
    the other two; the directions move a little with it, hence a few steps."""
    import trimesh

    from dem_core.shapes.indices import elongation_flatness

    best = None
    for _ in range(steps):
        m = elongation_flatness(mesh)
        miss = max(abs(m["EI"] - EI), abs(m["FI"] - FI))
        if best is None or miss < best[0]:
            best = (miss, mesh)
        if miss < tolerance:
            break
        axes = m["axes"]
        stretch = axes @ np.diag([1.0, EI / m["EI"], FI / m["FI"]]) @ axes.T
        c = mesh.vertices.mean(axis=0)
        mesh = trimesh.Trimesh(c + (mesh.vertices - c) @ stretch, mesh.faces, process=False)
    return best[1]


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
