"""Clump templates from a clast mesh: a bubble pack of overlapping pebbles (paper Sect. 3.1).

The paper builds its clump-based clasts with PFC's ``clump template create ... bubblepack
distance D ratio R``, which implements the Bubble Pack algorithm of Taghavi (2011,
"Automatic clump generation based on mid-surface", Proc. 2nd Int. FLAC/DEM Symposium).
This module is our own algorithm after the same idea; no code of PFC or of any other
clump generator is used.

What the reference says (read for this module)
------------------------------------------------
* Itasca's manual, ``clump template`` command (docs.itascacg.com, PFC 6.0 and Itasca 9.0
  pages, read as stored excerpts): for ``bubblepack`` "the surface mesh is refined to
  provide an optimal facet size" and "an approximation of the medial axis is calculated",
  represented "as a set of spheres that are nearly tangent with the surface"; prospective
  pebbles are chosen among those spheres by the distance from their centre to the
  surface (the excerpt ends there).  Templates have unit density and their mass
  properties may come from the closed surface rather than from the overlapping pebbles
  (we do that: :attr:`ClumpTemplate.volume` and the inertia are the mesh's).
* The paper (Sect. 3.1): 'Distance' is "an angular measure of smoothness in degrees from
  0 to 180", 'Ratio' "the radius ratio of smallest pebble to largest pebble"; larger
  'Distance' gives smoother surfaces and more pebbles (Fig. 6, Fig. 7).
* A public re-implementation attempt (a Python ``bubblePack.py`` in a clump-generation
  package on GitHub) reads 'distance' as the largest allowed *intersection angle* of a
  new pebble with every pebble already placed, and 'ratio' as a lower bound
  ``r >= ratio * r_max`` on the candidates taken largest first.  Taghavi's paper itself
  was not available to us; the reading below is that one, made precise.

What 'distance' and 'ratio' mean here
-------------------------------------
For two overlapping pebbles (c1, r1), (c2, r2) at centre distance d, the intersection
angle theta in [0, 180] deg is

    cos(theta) = (d**2 - r1**2 - r2**2) / (2 r1 r2),

i.e. theta = 180 - beta where beta is the angle between the two pebbles' outward normals
along their circle of intersection.  theta = 0 when the pebbles just touch (a sharp cusp
between them), theta -> 180 when one swallows the other (a seamless surface).  A candidate
pebble is *rejected when theta > distance with any pebble already placed* (disjoint
pebbles have no angle and are allowed).  So 'distance' is the smoothest seam allowed:
larger values let pebbles overlap more, the clump surface gets smoother and the pebble
count grows.  For two equal pebbles of radius r the closest spacing is
``r * sqrt(2 (1 + cos(distance)))``: 1.53 r at 80 deg, 1.29 r at 100 deg, 0.35 r at 160 deg.

'ratio' is exactly the smallest over the largest pebble radius allowed in the template:
every pebble satisfies ``radius >= ratio * radius.max()`` (ratio = 1: pebbles of the
largest size only).

The algorithm
-------------
1. Mass properties of the closed mesh (volume, centroid, inertia per unit density, exact
   polyhedral integrals via trimesh), computed after shifting the mesh near the origin
   (scanned meshes can sit hundreds of metres away in 32-bit floats).  The principal frame
   has inertia[0] <= inertia[1] <= inertia[2] and a proper rotation; all the work below is
   done in that body frame.
2. Surface samples: the mesh is subdivided until no edge exceeds
   ``equivalent_diameter / resolution``; the face centroids are the samples, the face
   normals their exact normals.
3. Candidate pebbles on the medial surface: for every sample p with inward normal n the
   largest ball tangent to the surface at p and empty of samples (the shrinking-ball
   construction of Ma et al. 2012, solved directly as a minimum over the samples in a
   k-d tree).  Its centre lies on the sampled medial surface, its radius is the local
   half thickness.  Balls that touch the surface only within 30 deg of p (seen from
   their centre; "touch": closer than 1.02 r) are dropped: they sit on the noise branches
   that every facet edge of a smooth, tessellated surface adds to the medial axis.
   Without this pruning the pebble count of a smooth body grows with the mesh and sample
   resolution instead of settling (an ellipsoid: 7 -> 31 pebbles from resolution 24 to
   72 at distance 80; with it 3 -> 3); edges whose faces meet at less than 150 deg
   keep theirs.
4. Greedy selection, largest candidate first (stable sort: deterministic):
   a candidate is skipped when its tangent point is already reached by a placed pebble
   (closer than ``1 + 0.05`` times that pebble's radius to its centre: it would add no new
   surface), or when its intersection angle with a placed pebble exceeds 'distance';
   otherwise its radius is cut to the *exact* distance from its centre to the mesh
   triangles and its centre must be inside the mesh (generalised winding number), so no
   pebble protrudes from the surface.  The loop stops at the first candidate smaller than
   ``ratio * r_max`` or at ``max_pebbles``.  Pebbles that end below ``ratio * r_max``
   after the exact-radius cut are dropped, so the ratio bound holds exactly.
5. The volume of the union of the pebbles (:func:`union_volume`) gives the template's
   equivalent diameter DT and its filling rate DT / DS (paper Eq. 7 for one mesh).

Eq. 7 of the paper writes R_f as a *sum* of DT_i / DS_i over the N_t meshes times 100 %;
a percentage near 100 % only makes sense for the mean, so :func:`filling_rate` returns the
mean (as a fraction, 1 = 100 %).

Nothing random is used anywhere: the same mesh and parameters give the same template.
Units are SI throughout (m, m^3, m^5 for inertia per unit density, degrees for distance).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numba import prange

from dem_core.config import jit, pjit

if TYPE_CHECKING:  # pragma: no cover
    import trimesh

__all__ = [
    "ClumpTemplate",
    "bubble_pack",
    "union_volume",
    "filling_rate",
    "save_template",
    "load_template",
    "sweep",
    "write_sweep_csv",
    "plot_sweep",
]

#: A sample counts as reached by a pebble (c, r) when |s - c| <= (1 + _COVER_FRACTION) r.
_COVER_FRACTION = 0.05
#: Candidate balls that touch the surface only within this angle [deg] of their tangent
#: point, seen from the centre, sit on noise branches of the sampled medial axis (they
#: graze one nearly flat patch) and are left out; "touch" means closer to the centre
#: than (1 + _TOUCH_SHELL) r.
_MIN_SEPARATION = 30.0
_TOUCH_SHELL = 0.02
#: Largest number of coarse cells :func:`union_volume` lays out before coarsening.
_MAX_COARSE_CELLS = 20_000_000
#: Fine cells per coarse cell edge in :func:`union_volume`.
_FINE_PER_COARSE = 8

_FORMAT = "dem_core.clump_template"
_FORMAT_VERSION = 1
_SCALAR_UNITS = {
    "volume": "m^3",
    "equivalent_diameter": "m",
    "union_volume": "m^3",
    "template_equivalent_diameter": "m",
    "distance": "deg",
    "ratio": "1",
    "build_seconds": "s",
}
_ARRAY_UNITS = {
    "position": "m",
    "radius": "m",
    "principal_inertia_per_density": "m^5",
    "rotation": "1",
    "centroid": "m",
}


# --------------------------------------------------------------------------------------
# The template
# --------------------------------------------------------------------------------------
@dataclass(eq=False)
class ClumpTemplate:
    """A clump template: pebbles in the clast's principal body frame, mass from the mesh.

    A point ``x_body`` of the template is ``rotation @ x_body + centroid`` in the mesh
    frame.  Multiply ``volume`` and ``principal_inertia_per_density`` by the clast
    density [kg/m^3] to get its mass [kg] and principal moments [kg m^2].
    """

    position: np.ndarray  #: (n, 3) pebble centres in the body frame [m]
    radius: np.ndarray  #: (n,) pebble radii [m]
    volume: float  #: clast (mesh) volume [m^3]
    principal_inertia_per_density: np.ndarray  #: (3,) ascending, about the centroid [m^5]
    rotation: np.ndarray  #: (3, 3) body -> mesh frame, proper rotation
    centroid: np.ndarray  #: (3,) centre of volume in the mesh frame [m]
    equivalent_diameter: float  #: diameter of the sphere of the mesh volume, DS [m]
    union_volume: float  #: volume of the union of the pebbles [m^3]
    template_equivalent_diameter: float  #: diameter of the sphere of union_volume, DT [m]
    distance: float  #: smoothness angle used [deg]
    ratio: float  #: smallest / largest pebble radius allowed [-]
    source: str = ""  #: mesh file name, or ''
    build_seconds: float = 0.0  #: wall time to build the template [s]

    @property
    def n_pebbles(self) -> int:
        return int(self.radius.shape[0])

    @property
    def filling_rate(self) -> float:
        """DT / DS of this template (paper Eq. 7 for one mesh) [-]."""
        return float(self.template_equivalent_diameter / self.equivalent_diameter)


def _equivalent_diameter(volume: float) -> float:
    return float((6.0 * volume / math.pi) ** (1.0 / 3.0))


# --------------------------------------------------------------------------------------
# Kernels (flat arrays in, flat arrays out)
# --------------------------------------------------------------------------------------
@jit
def _point_triangle_distance2(p, a, b, c):
    """Squared distance from point p to the triangle (a, b, c) (closest-point regions)."""
    ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    ac0, ac1, ac2 = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    ap0, ap1, ap2 = p[0] - a[0], p[1] - a[1], p[2] - a[2]
    d1 = ab0 * ap0 + ab1 * ap1 + ab2 * ap2
    d2 = ac0 * ap0 + ac1 * ap1 + ac2 * ap2
    if d1 <= 0.0 and d2 <= 0.0:  # nearest to vertex a
        return ap0 * ap0 + ap1 * ap1 + ap2 * ap2
    bp0, bp1, bp2 = p[0] - b[0], p[1] - b[1], p[2] - b[2]
    d3 = ab0 * bp0 + ab1 * bp1 + ab2 * bp2
    d4 = ac0 * bp0 + ac1 * bp1 + ac2 * bp2
    if d3 >= 0.0 and d4 <= d3:  # vertex b
        return bp0 * bp0 + bp1 * bp1 + bp2 * bp2
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:  # edge ab
        t = d1 / (d1 - d3)
        e0, e1, e2 = ap0 - t * ab0, ap1 - t * ab1, ap2 - t * ab2
        return e0 * e0 + e1 * e1 + e2 * e2
    cp0, cp1, cp2 = p[0] - c[0], p[1] - c[1], p[2] - c[2]
    d5 = ab0 * cp0 + ab1 * cp1 + ab2 * cp2
    d6 = ac0 * cp0 + ac1 * cp1 + ac2 * cp2
    if d6 >= 0.0 and d5 <= d6:  # vertex c
        return cp0 * cp0 + cp1 * cp1 + cp2 * cp2
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:  # edge ac
        t = d2 / (d2 - d6)
        e0, e1, e2 = ap0 - t * ac0, ap1 - t * ac1, ap2 - t * ac2
        return e0 * e0 + e1 * e1 + e2 * e2
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:  # edge bc
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        e0 = bp0 - t * (c[0] - b[0])
        e1 = bp1 - t * (c[1] - b[1])
        e2 = bp2 - t * (c[2] - b[2])
        return e0 * e0 + e1 * e1 + e2 * e2
    inv = 1.0 / (va + vb + vc)  # inside the face
    v = vb * inv
    w = vc * inv
    e0 = ap0 - v * ab0 - w * ac0
    e1 = ap1 - v * ab1 - w * ac1
    e2 = ap2 - v * ab2 - w * ac2
    return e0 * e0 + e1 * e1 + e2 * e2


@jit
def _distance_to_mesh(p, vertices, faces):
    """Unsigned distance from p to a triangle mesh (all faces) [m]."""
    best = np.inf
    for f in range(faces.shape[0]):
        d2 = _point_triangle_distance2(p, vertices[faces[f, 0]], vertices[faces[f, 1]],
                                       vertices[faces[f, 2]])
        if d2 < best:
            best = d2
    return math.sqrt(best)


@jit
def _winding_number(p, vertices, faces):
    """Generalised winding number of a closed, outward-wound mesh about p (1 in, 0 out).

    Sum of the triangles' signed solid angles (Van Oosterom & Strackee 1983) over 4 pi.
    """
    total = 0.0
    for f in range(faces.shape[0]):
        a = vertices[faces[f, 0]] - p
        b = vertices[faces[f, 1]] - p
        c = vertices[faces[f, 2]] - p
        la = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        lb = math.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
        lc = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
        det = (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
               + a[2] * (b[0] * c[1] - b[1] * c[0]))
        ab = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
        ac = a[0] * c[0] + a[1] * c[1] + a[2] * c[2]
        bc = b[0] * c[0] + b[1] * c[1] + b[2] * c[2]
        total += 2.0 * math.atan2(det, la * lb * lc + ab * lc + ac * lb + bc * la)
    return total / (4.0 * math.pi)


@jit
def _angles_allowed(c, r, position, radius, n, cos_limit):
    """True when the sphere (c, r) meets none of the first n pebbles at an angle > limit."""
    for j in range(n):
        d0 = c[0] - position[j, 0]
        d1 = c[1] - position[j, 1]
        d2 = c[2] - position[j, 2]
        rj = radius[j]
        cos_theta = (d0 * d0 + d1 * d1 + d2 * d2 - r * r - rj * rj) / (2.0 * r * rj)
        if cos_theta < cos_limit:  # theta > distance, or (cos < -1) one inside the other
            return False
    return True


@jit
def _select_pebbles(centre, radius, order, samples, vertices, faces, cos_limit, ratio,
                    cover_fraction, max_pebbles):
    """Greedy bubble pack, largest candidate first (module docstring, step 4).

    centre (m, 3), radius (m,): candidate balls, candidate i tangent at samples[i];
    order: candidates by decreasing radius.  Returns the chosen candidate indices and
    their (exact) radii, in the order they were placed.
    """
    n_samples = samples.shape[0]
    covered = np.zeros(n_samples, dtype=np.bool_)
    chosen = np.empty(max_pebbles, dtype=np.int64)
    position = np.empty((max_pebbles, 3))
    chosen_radius = np.empty(max_pebbles)
    n = 0
    r_max = 0.0
    for k in range(order.shape[0]):
        if n >= max_pebbles:
            break
        i = order[k]
        r = radius[i]
        if n > 0 and r < ratio * r_max:
            break  # every later candidate is smaller still
        if covered[i]:
            continue
        c = centre[i]
        if not _angles_allowed(c, r, position, chosen_radius, n, cos_limit):
            continue
        r_exact = _distance_to_mesh(c, vertices, faces)
        if r_exact < r:
            r = r_exact
            if n > 0 and r < ratio * r_max:
                continue
            if not _angles_allowed(c, r, position, chosen_radius, n, cos_limit):
                continue
        if r <= 0.0 or _winding_number(c, vertices, faces) < 0.5:
            continue
        chosen[n] = i
        position[n] = c
        chosen_radius[n] = r
        n += 1
        if r > r_max:
            r_max = r
        reach2 = (r * (1.0 + cover_fraction)) ** 2
        for s in range(n_samples):
            if not covered[s]:
                e0 = samples[s, 0] - c[0]
                e1 = samples[s, 1] - c[1]
                e2 = samples[s, 2] - c[2]
                if e0 * e0 + e1 * e1 + e2 * e2 <= reach2:
                    covered[s] = True
    return chosen[:n].copy(), chosen_radius[:n].copy()


@jit
def _kdtree_build(points, leaf_size):
    """A k-d tree over points: median splits on the widest axis (stable sorts).

    Returns the permutation of the points and, per node, its bounding box (lo, hi), its
    slice [start, end) of the permutation and its children (-1 for a leaf).
    """
    n = points.shape[0]
    perm = np.arange(n)
    max_nodes = 4 * (n // leaf_size + 2)
    lo = np.empty((max_nodes, 3))
    hi = np.empty((max_nodes, 3))
    start = np.empty(max_nodes, dtype=np.int64)
    end = np.empty(max_nodes, dtype=np.int64)
    left = np.full(max_nodes, -1, dtype=np.int64)
    right = np.full(max_nodes, -1, dtype=np.int64)
    todo = np.empty((max_nodes, 3), dtype=np.int64)  # (node, start, end)
    todo[0, 0], todo[0, 1], todo[0, 2] = 0, 0, n
    n_todo = 1
    n_nodes = 1
    while n_todo > 0:
        n_todo -= 1
        node, s, e = todo[n_todo, 0], todo[n_todo, 1], todo[n_todo, 2]
        start[node] = s
        end[node] = e
        for ax in range(3):
            a = np.inf
            b = -np.inf
            for t in range(s, e):
                v = points[perm[t], ax]
                a = min(a, v)
                b = max(b, v)
            lo[node, ax] = a
            hi[node, ax] = b
        if e - s <= leaf_size:
            continue
        axis = 0
        for ax in range(1, 3):
            if hi[node, ax] - lo[node, ax] > hi[node, axis] - lo[node, axis]:
                axis = ax
        sub = perm[s:e].copy()
        keys = np.empty(e - s)
        for t in range(e - s):
            keys[t] = points[sub[t], axis]
        order = np.argsort(keys, kind="mergesort")
        for t in range(e - s):
            perm[s + t] = sub[order[t]]
        mid = (s + e) // 2
        left[node] = n_nodes
        right[node] = n_nodes + 1
        todo[n_todo, 0], todo[n_todo, 1], todo[n_todo, 2] = n_nodes, s, mid
        todo[n_todo + 1, 0], todo[n_todo + 1, 1], todo[n_todo + 1, 2] = n_nodes + 1, mid, e
        n_todo += 2
        n_nodes += 2
    return (perm, lo[:n_nodes].copy(), hi[:n_nodes].copy(), start[:n_nodes].copy(),
            end[:n_nodes].copy(), left[:n_nodes].copy(), right[:n_nodes].copy())


@jit
def _box_gap2(c0, c1, c2, lo, hi, node):
    """Squared distance from the point (c0, c1, c2) to a node's bounding box."""
    g = 0.0
    for ax, v in ((0, c0), (1, c1), (2, c2)):
        if v < lo[node, ax]:
            g += (lo[node, ax] - v) ** 2
        elif v > hi[node, ax]:
            g += (v - hi[node, ax]) ** 2
    return g


