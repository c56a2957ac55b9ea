"""Bonded-particle membrane (paper Sec. 3.3): lattice geometry, pressure, volume, stiffness.

The geometric and analytic core of the ``membrane`` boundary; the plugin that wires it
into a :class:`~dem_core.simulation.Simulation` (bond set, end rows attached to the plates,
pressure hook, servo) lives elsewhere.  SI units throughout.

Lattice (Fig. 9)
----------------
Equal particles of diameter ``d`` = membrane thickness ``t`` on an equilateral triangular
lattice of spacing ``s = spacing_factor d`` (0.72 in the paper), wrapped on the cylinder of
radius ``R_c = radius_inner + t/2`` so that the inner face of the membrane is the specimen
surface.  Rings of ``N`` particles lie at ``z_k = z0 + k h / M`` (``k = 0..M``: the first and
last ring are the end rows that are fixed to the plates); ring ``k`` is turned by
``(k mod 2) pi / N`` (alternate rings offset by half a spacing).  To close the lattice,
``N = round(pi / asin(s / 2 R_c))`` makes the ring bond (chord) ``2 R_c sin(pi/N)`` the
integer closest to ``s``, and ``M = round(h / dz*)`` with ``dz* = sqrt(s^2 - (2 R_c sin(pi/2N))^2)``
the ring spacing that makes the diagonal bonds (chord half a step around, one ring up)
as long as ``s``; the actual lengths are reported (``spacing_circumferential``,
``spacing_diagonal``, ring spacing ``spacing_axial``).  For the paper's specimen
(300 x 600 mm, t = 2.5 mm): N = 528, M = 385, bonds 0.99992 s (ring) and 0.99979 s
(diagonal).
Each particle is bonded to its 6 neighbours (end rows: 4); node ``k N + i`` is particle ``i``
of ring ``k``.  The ``2 N M`` triangles (the mesh of Fig. 10) are wound so that
``(b - a) x (c - a)`` points outward (away from the axis); every interior edge is
traversed once in each direction.  ``edge_triangles[k]`` names, for bond ``k = (i, j)``,
the triangle that traverses ``i -> j`` and the one that traverses ``j -> i`` (-1: none,
at the end rows).  The lateral area of the polyhedral surface is exactly
``2 pi R_c h (sin a / a) sqrt(1 + (R_c (1 - cos a) / dz)^2)`` with ``a = pi/N``
(relative deviation from ``2 pi R_c h`` about ``-(pi/N)^2 / 8``, 4e-6 for the paper).

Density (Sec. 3.3, Table 1)
---------------------------
The lattice has one particle per cell of area ``(sqrt 3 / 2) s^2``; a rubber sheet of
density ``rho_r`` and thickness ``t = d`` has mass ``rho_r t (sqrt 3/2) s^2`` per cell, so
equal mass per area needs ``rho_p pi d^3 / 6 = rho_r d (sqrt 3 / 2) s^2``::

    rho_p = rho_r 3 sqrt(3) s^2 / (pi d^2)

With ``rho_r = 941 kg/m^3`` and ``s = 0.72 d`` this gives 806.8 kg/m^3, 0.27 % below the
paper's 809 (which would need ``s = 0.7210 d``; the filled volume of the overlapping
spheres, 0.718 of the sphere volume, would give 676, the sheet-per-union-volume ratio 1123;
neither is what the paper did).  The paper does not give its formula; the 0.27 % is most
likely rounding or the adjusted spacing of its closed lattice, and is immaterial.

Confining pressure (Eq. 16-17)
------------------------------
Each current triangle ``(a, b, c)`` carries ``f = -sigma (b - a) x (c - a) / 2``
(pressure times area, along the inward normal: Eq. 16 with the paper's node order),
shared equally by its three nodes; a node's force is the sum over its (up to 6)
triangles, which is Eq. 17.  This nodal force is exactly ``-sigma dV/dx_i`` of the
polyhedral volume below (``dV/dx_a = sum_t (b - a) x (c - a) / 6`` over a closed fan), so
the load is conservative.  On a closed surface the forces sum to zero; the membrane is
open at the plates: its forces sum to ``-sigma sum_t S_t`` with ``S_t`` the area vectors,
and ``sum_t S_t = -(S_top + S_bottom)`` (the outward vector areas of the two end
polygons), i.e. ``sigma (A_top - A_bottom) e_z`` for end rings lying in horizontal
planes: zero when the two end polygons have equal area, as the fixed end rows do; what
is left is carried by the plates (the end caps), which the axial servo sees.  Tests close
the surface with :func:`closed_surface`.  :func:`pressure_forces` is serial;
:func:`pressure_forces_threads` scatters on several threads, each into nodes no other
thread touches, then the few triangles along the borders serially (what a scene on
several threads uses; a gather per node from a node->triangle index, tried before, was
independent of the thread count but 2x slower than the serial scatter on one thread).

Volume (Eq. 18) and the inner face
----------------------------------
The paper's Eq. 18 is the divergence theorem with the field ``(x, 0, 0)``; here the
symmetric ``(x, y, 0)/2`` (also divergence 1), so the horizontal plates carry no flux and
the volume needs no plate term::

    V_c = sum_t S_t,h . c_t,h / 2 + skirts

(``c_t`` the centroid; exact for flat triangles since ``x . n`` is constant on a plane).
If end-row nodes are off their plate (``delta_k`` = distance to the plate), the vertical
skirt between ring and plate adds ``sum_k (x_k y_k+1 - x_k+1 y_k)(delta_k + delta_k+1)/4``
(exact; zero for end rows on the plates).  This equals ``(1/3) oint x . n dA`` over the
lateral triangles, skirts and plate polygons (tested).  The specimen ends at the inner
face, ``e = t/2`` inside the centre surface.  The inner volume is the volume of the
mitred inward offset of the lateral faces by ``e``, bounded by the (unmoved) plates::

    V_in = V_c - e A + e^2 C,      A_in = A - 2 e C,
    C = sum_interior edges |l| theta/2 + (1/2) sum_end edges |l| (pi/2 - phi)

``theta`` is the signed angle between the normals of the two faces of an edge
(``> 0`` convex), ``phi`` the interior angle between a face of the end row and its plate
(``pi/2 - phi = asin(-p n_z)``, ``p = -1`` bottom, ``+1`` top).  Per edge the removed
slabs of two faces overlap (convex) or leave a gap (concave) of area ``e^2 tan(theta/2)``
for the mitred offset; at a plate the slab ends on the plate, not on the perpendicular
through the edge, which adds ``e^2 cot(phi)/2``.  ``C`` takes the angles in place of
their tangents (``theta/2`` for ``tan(theta/2)``, ``pi/2 - phi`` for ``cot(phi)``): the
two agree to third order (``tan x - x = x^3/3``: 0.1 % of an edge's term at the 6 deg
between neighbouring faces of a smooth lattice, 2.3 % at 30 deg), and the angles stay
bounded where the mitre is not: an end-row face that lies down on its plate (``phi -> 0``)
or a fold (``theta -> 180 deg``).  With the tangents, one end-row face flat on the loading
plate (``|n_z| = 1 - 2e-8``) made ``C = -8.1 m`` (against ``pi h = 0.37 m``) and the
measured area five times the membrane's for one record of a triaxial shear, and the
specimen volume, eps_v and q with it.  The formula is exact to second order in ``e`` for
a lattice without such faces (the neglected vertex terms are ``O(e^3 theta^2)``); ``C``
is the discrete integrated mean curvature (``pi h`` for a cylinder: ``pi (R - e)^2 h``
comes out exact to the polygonal error).

Lattice stiffness (in-plane)
----------------------------
A bond of length ``s`` and direction ``n`` has axial stiffness ``k_a = kn A_b`` and shear
stiffness ``k_s = kt A_b`` (``A_b = pi R_b^2``, Eq. 12-13).  Under a uniform in-plane
displacement gradient ``grad u = eps + W`` (``W`` rotation ``w``) with particle rotations
``omega`` the bond's relative displacement at its contact point is
``s (eps + W) n - s omega x n``: axial ``s n.eps.n``, transverse
``s (m.eps.n + w - omega)`` (``m = e_z x n``).  The torque of the shear forces on a particle
is ``k_s l s sum_6 (m.eps.n + w - omega)``; the six directions at 60 deg make
``sum_6 m.eps.n = 0``, so ``omega = w`` (no relative rotation, no bond moment), and each
particle is a centre of inversion, so the affine field is in equilibrium (Cauchy-Born is
exact for this Bravais lattice).  The shear springs *do* work: in a pure strain each bond
still shears by ``s m.eps.n``.  With ``a = tr eps/2``, ``b = (eps_xx - eps_yy)/2``,
``c = eps_xy`` the three bond directions per cell (area ``sqrt(3) s^2/2``) give
``sum_3 (n.eps.n)^2 = 3 a^2 + 3 (b^2 + c^2)/2``, ``sum_3 (m.eps.n)^2 = 3 (b^2 + c^2)/2``,
the energy per area ``[3 k_a a^2 + 3 (k_a + k_s)(b^2 + c^2)/2] / sqrt 3``, hence the 2-D
bulk and shear moduli ``K = sqrt(3) k_a / 2``, ``mu = sqrt(3) (k_a + k_s) / 4`` [N/m] and::

    E_2D = 4 K mu / (K + mu) = 2 sqrt(3) k_a (k_a + k_s) / (3 k_a + k_s)
    nu   = (K - mu) / (K + mu) = (k_a - k_s) / (3 k_a + k_s)

(``k_s = 0``: ``2 k_a / sqrt 3`` and 1/3, the central-spring result).  The spacing drops
out (a 2-D network of springs of stiffness [N/m] has a modulus [N/m] whatever its mesh).
The equivalent Young's modulus of the membrane is ``E_2D / t``.  Table 1 (kn = 3.4e8,
kt = 2.4e8 Pa/m, R_b = 1.25 mm) gives E_2D = 2661 N/m, E = 1.064 MPa (the paper measured
1.06 MPa on the rubber) and nu = 0.079: any ``kt >= 0`` keeps ``nu <= 1/3``, far from
rubber's 0.48, so a lattice can match the tensile modulus but not the lateral
contraction.  Bending of the sheet comes from the bond moments (Eq. 14-15) and is not
part of this in-plane result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from dem_core.config import jit, pjit

#: below this spacing (in diameters) second neighbours (sqrt(3) s apart) overlap
MIN_SPACING_FACTOR = 1.0 / math.sqrt(3.0)


@dataclass
class MembraneLattice:
    """A triangulated lattice of equal bonded particles (flat arrays; see module docstring).

    ``position`` (n, 3) [m]; ``ring`` (n,) ring (row) of each node; ``bonds`` (m, 2) int32,
    i < j, sorted by i then j; ``triangles`` (t, 3) int32, outward winding;
    ``edge_triangles`` (m, 2) int32: triangle traversing bond i -> j, j -> i (-1: none);
    ``edge_plate`` (m,) int8: -1 / +1 for bonds of the bottom / top end row (the plate's
    outward normal is ``edge_plate * e_z``), 0 otherwise; ``bottom`` / ``top`` the end rows in
    order of increasing angle (counter-clockwise seen from +z).  Spacings [m]: ring bond
    ``spacing_circumferential``, ring spacing ``spacing_axial``, diagonal bond
    ``spacing_diagonal``; ``particle_radius`` = t/2; ``radius`` = R_c (``inf`` for a flat
    patch); ``height`` [m] between end rows; ``developed_width`` [m] (2 pi R_c, or N s).
    """

    position: np.ndarray
    ring: np.ndarray
    bonds: np.ndarray
    triangles: np.ndarray
    edge_triangles: np.ndarray
    edge_plate: np.ndarray
    bottom: np.ndarray
    top: np.ndarray
    spacing_circumferential: float
    spacing_axial: float
    spacing_diagonal: float
    particle_radius: float
    radius: float
    height: float
    developed_width: float
    closed: bool

    @property
    def n_particles(self) -> int:
        return int(self.position.shape[0])

    @property
    def thickness(self) -> float:
        return 2.0 * self.particle_radius

    @property
    def per_ring(self) -> int:
        return int(self.bottom.shape[0])


# ---------------------------------------------------------------------------- topology
def _hex_topology(n_rings: int, per_ring: int, periodic: bool):
    """Bonds (sorted, i < j) and triangles of rows ``k = 0..n_rings-1`` of ``per_ring``
    nodes, node ``k N + i`` at lattice coordinate ``u = i + (k mod 2)/2`` along the row and
    ``v = k`` across; triangles wound counter-clockwise in (u, v)."""
    N, K = per_ring, n_rings
    i = np.arange(N)
    bonds, tris = [], []

    def node(k, idx):
        return k * N + (idx % N if periodic else idx)

    def ok(idx):
        return np.ones_like(idx, dtype=bool) if periodic else (idx >= 0) & (idx < N)

    for k in range(K):
        m = ok(i + 1)
        bonds.append(np.c_[node(k, i[m]), node(k, i[m] + 1)])
        if k + 1 == K:
            continue
        if k % 2 == 0:  # upper ring offset by +1/2: neighbours i - 1/2, i + 1/2
            for d in (0, -1):
                m = ok(i + d)
                bonds.append(np.c_[node(k, i[m]), node(k + 1, i[m] + d)])
            m = ok(i + 1)
            tris.append(np.c_[node(k, i[m]), node(k, i[m] + 1), node(k + 1, i[m])])
            tris.append(np.c_[node(k, i[m] + 1), node(k + 1, i[m] + 1), node(k + 1, i[m])])
        else:  # this ring at i + 1/2: upper neighbours i, i + 1
            for d in (0, 1):
                m = ok(i + d)
                bonds.append(np.c_[node(k, i[m]), node(k + 1, i[m] + d)])
            m = ok(i + 1)
            tris.append(np.c_[node(k, i[m]), node(k + 1, i[m] + 1), node(k + 1, i[m])])
            tris.append(np.c_[node(k, i[m]), node(k, i[m] + 1), node(k + 1, i[m] + 1)])
    b = np.sort(np.concatenate(bonds), axis=1)
    b = b[np.lexsort((b[:, 1], b[:, 0]))]
    return np.ascontiguousarray(b, dtype=np.int32), np.ascontiguousarray(
        np.concatenate(tris), dtype=np.int32)


def _edge_triangles(bonds: np.ndarray, triangles: np.ndarray, n: int) -> np.ndarray:
    """(m, 2): the triangle traversing bond (i, j) as i -> j, and as j -> i (-1: none)."""
    t = triangles.shape[0]
    a = triangles.astype(np.int64)
    key = np.concatenate([a[:, 0] * n + a[:, 1], a[:, 1] * n + a[:, 2], a[:, 2] * n + a[:, 0]])
    tid = np.tile(np.arange(t), 3)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    if np.any(ks[1:] == ks[:-1]):
        raise ValueError("triangles are not consistently wound (a directed edge repeats)")
    out = np.full((bonds.shape[0], 2), -1, dtype=np.int32)
    bi, bj = bonds[:, 0].astype(np.int64), bonds[:, 1].astype(np.int64)
    for slot, k in enumerate((bi * n + bj, bj * n + bi)):
        pos = np.minimum(np.searchsorted(ks, k), len(ks) - 1)
        found = ks[pos] == k
        out[found, slot] = tid[order[pos[found]]]
    return out


def _check_sizes(thickness: float, spacing_factor: float) -> None:
    if not thickness > 0.0:
        raise ValueError(f"thickness must be > 0 [m], got {thickness}")
    if not spacing_factor > MIN_SPACING_FACTOR:
        raise ValueError(f"spacing_factor must be > 1/sqrt(3) = {MIN_SPACING_FACTOR:.4f} "
                         f"(closer, second neighbours overlap), got {spacing_factor}")


def lattice(radius_inner: float, height: float, thickness: float,
            spacing_factor: float = 0.72, z0: float = 0.0,
            center=(0.0, 0.0)) -> MembraneLattice:
    """Cylindrical membrane around the specimen of radius ``radius_inner`` [m] and height
    ``height`` [m] (axis along z through ``center`` [m], from ``z0`` [m]), particles of
    diameter ``thickness`` [m] at ``spacing_factor`` diameters (see module docstring)."""
    _check_sizes(thickness, spacing_factor)
    if not radius_inner > 0.0 or not height > 0.0:
        raise ValueError(f"radius_inner and height must be > 0 [m], got {radius_inner}, {height}")
    d = float(thickness)
    s = spacing_factor * d
    R = float(radius_inner) + 0.5 * d
    N = int(round(math.pi / math.asin(min(1.0, s / (2.0 * R)))))
    if N < 6:
        raise ValueError(f"the membrane would have {N} particles per ring (at least 6 are "
                         f"needed): radius {radius_inner} m is too small for spacing {s} m")
    half = 2.0 * R * math.sin(0.5 * math.pi / N)
    M = max(1, int(round(height / math.sqrt(max(s * s - half * half, 0.25 * s * s)))))
    K = M + 1
    k = np.repeat(np.arange(K), N)
    i = np.tile(np.arange(N), K)
    theta = (i + 0.5 * (k % 2)) * (2.0 * math.pi / N)
    z = z0 + height * k / M
    z[k == M] = z0 + height
    pos = np.c_[center[0] + R * np.cos(theta), center[1] + R * np.sin(theta), z]
    bonds, tris = _hex_topology(K, N, periodic=True)
    et = _edge_triangles(bonds, tris, K * N)
    ring = k.astype(np.int32)
    plate = np.zeros(len(bonds), dtype=np.int8)
    plate[(ring[bonds[:, 0]] == 0) & (ring[bonds[:, 1]] == 0)] = -1
    plate[(ring[bonds[:, 0]] == M) & (ring[bonds[:, 1]] == M)] = 1
    dz = height / M
    return MembraneLattice(
        position=np.ascontiguousarray(pos), ring=ring, bonds=bonds, triangles=tris,
        edge_triangles=et, edge_plate=plate,
        bottom=np.arange(N, dtype=np.int32), top=np.arange(M * N, K * N, dtype=np.int32),
        spacing_circumferential=2.0 * R * math.sin(math.pi / N), spacing_axial=dz,
        spacing_diagonal=math.hypot(half, dz), particle_radius=0.5 * d, radius=R,
        height=float(height), developed_width=2.0 * math.pi * R, closed=True)


def flat_lattice(length: float, width: float, thickness: float, spacing_factor: float = 0.72,
                 origin=(0.0, 0.0, 0.0)) -> MembraneLattice:
    """Flat rectangular patch in the plane z = origin[2] (e.g. the paper's 75 x 22 mm
    tensile strip): exact equilateral spacing ``s``; rows run along y (``round(width/s)``
    particles, alternate rows shifted by s/2), stacked along x at ``s sqrt(3)/2`` from
    ``x = origin[0]`` (``round(length / dz) + 1`` rows: ``bottom`` / ``top`` are the first
    and last rows, the clamped ends of a test pulled along x).  Triangle normals +z."""
    _check_sizes(thickness, spacing_factor)
    d = float(thickness)
    s = spacing_factor * d
    dz = s * math.sqrt(3.0) / 2.0
    N = max(2, int(round(width / s)))
    M = max(1, int(round(length / dz)))
    K = M + 1
    k = np.repeat(np.arange(K), N)
    i = np.tile(np.arange(N), K)
    pos = np.c_[origin[0] + k * dz, origin[1] + (i + 0.5 * (k % 2)) * s,
                np.full(K * N, float(origin[2]))]
    bonds, tris = _hex_topology(K, N, periodic=False)
    tris = np.ascontiguousarray(tris[:, [0, 2, 1]])  # (u, v) = (y, x): flip to +z
    return MembraneLattice(
        position=np.ascontiguousarray(pos), ring=k.astype(np.int32), bonds=bonds,
        triangles=tris, edge_triangles=_edge_triangles(bonds, tris, K * N),
        edge_plate=np.zeros(len(bonds), dtype=np.int8),
        bottom=np.arange(N, dtype=np.int32), top=np.arange(M * N, K * N, dtype=np.int32),
        spacing_circumferential=s, spacing_axial=dz, spacing_diagonal=s,
        particle_radius=0.5 * d, radius=math.inf, height=M * dz, developed_width=N * s,
        closed=False)


def closed_surface(position: np.ndarray, membrane: MembraneLattice):
    """The lateral mesh closed by two fans from the end rings to their centroids (for
    tests): returns (positions (n + 2, 3), triangles (t + 2N, 3)), outward winding."""
    n = position.shape[0]
    cb = position[membrane.bottom].mean(axis=0)
    ct = position[membrane.top].mean(axis=0)
    pts = np.vstack([position, cb, ct])
    b, t = membrane.bottom, membrane.top
    cap_b = np.c_[np.full(len(b), n), np.roll(b, -1), b]  # seen from below: clockwise in xy
    cap_t = np.c_[np.full(len(t), n + 1), t, np.roll(t, -1)]
    tri = np.vstack([membrane.triangles, cap_b, cap_t]).astype(np.int32)
    return pts, np.ascontiguousarray(tri)


# ---------------------------------------------------------------------------- density
def particle_density(rubber_density: float, spacing: float, diameter: float,
                     thickness: float | None = None) -> float:
    """Particle density [kg/m^3] that gives the lattice the rubber sheet's mass per area:
    ``rho_r t (sqrt 3/2) s^2 / (pi d^3 / 6)``, i.e. ``rho_r 3 sqrt(3) s^2 / (pi d^2)``
    for ``t = d`` (default)."""
    t = diameter if thickness is None else thickness
    if not (rubber_density > 0 and spacing > 0 and diameter > 0 and t > 0):
        raise ValueError("rubber_density, spacing, diameter and thickness must be > 0")
    return rubber_density * t * (math.sqrt(3.0) / 2.0) * spacing**2 / (math.pi * diameter**3 / 6.0)


@jit(inline="always")
def _doubled_area(position, triangles, t):
    """(b - a) x (d - a) of triangle t = (a, b, d): twice its area vector [m^2]."""
    a = triangles[t, 0]
    b = triangles[t, 1]
    d = triangles[t, 2]
    ux = position[b, 0] - position[a, 0]
    uy = position[b, 1] - position[a, 1]
    uz = position[b, 2] - position[a, 2]
    vx = position[d, 0] - position[a, 0]
    vy = position[d, 1] - position[a, 1]
    vz = position[d, 2] - position[a, 2]
    return uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx


# ---------------------------------------------------------------------------- pressure
@jit(inline="always")
def _add_pressure(position, triangles, k, c, out_force):
    sx, sy, sz = _doubled_area(position, triangles, k)
    fx = c * sx
    fy = c * sy
    fz = c * sz
    for q in (triangles[k, 0], triangles[k, 1], triangles[k, 2]):
        out_force[q, 0] += fx
        out_force[q, 1] += fy
        out_force[q, 2] += fz


@jit
def pressure_forces(position, triangles, pressure, out_force):
    """Add the nodal forces of a pressure ``pressure`` [Pa] on the outward-wound triangles
    (Eq. 16-17: ``-pressure S_t / 3`` on each node of triangle t, ``S_t`` its area vector
    [m^2]) into ``out_force`` (n, 3) [N].  Serial."""
    c = -pressure / 6.0
    for t in range(triangles.shape[0]):
        _add_pressure(position, triangles, t, c, out_force)


@jit
def pressure_power(position, velocity, triangles, pressure):
    """Power [W] of the nodal forces of :func:`pressure_forces` at the nodes' velocities
    [m/s] (for the energy account)."""
    c = -pressure / 6.0
    p = 0.0
    for t in range(triangles.shape[0]):
        sx, sy, sz = _doubled_area(position, triangles, t)
        for q in (triangles[t, 0], triangles[t, 1], triangles[t, 2]):
            p += c * (sx * velocity[q, 0] + sy * velocity[q, 1] + sz * velocity[q, 2])
    return p


def thread_split(triangles: np.ndarray, n: int, threads: int) -> tuple[np.ndarray, np.ndarray,
                                                                       np.ndarray]:
    """Race-free split of the triangles for :func:`pressure_forces_threads`: the triangles
    are cut into ``threads`` contiguous chunks; a node touched by one chunk only belongs
    to it, and a triangle whose three nodes all belong to its chunk is *interior*.
    Returns (start (threads + 1,), interior (CSR by chunk), shared): on the ring-ordered
    lattice all but the triangles along the chunk borders (two rings' worth) are
    interior."""
    m = triangles.shape[0]
    cut = np.linspace(0, m, threads + 1).round().astype(np.int64)
    chunk = np.repeat(np.arange(threads), np.diff(cut))
    owner = np.full(n, -1, dtype=np.int64)
    shared_node = np.zeros(n, dtype=bool)
    for t in range(threads):
        nodes = np.unique(triangles[cut[t]:cut[t + 1]])
        shared_node[nodes[owner[nodes] >= 0]] = True
        owner[nodes] = t
    owner[shared_node] = -1
    inside = np.all(owner[triangles] == chunk[:, None], axis=1)
    interior = np.flatnonzero(inside)
    start = np.searchsorted(interior, cut).astype(np.int64)
    return start, interior.astype(np.int64), np.flatnonzero(~inside).astype(np.int64)


@pjit
def pressure_forces_threads(position, triangles, start, interior, shared, pressure, out_force):
    """Same forces as :func:`pressure_forces` on several threads, with the split of
    :func:`thread_split`: each thread scatters its interior triangles straight into
    ``out_force`` (no two threads share a node), then the shared triangles are added
    serially.  Deterministic for a given split."""
    c = -pressure / 6.0
    for t in numba.prange(start.shape[0] - 1):
        for q in range(start[t], start[t + 1]):
            _add_pressure(position, triangles, interior[q], c, out_force)
    for q in range(shared.shape[0]):
        _add_pressure(position, triangles, shared[q], c, out_force)


@jit
def vertex_normals(position, triangles, out):
    """Area-weighted outward unit normal of each node into ``out`` (n, 3) (zero for a
    node in no triangle)."""
    out[:] = 0.0
    for t in range(triangles.shape[0]):
        sx, sy, sz = _doubled_area(position, triangles, t)
        for q in (triangles[t, 0], triangles[t, 1], triangles[t, 2]):
            out[q, 0] += sx
            out[q, 1] += sy
            out[q, 2] += sz
    for i in range(out.shape[0]):
        m = math.sqrt(out[i, 0] ** 2 + out[i, 1] ** 2 + out[i, 2] ** 2)
        if m > 0.0:
            out[i, 0] /= m
            out[i, 1] /= m
            out[i, 2] /= m


# ---------------------------------------------------------------------------- volume
@jit(inline="always")
def _unit_normal(position, triangles, t):
    sx, sy, sz = _doubled_area(position, triangles, t)
    m = math.sqrt(sx * sx + sy * sy + sz * sz)
    return sx / m, sy / m, sz / m


@jit
def _skirt(position, ring, z_plate, sign, xr, yr):
    """Flux of (x, y, 0)/2 through the vertical skirt between a closed ring (counter-
    clockwise) and its plate: sum (x_k y_k+1 - x_k+1 y_k)(delta_k + delta_k+1) / 4."""
    v = 0.0
    n = ring.shape[0]
    for k in range(n):
        p = ring[k]
        q = ring[(k + 1) % n]
        cross = (position[p, 0] - xr) * (position[q, 1] - yr) - (position[q, 0] - xr) * (position[p, 1] - yr)
        dp = sign * (z_plate - position[p, 2])
        dq = sign * (z_plate - position[q, 2])
        v += 0.25 * cross * (dp + dq)
    return v


@jit
def surface_terms(position, triangles, bonds, edge_triangles, edge_plate, bottom, top,
                  z_bottom, z_top):
    """(V_c [m^3], A [m^2], C [m]) of a closed membrane between plates at ``z_bottom``,
    ``z_top`` (module docstring): centre volume, lateral area, curvature term."""
    xr = 0.0
    yr = 0.0
    for k in range(bottom.shape[0]):
        xr += position[bottom[k], 0]
        yr += position[bottom[k], 1]
    xr /= bottom.shape[0]
    yr /= bottom.shape[0]
    vol = 0.0
    area = 0.0
    for t in range(triangles.shape[0]):
        a = triangles[t, 0]
        b = triangles[t, 1]
        d = triangles[t, 2]
        sx, sy, sz = _doubled_area(position, triangles, t)
        sx *= 0.5
        sy *= 0.5
        sz *= 0.5
        cx = (position[a, 0] + position[b, 0] + position[d, 0]) / 3.0 - xr
        cy = (position[a, 1] + position[b, 1] + position[d, 1]) / 3.0 - yr
        vol += 0.5 * (sx * cx + sy * cy)
        area += math.sqrt(sx * sx + sy * sy + sz * sz)
    vol += _skirt(position, bottom, z_bottom, -1.0, xr, yr)
    vol += _skirt(position, top, z_top, 1.0, xr, yr)
    curv = 0.0
    for k in range(bonds.shape[0]):
        i = bonds[k, 0]
        j = bonds[k, 1]
        t1 = edge_triangles[k, 0]
        t2 = edge_triangles[k, 1]
        ex = position[j, 0] - position[i, 0]
        ey = position[j, 1] - position[i, 1]
        ez = position[j, 2] - position[i, 2]
        le = math.sqrt(ex * ex + ey * ey + ez * ez)
        if t1 >= 0 and t2 >= 0:
            n1x, n1y, n1z = _unit_normal(position, triangles, t1)
            n2x, n2y, n2z = _unit_normal(position, triangles, t2)
            # sin(theta) along the edge as t1 traverses it (i -> j); > 0 convex
            sn = ((n1y * n2z - n1z * n2y) * ex + (n1z * n2x - n1x * n2z) * ey
                  + (n1x * n2y - n1y * n2x) * ez) / le
            cs = n1x * n2x + n1y * n2y + n1z * n2z
            curv += le * math.atan2(sn, 1.0 + cs)  # theta / 2
        elif edge_plate[k] != 0:
            t = t1 if t1 >= 0 else t2
            nx, ny, nz = _unit_normal(position, triangles, t)
            curv += 0.5 * le * math.asin(min(max(-edge_plate[k] * nz, -1.0), 1.0))  # pi/2 - phi
    return vol, area, curv


@dataclass(frozen=True)
class SurfaceMeasures:
    """Centre-surface volume [m^3], lateral area [m^2] and curvature term C [m]; the
    inner face at ``offset`` e [m] inside: ``V_c - e A + e^2 C``, ``A - 2 e C``."""

    volume_centre: float
    area_centre: float
    curvature: float
    offset: float

    @property
    def volume_inner(self) -> float:
        e = self.offset
        return self.volume_centre - e * self.area_centre + e * e * self.curvature

    @property
    def area_inner(self) -> float:
        return self.area_centre - 2.0 * self.offset * self.curvature


def surface_measures(position: np.ndarray, membrane: MembraneLattice, z_bottom: float,
                     z_top: float, offset: float | None = None) -> SurfaceMeasures:
    """Volume and area of the specimen bounded by the membrane (current ``position``) and
    the plates at ``z_bottom``, ``z_top`` [m] (Eq. 18 and the inner-face correction of the
    module docstring); ``offset`` defaults to the particle radius (t/2)."""
    if not membrane.closed:
        raise ValueError("volume needs a closed (cylindrical) membrane")
    v, a, c = surface_terms(position, membrane.triangles, membrane.bonds,
                            membrane.edge_triangles, membrane.edge_plate, membrane.bottom,
                            membrane.top, float(z_bottom), float(z_top))
    e = membrane.particle_radius if offset is None else float(offset)
    return SurfaceMeasures(float(v), float(a), float(c), e)


def enclosed_volume(position: np.ndarray, membrane: MembraneLattice, z_bottom: float,
                    z_top: float, offset: float | None = None) -> float:
    """Specimen volume [m^3] inside the membrane's inner face (``offset`` = 0: inside the
    centre surface, the paper's Eq. 18) between the plates at ``z_bottom``, ``z_top``."""
    return surface_measures(position, membrane, z_bottom, z_top, offset).volume_inner


def measured_confining_pressure(position: np.ndarray, triangles: np.ndarray,
                                force: np.ndarray, inner_area: float) -> float:
    """Pressure [Pa] the specimen exerts on the membrane: ``sum_i f_i . N_i / A_in`` with
    ``force`` (n, 3) [N] the contact forces of the specimen on the membrane particles,
    ``N_i`` the area-weighted outward vertex normals of the current mesh and ``inner_area``
    [m^2] the current area of the inner face (:attr:`SurfaceMeasures.area_inner`).
    Positive in compression."""
    normals = np.empty_like(position)
    vertex_normals(position, triangles, normals)
    return float(np.einsum("ij,ij->", force, normals)) / inner_area


# ---------------------------------------------------------------------------- stiffness
def lattice_modulus(kn_bar: float, kt_bar: float, bond_radius: float) -> tuple[float, float]:
    """(E_2D [N/m], nu [-]) of the equilateral lattice of parallel bonds of normal and
    shear stiffness per area ``kn_bar``, ``kt_bar`` [Pa/m] and radius ``bond_radius`` [m]
    (module docstring; independent of the spacing)."""
    area = math.pi * bond_radius**2
    ka = kn_bar * area
    ks = kt_bar * area
    return (2.0 * math.sqrt(3.0) * ka * (ka + ks) / (3.0 * ka + ks),
            (ka - ks) / (3.0 * ka + ks))


def sheet_bonds(kn_bar: float, kt_bar: float, thickness: float,
                sheet_thickness: float | None) -> tuple[float, float]:
    """Bond stiffnesses per area [Pa/m] of a lattice of particles of diameter
    ``thickness`` [m] that stands for a rubber sheet of ``sheet_thickness`` [m] whose
    bonds, at that diameter, are ``kn_bar``, ``kt_bar``: scaled by (sheet_thickness /
    thickness)^2, so that the lattice's tension per strain, E_2D ~ kn_bar pi R_b^2 with
    R_b = thickness / 2 (:func:`lattice_modulus`), is the sheet's whatever the particles'
    size (None: the particles are the sheet, no scaling)."""
    if sheet_thickness is None:
        return kn_bar, kt_bar
    f = (sheet_thickness / thickness) ** 2
    return kn_bar * f, kt_bar * f


def membrane_youngs_modulus(kn_bar: float, kt_bar: float, bond_radius: float,
                            thickness: float) -> float:
    """Equivalent 3-D Young's modulus E = E_2D / t [Pa] of the membrane."""
    return lattice_modulus(kn_bar, kt_bar, bond_radius)[0] / thickness


def bond_stiffness(modulus_2d: float, poisson_ratio: float,
                   bond_radius: float) -> tuple[float, float]:
    """Inverse of :func:`lattice_modulus`: (kn_bar, kt_bar) [Pa/m] for a target
    E_2D [N/m] and nu; needs -1 < nu <= 1/3 (kt_bar >= 0)."""
    if not -1.0 < poisson_ratio <= 1.0 / 3.0:
        raise ValueError(f"a bond lattice reaches -1 < nu <= 1/3 only, got {poisson_ratio}")
    r = (1.0 - 3.0 * poisson_ratio) / (1.0 + poisson_ratio)  # k_s / k_a
    ka = modulus_2d * (3.0 + r) / (2.0 * math.sqrt(3.0) * (1.0 + r))
    area = math.pi * bond_radius**2
    return ka / area, r * ka / area