@pjit
def _medial_radii(samples, inward, perm, lo, hi, start, end, left, right, r_cap):
    """Radius of the largest sample-free ball tangent at each sample (k-d tree search).

    The ball tangent at p of radius best contains exactly the samples with r(q) < best
    (see :func:`_medial_balls`), and the balls shrink into one another, so a node whose
    box misses the current ball is never needed again.
    """
    m = samples.shape[0]
    out = np.empty(m)
    for i in prange(m):
        p0, p1, p2 = samples[i, 0], samples[i, 1], samples[i, 2]
        n0, n1, n2 = inward[i, 0], inward[i, 1], inward[i, 2]
        best = r_cap
        stack = np.empty(256, dtype=np.int64)
        stack[0] = 0
        top = 1
        while top > 0:
            top -= 1
            node = stack[top]
            c0, c1, c2 = p0 + best * n0, p1 + best * n1, p2 + best * n2
            if _box_gap2(c0, c1, c2, lo, hi, node) >= best * best:
                continue
            if left[node] < 0:
                for t in range(start[node], end[node]):
                    q = perm[t]
                    if q == i:
                        continue
                    e0 = samples[q, 0] - p0
                    e1 = samples[q, 1] - p1
                    e2 = samples[q, 2] - p2
                    dn = n0 * e0 + n1 * e1 + n2 * e2
                    if dn <= 0.0:
                        continue
                    rq = (e0 * e0 + e1 * e1 + e2 * e2) / (2.0 * dn)
                    if rq < best:
                        best = rq
                continue
            a = left[node]
            b = right[node]
            if _box_gap2(c0, c1, c2, lo, hi, a) < _box_gap2(c0, c1, c2, lo, hi, b):
                a, b = b, a
            stack[top] = a  # the farther child waits
            stack[top + 1] = b  # the nearer one is searched first
            top += 2
        out[i] = best
    return out


@pjit
def _well_separated(samples, centre, radius, perm, lo, hi, start, end, left, right, shell,
                    cos_limit):
    """True where a medial ball touches the surface at two well separated places.

    Ball i (tangent at sample i) qualifies when some sample q in its shell,
    |q - c| <= (1 + shell) r, is seen from the centre at an angle from sample i whose
    cosine is <= cos_limit.  Balls that only graze one nearly flat patch (the noise
    branches of a sampled medial axis) do not.
    """
    m = samples.shape[0]
    out = np.zeros(m, dtype=np.bool_)
    for i in prange(m):
        c0, c1, c2 = centre[i, 0], centre[i, 1], centre[i, 2]
        a0, a1, a2 = samples[i, 0] - c0, samples[i, 1] - c1, samples[i, 2] - c2
        la = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        reach = radius[i] * (1.0 + shell)
        reach2 = reach * reach
        stack = np.empty(256, dtype=np.int64)
        stack[0] = 0
        top = 1
        found = False
        while top > 0 and not found:
            top -= 1
            node = stack[top]
            if _box_gap2(c0, c1, c2, lo, hi, node) > reach2:
                continue
            if left[node] < 0:
                for t in range(start[node], end[node]):
                    q = perm[t]
                    e0 = samples[q, 0] - c0
                    e1 = samples[q, 1] - c1
                    e2 = samples[q, 2] - c2
                    d2 = e0 * e0 + e1 * e1 + e2 * e2
                    if d2 <= reach2 and d2 > 0.0 and \
                            a0 * e0 + a1 * e1 + a2 * e2 <= cos_limit * la * math.sqrt(d2):
                        found = True
                        break
                continue
            stack[top] = left[node]
            stack[top + 1] = right[node]
            top += 2
        out[i] = found
    return out


@pjit
def _union_volume_kernel(position, radius, lo, coarse, h, m, shape):
    """Volume of a union of spheres on a two-level grid [m^3].

    Coarse cells of edge ``coarse`` that lie wholly inside one sphere count in full, those
    that touch no sphere count nothing; the others are split into m**3 fine cells of
    edge h, each weighted by the smoothed indicator clip(0.5 + phi / h, 0, 1) with
    phi = max_j (r_j - |x - c_j|) (exact for plane boundaries; for a sphere the bias is
    +(h / r)**2 / 4).  One x-slab per parallel task, slab sums added in order.
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    n = radius.shape[0]
    margin = 0.5 * math.sqrt(3.0) * coarse + 0.5 * h
    slab = np.zeros(nx)
    for ix in prange(nx):
        in_x = np.empty(n, dtype=np.int64)
        in_y = np.empty(n, dtype=np.int64)
        near = np.empty(n, dtype=np.int64)
        x0 = lo[0] + ix * coarse
        n_x = 0
        for j in range(n):
            if position[j, 0] - radius[j] < x0 + coarse + h and \
                    position[j, 0] + radius[j] > x0 - h:
                in_x[n_x] = j
                n_x += 1
        acc = 0.0
        if n_x == 0:
            slab[ix] = 0.0
            continue
        xc = x0 + 0.5 * coarse
        for iy in range(ny):
            y0 = lo[1] + iy * coarse
            n_y = 0
            for q in range(n_x):
                j = in_x[q]
                if position[j, 1] - radius[j] < y0 + coarse + h and \
                        position[j, 1] + radius[j] > y0 - h:
                    in_y[n_y] = j
                    n_y += 1
            if n_y == 0:
                continue
            yc = y0 + 0.5 * coarse
            for iz in range(nz):
                z0 = lo[2] + iz * coarse
                zc = z0 + 0.5 * coarse
                full = False
                n_near = 0
                for q in range(n_y):
                    j = in_y[q]
                    d0 = xc - position[j, 0]
                    d1 = yc - position[j, 1]
                    d2 = zc - position[j, 2]
                    d = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                    if d + margin <= radius[j]:
                        full = True
                        break
                    if d - margin < radius[j]:
                        near[n_near] = j
                        n_near += 1
                if full:
                    acc += coarse * coarse * coarse
                    continue
                if n_near == 0:
                    continue
                s = 0.0
                for a in range(m):
                    px = x0 + (a + 0.5) * h
                    for b in range(m):
                        py = y0 + (b + 0.5) * h
                        for cc in range(m):
                            pz = z0 + (cc + 0.5) * h
                            phi = -np.inf
                            for q in range(n_near):
                                j = near[q]
                                e0 = px - position[j, 0]
                                e1 = py - position[j, 1]
                                e2 = pz - position[j, 2]
                                v = radius[j] - math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                                if v > phi:
                                    phi = v
                            f = 0.5 + phi / h
                            if f >= 1.0:
                                s += 1.0
                            elif f > 0.0:
                                s += f
                acc += s * h * h * h
        slab[ix] = acc
    total = 0.0
    for ix in range(nx):
        total += slab[ix]
    return total


# --------------------------------------------------------------------------------------
# Union volume
# --------------------------------------------------------------------------------------
def union_volume(position, radius, cells_per_radius: int = 20) -> float:
    """Volume of the union of overlapping spheres [m^3].

    position: (n, 3) centres [m]; radius: (n,) radii [m] (> 0).  A two-level grid whose
    fine cells have edge ``min(radius) / cells_per_radius``; the boundary is smoothed over
    one fine cell, so the error is about +(1 / cells_per_radius)**2 / 4 relative for the
    smallest sphere (0.06 % at the default 20) plus a far smaller lattice term.  Very wide
    radius spreads coarsen the grid (at most ~2e7 coarse cells) and lose some accuracy.
    """
    position = np.ascontiguousarray(position, dtype=np.float64).reshape(-1, 3)
    radius = np.ascontiguousarray(radius, dtype=np.float64).reshape(-1)
    if position.shape[0] != radius.shape[0]:
        raise ValueError(f"position has {position.shape[0]} rows but radius has "
                         f"{radius.shape[0]} entries")
    if radius.shape[0] == 0:
        return 0.0
    if not np.all(np.isfinite(position)) or not np.all(np.isfinite(radius)):
        raise ValueError("position and radius must be finite")
    if np.any(radius <= 0.0):
        raise ValueError("radius must be > 0 for every sphere")
    if int(cells_per_radius) < 2:
        raise ValueError(f"cells_per_radius must be >= 2, got {cells_per_radius}")
    h = float(radius.min()) / int(cells_per_radius)
    m = _FINE_PER_COARSE
    lo = (position - radius[:, None]).min(axis=0) - h
    hi = (position + radius[:, None]).max(axis=0) + h
    extent = hi - lo
    coarse = m * h
    n_cells = np.prod(np.ceil(extent / coarse))
    if n_cells > _MAX_COARSE_CELLS:
        coarse *= (n_cells / _MAX_COARSE_CELLS) ** (1.0 / 3.0)
        h = coarse / m
    shape = np.ceil(extent / coarse).astype(np.int64)
    return float(_union_volume_kernel(position, radius, lo, coarse, h, m, shape))


# --------------------------------------------------------------------------------------
# Preparation (shared by every (distance, ratio) of one mesh)
# --------------------------------------------------------------------------------------
class _Prepared(NamedTuple):
    vertices: np.ndarray  # (nv, 3) mesh vertices in the body frame [m]
    faces: np.ndarray  # (nf, 3) int64, outward winding
    samples: np.ndarray  # (m, 3) surface samples, body frame [m]
    centre: np.ndarray  # (m, 3) candidate ball centres [m]
    radius: np.ndarray  # (m,) candidate ball radii [m]
    order: np.ndarray  # (k,) the well-separated candidates by decreasing radius
    volume: float
    centroid: np.ndarray
    rotation: np.ndarray
    principal_inertia: np.ndarray
    equivalent_diameter: float
    seconds: float


def _principal_frame(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ascending principal moments and a proper rotation whose columns are the axes."""
    inertia = 0.5 * (inertia + inertia.T)
    values, vectors = np.linalg.eigh(inertia)  # ascending
    for k in range(3):  # a fixed sign: the largest component of each axis is positive
        col = vectors[:, k]
        if col[np.argmax(np.abs(col))] < 0.0:
            vectors[:, k] = -col
    if np.linalg.det(vectors) < 0.0:
        vectors[:, 2] = -vectors[:, 2]
    return values, vectors


#: thinnest clast accepted, smallest over largest extent of its oriented box [-]
MIN_ASPECT = 0.01


def _check_mesh(mesh) -> None:
    import trimesh

    if not isinstance(mesh, trimesh.Trimesh):
        raise TypeError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) < 4:
        raise ValueError("mesh must be a closed triangle mesh (it has fewer than 4 faces)")
    if not mesh.is_watertight:
        raise ValueError("mesh must be watertight (a closed surface); repair it first")
    ext = np.sort(np.asarray(mesh.bounding_box_oriented.primitive.extents, dtype=float))
    if not np.all(np.isfinite(ext)) or not ext[0] > MIN_ASPECT * ext[2]:
        raise ValueError(f"the mesh is {ext[2]:.3g} long but only {ext[0]:.3g} thick (flatness "
                         f"below {MIN_ASPECT}): a sheet, not a clast; a bubble packing of it "
                         "would take hours")


def _prepare(mesh, resolution: int) -> _Prepared:
    import trimesh
    import trimesh.remesh

    t0 = time.perf_counter()
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    shift = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    local = trimesh.Trimesh(vertices=vertices - shift, faces=faces, process=False)
    volume = float(local.volume)
    if volume < 0.0:  # inward winding: flip
        faces = faces[:, ::-1].copy()
        local = trimesh.Trimesh(vertices=vertices - shift, faces=faces, process=False)
        volume = -volume
    if not volume > 0.0:
        raise ValueError("mesh encloses no volume")
    centre_of_volume = np.asarray(local.center_mass, dtype=np.float64)
    moments, rotation = _principal_frame(np.asarray(local.moment_inertia, dtype=np.float64))
    body = (vertices - shift - centre_of_volume) @ rotation
    d_eq = _equivalent_diameter(volume)

    # drop degenerate faces for the distance / normal computations (kept for the volume)
    tri = body[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(cross, axis=1)
    good = area2 > 1e-14 * d_eq**2
    faces_ok = np.ascontiguousarray(faces[good])

    spacing = d_eq / resolution
    sub_v, sub_f = trimesh.remesh.subdivide_to_size(body, faces_ok, max_edge=spacing,
                                                    max_iter=20)
    sub_t = sub_v[sub_f]
    sub_cross = np.cross(sub_t[:, 1] - sub_t[:, 0], sub_t[:, 2] - sub_t[:, 0])
    sub_len = np.linalg.norm(sub_cross, axis=1)
    keep = sub_len > 1e-14 * d_eq**2
    samples = np.ascontiguousarray(sub_t[keep].mean(axis=1))
    inward = -sub_cross[keep] / sub_len[keep, None]

    centre, radius, separated = _medial_balls(samples, np.ascontiguousarray(inward))
    order = np.argsort(-radius, kind="stable").astype(np.int64)
    order = np.ascontiguousarray(order[separated[order]])
    return _Prepared(np.ascontiguousarray(body), faces_ok, samples, centre, radius, order,
                     volume, shift + centre_of_volume, rotation, moments, d_eq,
                     time.perf_counter() - t0)


def _medial_balls(samples, inward):
    """Largest sample-free ball tangent to the surface at each sample (the medial balls).

    A ball tangent at p (inward normal n) passes through the sample q when its radius is
    r(q) = |q - p|^2 / (2 n.(q - p)) (q on the inner side, n.(q - p) > 0), and contains q
    when it is larger; so the largest empty ball has radius min_q r(q), the limit of the
    shrinking-ball iteration of Ma et al. (2012) taken directly, searched in a k-d tree.
    """
    perm, lo, hi, start, end, left, right = _kdtree_build(samples, 12)
    r_cap = float(np.linalg.norm(samples.max(axis=0) - samples.min(axis=0)))
    radius = _medial_radii(samples, inward, perm, lo, hi, start, end, left, right, r_cap)
    centre = np.ascontiguousarray(samples + radius[:, None] * inward)
    separated = _well_separated(samples, centre, radius, perm, lo, hi, start, end, left,
                                right, _TOUCH_SHELL, math.cos(math.radians(_MIN_SEPARATION)))
    return centre, radius, separated


# --------------------------------------------------------------------------------------
# Public builders
# --------------------------------------------------------------------------------------
def _is_integer(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _check_parameters(distance, ratio, max_pebbles, resolution) -> tuple[float, float]:
    try:
        distance = float(distance)
    except (TypeError, ValueError):
        raise ValueError(f"distance must be a number in (0, 180) degrees, got {distance!r}") \
            from None
    if not 0.0 < distance < 180.0:
        raise ValueError(f"distance must be in (0, 180) degrees (exclusive), got {distance}")
    try:
        ratio = float(ratio)
    except (TypeError, ValueError):
        raise ValueError(f"ratio must be a number in (0, 1], got {ratio!r}") from None
    if not 0.0 < ratio <= 1.0:
        raise ValueError(f"ratio must be in (0, 1] (smallest / largest pebble radius), "
                         f"got {ratio}")
    if max_pebbles is not None and not (_is_integer(max_pebbles) and max_pebbles >= 1):
        raise ValueError(f"max_pebbles must be None or an integer >= 1, got {max_pebbles!r}")
    if not (_is_integer(resolution) and 8 <= resolution <= 1024):
        raise ValueError(f"resolution must be an integer in [8, 1024] (surface samples per "
                         f"equivalent diameter), got {resolution!r}")
    return distance, ratio


def _build(prep: _Prepared, distance: float, ratio: float, max_pebbles: int | None,
           source: str) -> ClumpTemplate:
    t0 = time.perf_counter()
    limit = prep.order.shape[0] if max_pebbles is None else int(max_pebbles)
    chosen, r = _select_pebbles(prep.centre, prep.radius, prep.order, prep.samples,
                                prep.vertices, prep.faces, math.cos(math.radians(distance)),
                                ratio, _COVER_FRACTION, limit)
    keep = r >= ratio * r.max() if r.size else np.zeros(0, dtype=bool)
    position = np.ascontiguousarray(prep.centre[chosen[keep]])
    radius = np.ascontiguousarray(r[keep])
    v_union = union_volume(position, radius) if radius.size else 0.0
    return ClumpTemplate(
        position=position,
        radius=radius,
        volume=prep.volume,
        principal_inertia_per_density=prep.principal_inertia.copy(),
        rotation=prep.rotation.copy(),
        centroid=prep.centroid.copy(),
        equivalent_diameter=prep.equivalent_diameter,
        union_volume=v_union,
        template_equivalent_diameter=_equivalent_diameter(v_union),
        distance=distance,
        ratio=ratio,
        source=source,
        build_seconds=prep.seconds + time.perf_counter() - t0,
    )


def _source_of(mesh) -> str:
    meta = getattr(mesh, "metadata", None) or {}
    name = meta.get("file_name") or meta.get("file_path") or ""
    return os.path.basename(str(name)) if name else ""


def bubble_pack(mesh: trimesh.Trimesh, distance: float = 100.0, ratio: float = 0.2,
                max_pebbles: int | None = None, resolution: int = 48,
                source: str | None = None) -> ClumpTemplate:
    """Clump template of a closed clast mesh by bubble packing (module docstring).

    mesh: watertight ``trimesh.Trimesh`` in metres (any position and orientation).
    distance: largest intersection angle between two pebbles, in (0, 180) [deg]; larger
    is smoother, with more pebbles.  ratio: smallest / largest pebble radius, in (0, 1].
    max_pebbles: stop after this many pebbles (None: no limit).  resolution: surface
    samples per equivalent diameter (the sample spacing is DS / resolution).
    source: a name kept in the template (default: the mesh's file name, if known).
    """
    distance, ratio = _check_parameters(distance, ratio, max_pebbles, resolution)
    _check_mesh(mesh)
    prep = _prepare(mesh, int(resolution))
    return _build(prep, distance, ratio, max_pebbles,
                  _source_of(mesh) if source is None else str(source))


def equal_volume_sphere(mesh: trimesh.Trimesh, source: str | None = None) -> ClumpTemplate:
    """The one-pebble template of a clast mesh: a sphere of the mesh's volume at its
    centre of volume, with a sphere's inertia (2/5 V r^2 per density about each axis), the
    coarsest clast resolution (N_p = 1, DT/DS = 1).  Its ``distance`` and ``ratio`` are
    0 and 1 (no pebbles to intersect); mesh frame and volume as :func:`bubble_pack`'s."""
    _check_mesh(mesh)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    shift = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    import trimesh as _trimesh

    local = _trimesh.Trimesh(vertices=vertices - shift, faces=np.asarray(mesh.faces), process=False)
    volume = abs(float(local.volume))
    if not volume > 0.0:
        raise ValueError("mesh encloses no volume")
    d_eq = _equivalent_diameter(volume)
    r = 0.5 * d_eq
    return ClumpTemplate(
        position=np.zeros((1, 3)), radius=np.array([r]), volume=volume,
        principal_inertia_per_density=np.full(3, 0.4 * volume * r * r), rotation=np.eye(3),
        centroid=shift + np.asarray(local.center_mass, dtype=np.float64),
        equivalent_diameter=d_eq, union_volume=volume, template_equivalent_diameter=d_eq,
        distance=0.0, ratio=1.0, source=_source_of(mesh) if source is None else str(source))


def filling_rate(templates) -> float:
    """Mean of DT_i / DS_i over the templates (paper Eq. 7, read as a mean) [-]."""
    templates = list(templates)
    if not templates:
        raise ValueError("filling_rate needs at least one template")
    return float(np.mean([t.filling_rate for t in templates]))


# --------------------------------------------------------------------------------------
# HDF5
# --------------------------------------------------------------------------------------
def save_template(template: ClumpTemplate, path) -> Path:
    """Write a template to an HDF5 file (``*.clump.h5`` by convention); returns the path.

    Datasets ``position`` (n, 3) [m], ``radius`` (n,) [m], ``principal_inertia_per_density``
    (3,) [m^5], ``rotation`` (3, 3) [-], ``centroid`` (3,) [m], each with a ``units``
    attribute.  File attributes: ``format`` = 'dem_core.clump_template', ``format_version``,
    ``source`` and the scalars ``volume`` [m^3], ``equivalent_diameter`` [m],
    ``union_volume`` [m^3], ``template_equivalent_diameter`` [m], ``distance`` [deg],
    ``ratio`` [-], ``build_seconds`` [s], each with a ``<name>_units`` attribute.
    """
    import h5py

    path = Path(path)
    from dem_core.io.results import stamp

    with h5py.File(path, "w") as f:
        stamp(f)
        f.attrs["format"] = _FORMAT
        f.attrs["format_version"] = _FORMAT_VERSION
        f.attrs["source"] = template.source
        for name, unit in _ARRAY_UNITS.items():
            ds = f.create_dataset(name, data=np.asarray(getattr(template, name),
                                                        dtype=np.float64))
            ds.attrs["units"] = unit
        for name, unit in _SCALAR_UNITS.items():
            f.attrs[name] = float(getattr(template, name))
            f.attrs[f"{name}_units"] = unit
    return path


def load_template(path) -> ClumpTemplate:
    """Read a template written by :func:`save_template`; ValueError if it is not one."""
    import h5py

    path = Path(path)
    made = "make one with: demrun clump MESH --distance 100 --ratio 0.2 --out DIR"
    if path.is_dir():
        raise ValueError(f"{path}: is a folder; give a clump template file (*.clump.h5; {made})")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        what = ("a mesh, not a clump template" if path.suffix.lower() in (".stl", ".ply", ".obj")
                else "not an HDF5 file, or cut short")
        raise ValueError(f"{path}: not a clump template file ({what}; h5py: "
                         f"{str(exc).split('(')[0].strip()}); {made}") from None
    try:
        return _read_template(f, path)
    except (KeyError, OSError, TypeError) as exc:  # a damaged or foreign HDF5 file
        raise ValueError(f"{path}: damaged clump template file ({type(exc).__name__}: {exc}); "
                         f"{made}") from None
    finally:
        f.close()


def _read_template(f, path: Path) -> ClumpTemplate:
    """The template in open HDF5 file ``f`` (checked: every array finite, radii and
    volumes positive)."""
    fmt = f.attrs.get("format")
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    if fmt != _FORMAT:
        raise ValueError(f"{path}: not a clump template file (format attribute is "
                         f"{fmt!r}, expected {_FORMAT!r})")
    version = int(f.attrs.get("format_version", -1))
    if version != _FORMAT_VERSION:
        raise ValueError(f"{path}: clump template format_version {version} is not "
                         f"supported (expected {_FORMAT_VERSION})")
    missing = [k for k in _ARRAY_UNITS if k not in f] + \
              [k for k in _SCALAR_UNITS if k not in f.attrs]
    if missing:
        raise ValueError(f"{path}: clump template file lacks {', '.join(missing)}")
    arrays = {k: np.asarray(f[k][()], dtype=np.float64) for k in _ARRAY_UNITS}
    scalars: dict[str, Any] = {k: float(f.attrs[k]) for k in _SCALAR_UNITS}
    source = f.attrs.get("source", "")
    if isinstance(source, bytes):
        source = source.decode()
    position = arrays["position"].reshape(-1, 3)
    radius = arrays["radius"].reshape(-1)
    if position.shape[0] != radius.shape[0]:
        raise ValueError(f"{path}: position has {position.shape[0]} rows but radius has "
                         f"{radius.shape[0]} entries")
    if radius.shape[0] == 0:
        raise ValueError(f"{path}: the template has no pebbles")
    for name, a in (*arrays.items(), *((k, np.array(v)) for k, v in scalars.items())):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{path}: {name} holds non-finite values: the file is damaged")
    if np.any(radius <= 0.0):
        raise ValueError(f"{path}: pebble radii must be > 0 [m]: the file is damaged")
    if arrays["principal_inertia_per_density"].shape != (3,) or \
            np.any(arrays["principal_inertia_per_density"] <= 0.0):
        raise ValueError(f"{path}: principal_inertia_per_density must be 3 values > 0 [m^5]")
    if arrays["rotation"].size != 9 or arrays["centroid"].size != 3:
        raise ValueError(f"{path}: rotation must be 3 x 3 and centroid 3 values")
    for name in ("volume", "equivalent_diameter"):
        if not scalars[name] > 0.0:
            raise ValueError(f"{path}: {name} must be > 0: the file is damaged")
    return ClumpTemplate(position=position, radius=radius,
                         principal_inertia_per_density=arrays["principal_inertia_per_density"],
                         rotation=arrays["rotation"].reshape(3, 3),
                         centroid=arrays["centroid"], source=str(source), **scalars)


# --------------------------------------------------------------------------------------
# The Fig. 7 study
# --------------------------------------------------------------------------------------
_SWEEP_COLUMNS = ("distance", "ratio", "n_pebbles", "filling_rate", "seconds")


def _warm_up() -> None:
    """Compile (or load from numba's cache) every kernel before anything is timed."""
    import trimesh

    bubble_pack(trimesh.creation.box(extents=(1.0, 0.8, 0.6)), 100.0, 0.5, resolution=8)


def sweep(meshes, distances=(80, 100, 120, 140, 160), ratios=(0.1, 0.2, 0.3, 0.4, 0.5),
          resolution: int = 48, max_pebbles: int | None = None) -> dict[str, np.ndarray]:
    """Mean pebble count N_p and filling rate R_f (Eq. 7) for each (distance, ratio).

    meshes: watertight ``trimesh.Trimesh`` objects in metres.  Returns a column table (a
    dict of equal-length arrays, one row per pair, distance-major): ``distance`` [deg],
    ``ratio`` [-], ``n_pebbles`` (mean N_p) [-], ``filling_rate`` (mean R_f) [-],
    ``seconds`` (mean wall time per template, the mesh preparation counted in full for
    each template, as if it were built alone) [s]; plus ``n_meshes``.  The preparation
    (mass properties, samples, medial balls) of each mesh is done once and shared.
    """
    meshes = list(meshes)
    if not meshes:
        raise ValueError("sweep needs at least one mesh")
    distances = [float(d) for d in distances]
    ratios = [float(r) for r in ratios]
    if not distances or not ratios:
        raise ValueError("sweep needs at least one distance and one ratio")
    for d in distances:
        for r in ratios:
            _check_parameters(d, r, max_pebbles, resolution)
    for mesh in meshes:
        _check_mesh(mesh)
    _warm_up()
    preps = [_prepare(mesh, int(resolution)) for mesh in meshes]
    rows = {k: [] for k in _SWEEP_COLUMNS}
    for d in distances:
        for r in ratios:
            built = [_build(p, d, r, max_pebbles, "") for p in preps]
            rows["distance"].append(d)
            rows["ratio"].append(r)
            rows["n_pebbles"].append(float(np.mean([t.n_pebbles for t in built])))
            rows["filling_rate"].append(filling_rate(built))
            rows["seconds"].append(float(np.mean([t.build_seconds for t in built])))
    table = {k: np.asarray(v, dtype=np.float64) for k, v in rows.items()}
    table["n_meshes"] = np.asarray(len(meshes))
    return table


def write_sweep_csv(table: dict, path) -> Path:
    """Write a :func:`sweep` table as CSV (header: distance_deg, ratio, n_pebbles,
    filling_rate, seconds_per_template)."""
    path = Path(path)
    header = "distance_deg,ratio,n_pebbles,filling_rate,seconds_per_template\n"
    with open(path, "w", encoding="utf-8") as f:
        f.write(header)
        for i in range(len(table["distance"])):
            f.write(f"{table['distance'][i]:g},{table['ratio'][i]:g},"
                    f"{table['n_pebbles'][i]:.6g},{table['filling_rate'][i]:.6g},"
                    f"{table['seconds'][i]:.6g}\n")
    return path


def plot_sweep(table: dict, path_png) -> Path:
    """Fig. 7-like chart: R_f against 'distance', one line per 'ratio', with N_p written at
    each point (left), and N_p against 'distance' on a log scale (right).  PNG through
    matplotlib's Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path_png = Path(path_png)
    distance = np.asarray(table["distance"], dtype=float)
    ratio = np.asarray(table["ratio"], dtype=float)
    r_f = np.asarray(table["filling_rate"], dtype=float)
    n_p = np.asarray(table["n_pebbles"], dtype=float)
    fig, (ax, ax_n) = plt.subplots(1, 2, figsize=(11.0, 4.6), dpi=120)
    for k, r in enumerate(np.unique(ratio)):
        sel = np.flatnonzero(ratio == r)
        sel = sel[np.argsort(distance[sel], kind="stable")]
        (line,) = ax.plot(distance[sel], r_f[sel], "o-", label=f"ratio {r:g}")
        ax_n.plot(distance[sel], n_p[sel], "o-", color=line.get_color(), label=f"ratio {r:g}")
        dy = 6 if k % 2 == 0 else -12  # alternate above / below to keep labels apart
        for i in sel:
            ax.annotate(f"{n_p[i]:.1f}", (distance[i], r_f[i]), textcoords="offset points",
                        xytext=(0, dy), ha="center", fontsize=7, color=line.get_color())
    n_meshes = int(np.asarray(table.get("n_meshes", 0)))
    ax.set_xlabel("distance [deg]")
    ax.set_ylabel("filling rate R_f = mean DT/DS [-]")
    ax.set_title(f"R_f (numbers: N_p), {n_meshes} mesh(es)")
    ax_n.set_xlabel("distance [deg]")
    ax_n.set_ylabel("mean pebble count N_p [-]")
    ax_n.set_yscale("log")
    ax_n.set_title("N_p")
    for a_ in (ax, ax_n):
        a_.grid(True, alpha=0.3)
        a_.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path_png)
    plt.close(fig)
    return path_png


class RestingFace(NamedTuple):
    """The face a clump rests on most stably (see :func:`resting_face`)."""

    normal: np.ndarray  #: (3,) outward unit normal of the face in the body frame
    height: float  #: distance from the centre of mass to the face plane [m]
    tipping_angle: float  #: slope at which the clump would tip over on that face [deg]
    n_support: int  #: pebbles within the tolerance of the face plane


def resting_face(template: ClumpTemplate, scale: float = 1.0,
                 points_per_pebble: int = 96) -> RestingFace:
    """The face a clump rests on most stably: a rigid body on a plane rests on a facet of
    its convex hull, so the hull of the pebbles (each sampled at ``points_per_pebble``
    surface points) is split into planar faces, and the face whose contact polygon holds
    the centre of mass farthest inside, relative to its height, wins: the largest tipping
    angle ``atan(b / h)`` (b: distance of the projected centre of mass to the polygon's
    nearest edge [m], h: its height above the plane [m]).  This is how the paper's sliding
    test picks clasts "that have flat surfaces" and lays them on them; on that face a
    clast slides before it tips while ``mu < tan(tipping_angle)``.  ``n_support`` counts
    the pebbles that touch the face."""
    from scipy.spatial import ConvexHull

    c = template.position * scale
    r = template.radius * scale
    k = np.arange(points_per_pebble) + 0.5
    z = 1.0 - 2.0 * k / points_per_pebble
    phi = math.pi * (1.0 + 5.0**0.5) * k
    unit = np.c_[np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z]
    pts = (c[:, None, :] + r[:, None, None] * unit[None]).reshape(-1, 3)
    owner = np.repeat(np.arange(len(r)), points_per_pebble)
    hull = ConvexHull(pts)
    eq = hull.equations  # n . x + d = 0, n outward: the plane lies at height -d
    size = float(np.ptp(pts, axis=0).max())
    best = RestingFace(np.array([0.0, 0.0, -1.0]), float(-eq[0, 3]), 0.0, 0)
    done = np.zeros(len(eq), dtype=bool)
    for f in range(len(eq)):
        if done[f]:
            continue
        n, h = eq[f, :3], -eq[f, 3]
        same = (eq[:, :3] @ n > math.cos(math.radians(0.5))) & (np.abs(-eq[:, 3] - h) < 1e-4 * size)
        done |= same
        on = np.unique(hull.simplices[same].ravel())
        if len(np.unique(owner[on])) < 3:
            continue  # a face on one or two pebbles is a tangent plane, not a rest
        u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        # the sampled points lie just inside the spheres: the contact points proper are
        # the supporting pebbles' points farthest along n, the height the exact support
        peb = np.unique(owner[on])
        p_exact = c[peb] + r[peb, None] * n
        h = float(np.max(c @ n + r))
        xy = np.c_[p_exact @ u, p_exact @ v]
        try:
            poly = ConvexHull(xy)
        except Exception:  # collinear contact points
            continue
        b_in = -poly.equations[:, 2].max()  # the origin's distance to the nearest edge
        if b_in <= 0:
            continue
        angle = math.degrees(math.atan2(b_in, h))
        if angle > best.tipping_angle:
            best = RestingFace(n.copy(), h, angle, int(len(peb)))
    return best._replace(height=float(np.max(c @ best.normal + r)))


def rotation_onto(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the shortest rotation taking unit vector a onto b."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    w = 1.0 + float(a @ b)
    if w < 1e-12:  # opposite: half turn about any axis normal to a
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        q = np.r_[0.0, axis / np.linalg.norm(axis)]
    else:
        q = np.r_[w, np.cross(a, b)]
    return q / np.linalg.norm(q)
