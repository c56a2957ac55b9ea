"""Bonded-particle membrane core (:mod:`dem_plugins.boundary.membrane_lattice`).

Analytic answers with stated bounds: lattice geometry and topology, the particle density,
the nodal pressure forces of Eq. 16-17 (closed surfaces, the open cylinder, the volume
gradient), the divergence volume of Eq. 18 with the inner-face correction (cylinder, thick
membrane, expansion, perturbation, bulged barrel), and the lattice's in-plane stiffness in
real simulations with the ``parallel_bond`` plugin (the paper's 75 x 22 mm tensile strip,
a cylinder pulled axially, a cylinder under external pressure).

Notation: ``a = pi / N`` (half the angle between ring neighbours), ``R`` the centre radius
R_c, ``e = t/2`` the offset of the inner face, ``s`` the nominal spacing.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from dem_core import DOF_ALL, SceneBuilder, Simulation
from dem_plugins.boundary import membrane_lattice as ml
from dem_plugins.contact.parallel_bond import ParallelBond

THICKNESS = 2.5e-3  # membrane thickness = particle diameter [m] (paper)
SPECIMEN = (0.15, 0.6)  # specimen radius and height [m] (paper, 300 x 600 mm)
PAPER_BONDS = dict(normal_stiffness=3.4e8, shear_stiffness=2.4e8)  # Table 1 [Pa/m]
RUBBER_DENSITY = 941.0  # [kg/m^3]


@pytest.fixture(scope="module")
def paper():
    return ml.lattice(*SPECIMEN, THICKNESS)


def half_angle(lat):
    return math.pi / lat.per_ring


def area_vectors(pos, tri):
    p = pos[tri]
    return 0.5 * np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])


def closed_volume(pos, tri):
    """(1/3) sum_t c_t . S_t over a closed outward-wound surface (divergence theorem with
    the field x)."""
    return float(np.einsum("ij,ij->", pos[tri].mean(axis=1), area_vectors(pos, tri)) / 3.0)


def rotated(pos, angle):
    c, s = math.cos(angle), math.sin(angle)
    out = pos.copy()
    out[:, 0], out[:, 1] = c * pos[:, 0] - s * pos[:, 1], s * pos[:, 0] + c * pos[:, 1]
    return out


def cylinder_volume_factor(a):
    """V_c / (pi R^2 h) of the undeformed lattice: every cross-section is a polygon whose
    vertices move linearly with z, so its area is quadratic between rings and Simpson's
    rule is exact: the N-gon of a ring (area N R^2 sin(2a)/2) and, half-way, the 2N-gon
    through the midpoints of the diagonal bonds (circumradius R cos(a/2))."""
    return (math.sin(2 * a) + 4 * math.cos(a / 2) ** 2 * math.sin(a)) / (6 * a)


# =============================================================================== geometry
@pytest.mark.parametrize("args, kwargs", [
    ((*SPECIMEN, THICKNESS), {}),
    ((0.02, 0.05, THICKNESS), dict(z0=0.1, center=(0.3, -0.2))),
])
def test_lattice_geometry_and_topology(args, kwargs):
    """Counts from the closing rules, 6 bonds per interior particle (4 on the end rows),
    bonds within 1 % of s (paper specimen: ring bonds 0.99992 s, diagonals 0.99979 s;
    the small cylinder, N = 74: 1.0021 s and 1.0023 s), sorted bonds, the triangles are
    exactly the bond mesh, consistently wound, with outward normals, their area equal to
    the exact polyhedral value and within a^2/6 of 2 pi R h (it is ~ -a^2/8), end rings at
    z0 and z0 + h, counter-clockwise."""
    radius_inner, height, t = args
    lat = ml.lattice(*args, **kwargs)
    z0 = kwargs.get("z0", 0.0)
    cx, cy = kwargs.get("center", (0.0, 0.0))
    s = 0.72 * t
    R = radius_inner + t / 2
    N = round(math.pi / math.asin(s / (2 * R)))
    half = 2 * R * math.sin(math.pi / (2 * N))
    M = round(height / math.sqrt(s * s - half * half))
    assert lat.radius == R and lat.particle_radius == t / 2
    assert lat.per_ring == N and lat.ring.max() == M
    assert lat.n_particles == N * (M + 1)
    assert len(lat.bonds) == N * (M + 1) + 2 * N * M
    assert len(lat.triangles) == 2 * N * M
    pos = lat.position
    # bonds: i < j, sorted by i, 6 per interior particle
    b = lat.bonds
    assert b.dtype == np.int32 and np.all(b[:, 0] < b[:, 1])
    assert np.all(np.diff(b[:, 0]) >= 0)
    assert len(np.unique(b[:, 0].astype(np.int64) * lat.n_particles + b[:, 1])) == len(b)
    degree = np.bincount(b.ravel(), minlength=lat.n_particles)
    end = (lat.ring == 0) | (lat.ring == M)
    assert np.all(degree[~end] == 6) and np.all(degree[end] == 4)
    length = np.linalg.norm(pos[b[:, 1]] - pos[b[:, 0]], axis=1)
    assert np.all(np.abs(length / s - 1) < 0.01)
    ring_bond = lat.ring[b[:, 0]] == lat.ring[b[:, 1]]
    np.testing.assert_allclose(length[ring_bond], lat.spacing_circumferential, rtol=1e-12)
    np.testing.assert_allclose(length[~ring_bond], lat.spacing_diagonal, rtol=1e-12)
    # the triangle edges are the bonds; each interior edge traversed once each way
    tri = lat.triangles
    edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    ekey = np.unique(edges[:, 0].astype(np.int64) * lat.n_particles + edges[:, 1])
    bkey = b[:, 0].astype(np.int64) * lat.n_particles + b[:, 1]
    np.testing.assert_array_equal(ekey, bkey)
    et = lat.edge_triangles
    boundary = ring_bond & end[b[:, 0]]
    assert np.all(et[~boundary] >= 0)
    assert np.all((et[boundary] >= 0).sum(axis=1) == 1)
    np.testing.assert_array_equal(lat.edge_plate[boundary], np.where(lat.ring[b[boundary, 0]] == 0, -1, 1))
    assert np.all(lat.edge_plate[~boundary] == 0)
    for slot, (p, q) in enumerate(((0, 1), (1, 0))):
        k = np.flatnonzero(et[:, slot] >= 0)
        tt = tri[et[k, slot]]
        ii, jj = b[k, p], b[k, q]
        traversed = ((tt[:, 0] == ii) & (tt[:, 1] == jj)) | ((tt[:, 1] == ii) & (tt[:, 2] == jj)) \
            | ((tt[:, 2] == ii) & (tt[:, 0] == jj))
        assert traversed.all()
    # outward normals
    S = area_vectors(pos, tri)
    c = pos[tri].mean(axis=1)
    radial = np.c_[c[:, 0] - cx, c[:, 1] - cy]
    radial /= np.linalg.norm(radial, axis=1)[:, None]
    cosine = np.einsum("ij,ij->i", S[:, :2], radial) / np.linalg.norm(S, axis=1)
    assert cosine.min() > math.cos(2 * half_angle(lat))
    # area
    a = half_angle(lat)
    dz = lat.spacing_axial
    area = np.linalg.norm(S, axis=1).sum()
    exact = 2 * math.pi * R * height * math.sin(a) / a * math.sqrt(1 + (R * (1 - math.cos(a)) / dz) ** 2)
    assert area == pytest.approx(exact, rel=1e-12)
    assert abs(area / (2 * math.pi * R * height) - 1) <= a * a / 6
    # end rings
    assert np.all(pos[lat.bottom, 2] == z0) and np.all(pos[lat.top, 2] == z0 + height)
    assert dz == pytest.approx(height / M, rel=1e-15)
    for ring in (lat.bottom, lat.top):
        ang = np.unwrap(np.arctan2(pos[ring, 1] - cy, pos[ring, 0] - cx))
        np.testing.assert_allclose(np.diff(ang), 2 * a, rtol=1e-9)
    np.testing.assert_allclose(np.hypot(pos[:, 0] - cx, pos[:, 1] - cy), R, rtol=1e-14)


def test_flat_lattice_patch():
    """The paper's tensile strip: exact equilateral spacing, 6 bonds inside, +z normals,
    end rows at x = 0 and x = (rows - 1) s sqrt(3)/2."""
    lat = ml.flat_lattice(75e-3, 22e-3, THICKNESS)
    s = 0.72 * THICKNESS
    N, K = lat.per_ring, lat.ring.max() + 1
    assert N == round(22e-3 / s) and K == round(75e-3 / (s * math.sqrt(3) / 2)) + 1
    pos = lat.position
    length = np.linalg.norm(pos[lat.bonds[:, 1]] - pos[lat.bonds[:, 0]], axis=1)
    np.testing.assert_allclose(length, s, rtol=1e-12)
    degree = np.bincount(lat.bonds.ravel(), minlength=lat.n_particles)
    y = pos[:, 1]
    inside = (lat.ring > 0) & (lat.ring < K - 1) & (y > y.min() + s) & (y < y.max() - s)
    assert np.all(degree[inside] == 6)
    S = area_vectors(pos, lat.triangles)
    assert np.all(S[:, 2] > 0) and np.allclose(S[:, :2], 0.0)
    assert len(lat.triangles) == 2 * (N - 1) * (K - 1)
    assert np.all(pos[lat.bottom, 0] == 0.0)
    assert pos[lat.top, 0] == pytest.approx(lat.height) and lat.developed_width == N * s


def test_bad_sizes_are_refused():
    with pytest.raises(ValueError, match="spacing_factor"):
        ml.lattice(0.15, 0.6, THICKNESS, spacing_factor=0.5)
    with pytest.raises(ValueError, match="particles per ring"):
        ml.lattice(1e-4, 0.01, THICKNESS)
    with pytest.raises(ValueError, match="thickness"):
        ml.flat_lattice(0.07, 0.02, 0.0)


# =============================================================================== density
def test_particle_density_gives_the_sheet_mass():
    """One particle per cell (sqrt 3/2) s^2 carries the rubber of that cell: rho_p = rho_r
    3 sqrt(3) s^2 / (pi d^2).  941 kg/m^3 at s = 0.72 d gives 806.8 kg/m^3, 0.27 % below
    the paper's 809 (module docstring): within 0.3 %."""
    d = THICKNESS
    s = 0.72 * d
    rho = ml.particle_density(RUBBER_DENSITY, s, d)
    assert rho * math.pi * d**3 / 6 == pytest.approx(RUBBER_DENSITY * d * math.sqrt(3) / 2 * s**2, rel=1e-14)
    assert rho == pytest.approx(RUBBER_DENSITY * 3 * math.sqrt(3) * s**2 / (math.pi * d**2), rel=1e-14)
    assert abs(rho / 809.0 - 1) < 3e-3
    # the mass per area of a big flat patch tends to the sheet's (edge rows: O(1/rows))
    lat = ml.flat_lattice(0.3, 0.3, d)
    N, K = lat.per_ring, lat.ring.max() + 1
    mass = lat.n_particles * rho * math.pi * d**3 / 6
    assert mass / (N * s * K * lat.spacing_axial) == pytest.approx(RUBBER_DENSITY * d, rel=1e-12)
    # a thinner sheet than the beads
    assert ml.particle_density(RUBBER_DENSITY, s, d, thickness=d / 2) == pytest.approx(rho / 2)


# =============================================================================== pressure
def test_pressure_forces_on_a_closed_surface_sum_to_zero():
    """Membrane closed by two fans: the nodal forces and their moments sum to zero (to
    round-off), undeformed and after a random perturbation of every node; the parallel
    gather gives the serial forces."""
    lat = ml.lattice(0.02, 0.05, THICKNESS, z0=0.01, center=(0.004, -0.002))
    rng = np.random.default_rng(5)
    sigma = 2.0e5
    for amplitude in (0.0, 0.1):
        pos = lat.position + rng.normal(0.0, amplitude * 0.72 * THICKNESS, lat.position.shape)
        pts, tri = ml.closed_surface(pos, lat)
        f = np.zeros_like(pts)
        ml.pressure_forces(pts, tri, sigma, f)
        scale = np.abs(f).sum()
        assert np.abs(f.sum(axis=0)).max() < 1e-13 * scale
        assert np.abs(np.cross(pts, f).sum(axis=0)).max() < 1e-13 * scale * np.abs(pts).max()
        # split among 3 threads (interior triangles race-free, the borders serial): the
        # same forces; only the borders (here 17 % of this small surface) are serial
        h = np.zeros_like(pts)
        start, interior, shared = ml.thread_split(tri, len(pts), 3)
        assert len(interior) + len(shared) == len(tri) and len(shared) < 0.2 * len(tri)
        ml.pressure_forces_threads(pts, tri, start, interior, shared, sigma, h)
        np.testing.assert_allclose(h, f, rtol=0, atol=1e-14 * np.abs(f).max())
    # every force points inward on the undeformed membrane (Eq. 16: into the specimen)
    f = np.zeros_like(lat.position)
    ml.pressure_forces(lat.position, lat.triangles, sigma, f)
    r = lat.position[:, :2] - (0.004, -0.002)
    assert np.all(np.einsum("ij,ij->i", f[:, :2], r) < 0)


def test_pressure_forces_are_minus_sigma_times_the_volume_gradient():
    """f_i = -sigma dV_c/dx_i for every node off the end rows (V_c is linear in each node's
    position, so central differences are exact to round-off), on a perturbed lattice."""
    lat = ml.lattice(0.02, 0.05, THICKNESS)
    rng = np.random.default_rng(8)
    pos = lat.position.copy()
    inner = lat.ring[:] % lat.ring.max() != 0
    pos[inner] += rng.normal(0.0, 1e-4, (inner.sum(), 3))
    sigma = 1.0e4
    f = np.zeros_like(pos)
    ml.pressure_forces(pos, lat.triangles, sigma, f)
    h = 1e-5
    for i in rng.choice(np.flatnonzero(inner), 12, replace=False):
        for c in range(3):
            p, m = pos.copy(), pos.copy()
            p[i, c] += h
            m[i, c] -= h
            dv = (ml.enclosed_volume(p, lat, 0.0, 0.05, offset=0.0)
                  - ml.enclosed_volume(m, lat, 0.0, 0.05, offset=0.0)) / (2 * h)
            assert -sigma * dv == pytest.approx(f[i, c], rel=1e-6, abs=1e-9 * np.abs(f).max())


def test_pressure_forces_on_the_open_membrane(paper):
    """Paper specimen, sigma = 100 kPa.  (1) The lateral forces sum to
    sigma (A_top - A_bottom) e_z: zero for equal end polygons, and for a top ring widened
    by 3 % exactly the shoelace difference (the plates carry the rest).  (2) The nodes with
    x > 0 (lattice turned by a quarter step so that no node lies on x = 0) carry
    sigma 2 R h along -x within 2 a^2: the polygon's projected width is short by at most
    a^2/2 and the ~2 triangles per ring gap that straddle x = 0 on each side, |n_x| <= a,
    share their force with the wrong side by at most 2/3 of it: 4 (h/dz) (sqrt 3/4) s^2 a
    (2/3) / (2 R h) = 4 a^2/3 (measured -0.58 a^2).  (3) The total radial force is
    2 sigma V_c / R exactly (sum f_i . x_i = -3 sigma V; to the round-off of summing 4e5
    terms in two orders, n eps ~ 1e-10), i.e. sigma 2 pi R h (1 - a^2/2)
    to O(a^4)."""
    lat = paper
    sigma = 1.0e5
    R, h = lat.radius, SPECIMEN[1]
    a = half_angle(lat)
    f = np.zeros_like(lat.position)
    ml.pressure_forces(lat.position, lat.triangles, sigma, f)
    assert np.abs(f.sum(axis=0)).max() < 1e-12 * np.abs(f).sum()

    def shoelace(p):
        return 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])

    wide = lat.position.copy()
    wide[lat.top, :2] *= 1.03
    g = np.zeros_like(wide)
    ml.pressure_forces(wide, lat.triangles, sigma, g)
    expected = sigma * (shoelace(wide[lat.top]) - shoelace(wide[lat.bottom]))
    assert g.sum(axis=0)[2] == pytest.approx(expected, rel=1e-9)
    assert np.abs(g.sum(axis=0)[:2]).max() < 1e-9 * abs(expected)

    turned = rotated(lat.position, a / 2)
    ft = np.zeros_like(turned)
    ml.pressure_forces(turned, lat.triangles, sigma, ft)
    assert np.abs(turned[:, 0]).min() > 0.1 * a * R
    half = -ft[turned[:, 0] > 0, 0].sum()
    assert abs(half / (sigma * 2 * R * h) - 1) <= 2 * a * a

    radial = -np.einsum("ij,ij->", f[:, :2], lat.position[:, :2]) / R
    vc = ml.enclosed_volume(lat.position, lat, 0.0, h, offset=0.0)
    assert radial == pytest.approx(2 * sigma * vc / R, rel=1e-10)  # round-off: 4e5 terms x eps
    assert abs(radial / (sigma * 2 * math.pi * R * h) - (1 - a * a / 2)) <= a**4


# =============================================================================== volume
def test_volume_of_the_undeformed_cylinder(paper):
    """Centre volume = the exact polyhedral value (Simpson) = pi R^2 h (1 - a^2/2), within
    0.1 %; inner volume within 0.1 % of pi r^2 h (r = the specimen radius); the shell
    e A - e^2 C within a^2/4 of pi h e (2R - e) (A is short by a^2/8, C = pi h (1 + a^2/6):
    together <= a^2 (R/4 + e/6)/(2R - e)); the inner area within a^2/4 of 2 pi r h; C is
    the cylinder's integrated mean curvature pi h within a^2/4."""
    lat = paper
    R, h = lat.radius, SPECIMEN[1]
    e = lat.particle_radius
    a = half_angle(lat)
    m = ml.surface_measures(lat.position, lat, 0.0, h)
    assert m.volume_centre == pytest.approx(math.pi * R**2 * h * cylinder_volume_factor(a), rel=1e-12)
    assert abs(m.volume_centre / (math.pi * R**2 * h) - 1) < 1e-3
    r = SPECIMEN[0]
    assert r == pytest.approx(R - e, rel=1e-15)
    assert abs(m.volume_inner / (math.pi * r**2 * h) - 1) < 1e-3
    assert abs((m.volume_centre - m.volume_inner) / (math.pi * h * e * (2 * R - e)) - 1) <= a * a / 4
    assert abs(m.area_inner / (2 * math.pi * r * h) - 1) <= a * a / 4
    assert abs(m.curvature / (math.pi * h) - 1) <= a * a / 4
    assert ml.enclosed_volume(lat.position, lat, 0.0, h) == m.volume_inner


def test_inner_face_correction_is_second_order():
    """A thick membrane (e/R = 0.2: the e^2 C term is 11 % of the shell) on a small
    cylinder: the shell still within a^2/4 of pi h e (2R - e)."""
    lat = ml.lattice(0.01, 0.03, 5e-3)
    R, h, e = lat.radius, 0.03, lat.particle_radius
    a = half_angle(lat)
    m = ml.surface_measures(lat.position, lat, 0.0, h)
    shell = math.pi * h * e * (2 * R - e)
    assert e * e * m.curvature / shell > 0.1
    assert abs((m.volume_centre - m.volume_inner) / shell - 1) <= a * a / 4


def test_volume_of_a_uniformly_expanded_lattice():
    """Scaling about a point of the base by lambda: V_c x lambda^3, A x lambda^2, C x lambda
    (to round-off); the inner volume within 0.1 % of pi (lambda R - e)^2 lambda h, and the
    shell within a^2/4 of its exact value."""
    lat = ml.lattice(0.05, 0.1, THICKNESS, z0=0.02, center=(0.01, 0.02))
    base = np.array([0.01, 0.02, 0.02])
    m0 = ml.surface_measures(lat.position, lat, 0.02, 0.12)
    a = half_angle(lat)
    for lam in (1.07, 0.9):
        pos = base + lam * (lat.position - base)
        m = ml.surface_measures(pos, lat, 0.02, 0.02 + lam * 0.1)
        assert m.volume_centre == pytest.approx(lam**3 * m0.volume_centre, rel=1e-12)
        assert m.area_centre == pytest.approx(lam**2 * m0.area_centre, rel=1e-12)
        assert m.curvature == pytest.approx(lam * m0.curvature, rel=1e-12)
        R, h, e = lam * lat.radius, lam * 0.1, lat.particle_radius
        assert abs(m.volume_inner / (math.pi * (R - e) ** 2 * h) - 1) < 1e-3
        assert abs((m.volume_centre - m.volume_inner) / (math.pi * h * e * (2 * R - e)) - 1) <= a * a / 4


def closed_with_plates(pos, lat, z_bottom, z_top):
    """Lateral triangles + vertical skirts from the end rings to the plates + the plate
    polygons (fans), all outward: an independent closed surface."""
    n = len(pos)
    b, t = lat.bottom, lat.top
    nb, nt = len(b), len(t)
    pb = pos[b].copy()
    pb[:, 2] = z_bottom
    pt = pos[t].copy()
    pt[:, 2] = z_top
    cb = np.r_[pb[:, :2].mean(axis=0), z_bottom]
    ct = np.r_[pt[:, :2].mean(axis=0), z_top]
    pts = np.vstack([pos, pb, pt, cb, ct])
    ib = n + np.arange(nb)  # projected bottom ring
    it = n + nb + np.arange(nt)
    c_b, c_t = n + nb + nt, n + nb + nt + 1
    b1, ib1 = np.roll(b, -1), np.roll(ib, -1)
    t1, it1 = np.roll(t, -1), np.roll(it, -1)
    tri = [lat.triangles,
           np.c_[b1, b, ib], np.c_[b1, ib, ib1],  # bottom skirt
           np.c_[t, t1, it1], np.c_[t, it1, it],  # top skirt
           np.c_[np.full(nb, c_b), ib1, ib],  # bottom plate (normal -z)
           np.c_[np.full(nt, c_t), it, it1]]  # top plate (normal +z)
    return pts, np.vstack(tri)


def curvature_reference(pos, lat):
    """NumPy transcription of C (module docstring)."""
    tri = lat.triangles
    S = area_vectors(pos, tri)
    n = S / np.linalg.norm(S, axis=1)[:, None]
    b = lat.bonds
    e = pos[b[:, 1]] - pos[b[:, 0]]
    le = np.linalg.norm(e, axis=1)
    t1, t2 = lat.edge_triangles[:, 0], lat.edge_triangles[:, 1]
    inner = (t1 >= 0) & (t2 >= 0)
    n1, n2 = n[t1[inner]], n[t2[inner]]
    theta = np.arctan2(np.einsum("ij,ij->i", np.cross(n1, n2), e[inner]) / le[inner],
                       np.einsum("ij,ij->i", n1, n2))
    c = np.sum(le[inner] * theta / 2)
    plate = lat.edge_plate != 0
    tf = np.where(t1[plate] >= 0, t1[plate], t2[plate])
    nz = n[tf, 2]
    p = lat.edge_plate[plate]
    phi = np.arccos(np.clip(-p * nz, -1, 1))
    return c + 0.5 * np.sum(le[plate] * (np.pi / 2 - phi))


def test_volume_of_a_perturbed_lattice():
    """Random perturbation (0.1 s inside, end rings moved in their plates, then also off
    them by up to 0.2 mm): the kernel's volume equals (1/3) oint x.n dA over an independent
    closed surface (lateral + skirts + plates) to 1e-12, is invariant under a translation,
    and its area and curvature terms match NumPy references to 1e-12."""
    lat = ml.lattice(0.03, 0.06, THICKNESS, z0=-0.01)
    rng = np.random.default_rng(21)
    s = 0.72 * THICKNESS
    zb, zt = -0.01, 0.05
    pos = lat.position + rng.normal(0.0, 0.1 * s, lat.position.shape)
    ends = np.r_[lat.bottom, lat.top]
    pos[lat.bottom, 2] = zb
    pos[lat.top, 2] = zt
    for off_plates in (False, True):
        if off_plates:
            pos[ends, 2] += rng.uniform(-2e-4, 2e-4, len(ends))
        m = ml.surface_measures(pos, lat, zb, zt)
        pts, tri = closed_with_plates(pos, lat, zb, zt)
        assert m.volume_centre == pytest.approx(closed_volume(pts, tri), rel=1e-12)
        if not off_plates:
            fan_pts, fan_tri = ml.closed_surface(pos, lat)
            assert m.volume_centre == pytest.approx(closed_volume(fan_pts, fan_tri), rel=1e-12)
        shift = np.array([0.3, -0.7, 0.2])
        moved = ml.surface_measures(pos + shift, lat, zb + shift[2], zt + shift[2])
        assert moved.volume_centre == pytest.approx(m.volume_centre, rel=1e-12)
        assert moved.curvature == pytest.approx(m.curvature, rel=1e-12)
        area = np.linalg.norm(area_vectors(pos, lat.triangles), axis=1).sum()
        assert m.area_centre == pytest.approx(area, rel=1e-12)
        assert m.curvature == pytest.approx(curvature_reference(pos, lat), rel=1e-12)


def test_an_end_row_face_lying_on_its_plate_moves_the_measures_by_its_fan_only():
    """A node of the ring next to the bottom end row pushed down onto the plate lays its
    end-row face flat (|n_z| -> 1, the interior angle phi to the plate -> 0): C changes by
    less than one plate edge's largest term (s/2 x pi/2), the inner area and volume by
    less than the node's six triangles can carry (their area, and that area times the
    ring spacing), where the mitred cot(phi) of the plate term grew without bound
    (C = -8.1 m for pi h = 0.37 m, seen in a triaxial shear)."""
    lat = ml.lattice(0.03, 0.06, THICKNESS)
    n = len(lat.bottom)
    zb, zt = 0.0, 0.06
    ref = ml.surface_measures(lat.position, lat, zb, zt)
    fan = np.linalg.norm(area_vectors(lat.position, lat.triangles), axis=1).max() * 6
    dz = lat.position[n, 2] - zb  # the ring spacing
    for lift in (1e-6, 1e-9, 0.0):  # the node just above the plate, then on it
        pos = lat.position.copy()
        pos[n, 2] = zb + lift
        m = ml.surface_measures(pos, lat, zb, zt)
        assert abs(m.curvature - ref.curvature) <= 0.5 * lat.spacing_circumferential * math.pi / 2
        assert abs(m.area_inner - ref.area_inner) <= fan
        assert abs(m.volume_inner - ref.volume_inner) <= fan * dz


def test_volume_of_a_bulged_membrane():
    """Barrel r(z) = R + b sin(pi z / h) (end slope 0.31: the plate-edge term is 1.5 % of
    the shell, the e^2 term 5 %): the centre volume within a^2 + (dz pi/h)^2 b/(4R) (the
    polygons' a^2/2 and the sag of the meridian chords) of pi int r^2 dz, and the shell
    V_c - V_in within a^2/2 of the exact one (the inner face = the meridian's offset curve,
    continued by its tangent to the plates; A and C are each within ~a^2/6 of their smooth
    values)."""
    ri, h, t, bulge = 0.02, 0.05, 5e-3, 0.005
    lat = ml.lattice(ri, h, t)
    R, e, a = lat.radius, lat.particle_radius, half_angle(lat)
    k = math.pi / h
    pos = lat.position.copy()
    pos[:, :2] *= (1 + bulge / R * np.sin(k * pos[:, 2]))[:, None]
    m = ml.surface_measures(pos, lat, 0.0, h)

    def r(z):
        return R + bulge * math.sin(k * z)

    def slope(z):
        return bulge * k * math.cos(k * z)

    def r_in(z):
        return r(z) - e / math.sqrt(1 + slope(z) ** 2)

    def z_in(z):
        return z + e * slope(z) / math.sqrt(1 + slope(z) ** 2)

    def dz_in(z):
        return 1 - e * bulge * k * k * math.sin(k * z) / (1 + slope(z) ** 2) ** 1.5

    vc = math.pi * quad(lambda z: r(z) ** 2, 0, h, epsrel=1e-13)[0]
    vin = math.pi * quad(lambda z: r_in(z) ** 2 * dz_in(z), 0, h, epsrel=1e-13)[0]
    for zs, z_plate in ((0.0, 0.0), (h, h)):  # tangent continuation to the plates
        z1, r1, s1 = z_in(zs), r_in(zs), slope(zs)
        lo, hi = sorted((z1, z_plate))
        vin += math.pi * quad(lambda z: (r1 + s1 * (z - z1)) ** 2, lo, hi)[0]
    dz = lat.spacing_axial
    assert abs(m.volume_centre / vc - 1) <= a * a + (dz * k) ** 2 * bulge / (4 * R)
    shell = vc - vin
    assert e * e * m.curvature / shell > 0.04
    assert abs((m.volume_centre - m.volume_inner) / shell - 1) <= a * a / 2


def test_measured_confining_pressure():
    """A uniform pressure p on the inner face (Eq. 17 forces on the mesh at radius R - e,
    pushing outward) is read back as p (1 - 3 a^2/8) to a^2 e/R + a^4: the vertex area
    vectors of a cylinder mesh sum to 2V/R, short of the area by 3a^2/8."""
    for args in ((*SPECIMEN, THICKNESS), (0.02, 0.05, THICKNESS)):
        lat = ml.lattice(*args)
        R, e, a = lat.radius, lat.particle_radius, half_angle(lat)
        m = ml.surface_measures(lat.position, lat, 0.0, args[1])
        inner = lat.position.copy()
        inner[:, :2] *= (R - e) / R
        p = 5.0e4
        f = np.zeros_like(inner)
        ml.pressure_forces(inner, lat.triangles, -p, f)
        got = ml.measured_confining_pressure(lat.position, lat.triangles, f, m.area_inner)
        assert abs(got / p - (1 - 3 * a * a / 8)) <= a * a * e / R + a**4


# =============================================================================== stiffness
def test_lattice_modulus_formulas():
    """Central springs: E_2D = 2 k_a / sqrt 3, nu = 1/3; the inverse round-trips; Table 1
    gives E = E_2D / t within 2 % of the paper's measured rubber modulus 1.06 MPa (its own
    calibration criterion), with nu = 5/63."""
    rb = THICKNESS / 2
    ka = 3.4e8 * math.pi * rb**2
    e2, nu = ml.lattice_modulus(3.4e8, 0.0, rb)
    assert e2 == pytest.approx(2 * ka / math.sqrt(3), rel=1e-15) and nu == pytest.approx(1 / 3, rel=1e-15)
    e2, nu = ml.lattice_modulus(3.4e8, 2.4e8, rb)
    assert ml.bond_stiffness(e2, nu, rb) == pytest.approx((3.4e8, 2.4e8), rel=1e-13)
    assert nu == pytest.approx((3.4 - 2.4) / (3 * 3.4 + 2.4), rel=1e-14)
    assert abs(ml.membrane_youngs_modulus(3.4e8, 2.4e8, rb, THICKNESS) / 1.06e6 - 1) < 0.02
    with pytest.raises(ValueError, match="1/3"):
        ml.bond_stiffness(e2, 0.48, rb)  # rubber's nu is out of reach


def membrane_sim(lat):
    b = SceneBuilder()
    b.add_spheres(lat.position, lat.particle_radius,
                  density=ml.particle_density(RUBBER_DENSITY, 0.72 * lat.thickness, lat.thickness))
    sim = Simulation(b.build(), threads=1, local_damping=0.7)
    sim.add_bonds(ParallelBond, PAPER_BONDS, lat.bonds)  # no other pairs touch: no contact model
    sim.prepare()
    return sim


def pull(sim, lat, axis, strain, ramp=3000, relax=3000):
    """Clamp the end rows (all degrees of freedom), move the top row along ``axis`` until
    ``strain``, hold it and relax (local damping 0.7) to equilibrium."""
    st = sim.state
    v = np.zeros(3)
    v[axis] = strain * lat.height / (ramp * sim.dt)
    st.set_fixed(lat.bottom, DOF_ALL, velocity=(0, 0, 0), angular_velocity=(0, 0, 0))
    st.set_fixed(lat.top, DOF_ALL, velocity=v, angular_velocity=(0, 0, 0))
    sim.step(ramp)
    st.set_fixed(lat.top, DOF_ALL, velocity=(0, 0, 0), angular_velocity=(0, 0, 0))
    sim.step(relax)
    assert sim.unbalanced_force_ratio < 1e-6


def cut_force(sim, lat, k, axis):
    """Force [N] the rows above ring/row k transmit through the cut below them, along
    ``axis``, per lower particle (bond history: force on j, j above), and the lower ids."""
    b = lat.bonds
    cross = (lat.ring[b[:, 0]] == k) & (lat.ring[b[:, 1]] == k + 1)
    per = np.zeros(lat.n_particles)
    np.add.at(per, b[cross, 0], -sim.interactions.bonds[0].hist[cross, axis])
    return per


def test_tensile_strip_modulus_and_poisson_ratio():
    """The paper's tensile test (75 x 22 mm, 2.5 mm particles, Table 1 bonds) pulled to
    1e-3 along its length: away from the free edges (2 spacings in) the stress from the
    bond forces through the middle cut over the strain of the central third gives E_2D
    within 1 % (finite strain O(1e-3); the clamps' perturbation, relative nu^2 in the
    stress and 1 in the lateral strain, decays like exp(-4.2 x/W) (Papkovich-Fadle,
    symmetric mode): ~1 % of it is left 25 mm from the clamps, where the central third
    starts; measured 3e-5), and nu from the lateral strain there within 3 % (finite
    strain O(eps/nu) = 1.3 %, the clamps ~1 %; measured 0.2 %).  The whole strip's force over
    (strain x N s) is low by 1/(2N): the half-shifted rows leave the width (N - 1/2) s;
    within 1 % of that."""
    lat = ml.flat_lattice(75e-3, 22e-3, THICKNESS)
    sim = membrane_sim(lat)
    strain = 1e-3
    pull(sim, lat, 0, strain)
    x0 = lat.position
    u = sim.state.position - x0
    s = lat.spacing_circumferential
    K = lat.ring.max() + 1
    y = x0[:, 1]
    band = (y >= y.min() + 2 * s - 1e-9) & (y <= y.max() - 2 * s + 1e-9)
    k1, k2 = K // 3, K - 1 - K // 3

    def mean_x(k):
        return u[(lat.ring == k) & band, 0].mean()

    eps_x = (mean_x(k2) - mean_x(k1)) / ((k2 - k1) * lat.spacing_axial)
    central = band & (lat.ring >= k1) & (lat.ring <= k2)
    eps_y = np.polyfit(y[central], u[central, 1], 1)[0]
    per = cut_force(sim, lat, K // 2, 0)
    lower = lat.ring == K // 2
    stress = per[lower & band].sum() / ((lower & band).sum() * s)
    e2, nu = ml.lattice_modulus(PAPER_BONDS["normal_stiffness"], PAPER_BONDS["shear_stiffness"],
                                lat.particle_radius)
    assert abs(stress / eps_x / e2 - 1) < 0.01
    assert abs(-eps_y / eps_x / nu - 1) < 0.03
    N = lat.per_ring
    eps_total = np.mean(u[lat.top, 0]) / lat.height
    assert eps_total == pytest.approx(strain, rel=1e-9)
    whole = per[lower].sum() / (eps_total * N * s)
    assert abs(whole / (e2 * (N - 0.5) / N) - 1) < 0.01


@pytest.fixture(scope="module")
def tube():
    """Cylinder R_c = 16.25 mm, h = 90 mm (N = 57, 59 rings) with the paper's bonds."""
    return ml.lattice(0.015, 0.09, THICKNESS)


def test_cylinder_pulled_axially(tube):
    """No free edges: axial tension 1e-3 with clamped end rings.  Axial stress through the
    middle cut over the axial strain of the central third gives E_2D within 1 %, the hoop
    contraction there nu within 3 % (same a-priori bounds as the strip; the clamps' bending
    boundary layer settles within ~20 mm, the central third starts 30 mm from them;
    measured 0.04 % and -0.2 %)."""
    lat = tube
    sim = membrane_sim(lat)
    pull(sim, lat, 2, 1e-3)
    pos = sim.state.position
    K = lat.ring.max() + 1
    k1, k2 = K // 3, K - 1 - K // 3

    def mean_z(k):
        return pos[lat.ring == k, 2].mean()

    eps_z = (mean_z(k2) - mean_z(k1)) / ((k2 - k1) * lat.spacing_axial) - 1
    central = (lat.ring >= k1) & (lat.ring <= k2)
    eps_t = np.hypot(pos[central, 0], pos[central, 1]).mean() / lat.radius - 1
    force = cut_force(sim, lat, K // 2, 2).sum()
    e2, nu = ml.lattice_modulus(PAPER_BONDS["normal_stiffness"], PAPER_BONDS["shear_stiffness"],
                                lat.particle_radius)
    assert abs(force / (eps_z * lat.developed_width) / e2 - 1) < 0.01
    assert abs(-eps_t / eps_z / nu - 1) < 0.03


def test_cylinder_under_external_pressure(tube):
    """sigma = 50 Pa applied as Eq. 17 nodal forces in a ``post_force`` hook (into
    ``force_buf[0]``), end rings clamped.  Mid-height the hoop force is -sigma R, the axial
    one nu times its length average (fixed ends), so eps_t = -sigma R (1 - nu^2)/E_2D,
    within 1 % (discrete load a^2 = 3e-3, boundary-layer share of the average x nu^2
    < 1e-4; far below ring buckling, ~3 D/R^3 ~ 600 Pa with the estimate D ~ 1.3 kn I;
    measured -0.06 %);
    the lateral forces sum to zero (equal end polygons)."""
    lat = tube
    sim = membrane_sim(lat)
    sigma = 50.0
    st = sim.state
    st.set_fixed(np.r_[lat.bottom, lat.top], DOF_ALL, velocity=(0, 0, 0), angular_velocity=(0, 0, 0))
    net = np.zeros(3)

    def pressure(s):
        buf = s.force_buf[0]
        before = buf.sum(axis=0)
        ml.pressure_forces(s.state.position, lat.triangles, sigma, buf)
        net[:] = buf.sum(axis=0) - before
        pressure.work += s.dt * ml.pressure_power(s.state.position, s.state.velocity, lat.triangles, sigma)

    pressure.work = 0.0  # a hook that reports its work to the energy account
    sim.add_hook("post_force", pressure)
    sim.add_energy_source(pressure)
    sim.account_energy()
    sim.step(6000)
    assert sim.unbalanced_force_ratio < 1e-6
    # the pressure's work went into the bonds and local damping, half each (Clapeyron: a
    # linear structure under a constant load stores half the load's work; measured: the
    # balance 3e-6 of the work)
    acct = sim.energy()
    assert acct["complete"] and acct["work_boundaries"] > 0.0
    assert abs(acct["balance"]) < 1e-4 * acct["scale"]
    assert acct["strain_bonds"] == pytest.approx(0.5 * acct["work_boundaries"], rel=0.01)
    assert np.abs(net).max() < 1e-9 * sigma * 2 * math.pi * lat.radius * lat.height
    K = lat.ring.max() + 1
    central = (lat.ring >= K // 3) & (lat.ring <= K - 1 - K // 3)
    pos = st.position
    eps_t = np.hypot(pos[central, 0], pos[central, 1]).mean() / lat.radius - 1
    e2, nu = ml.lattice_modulus(PAPER_BONDS["normal_stiffness"], PAPER_BONDS["shear_stiffness"],
                                lat.particle_radius)
    assert abs(eps_t / (-sigma * lat.radius * (1 - nu * nu) / e2) - 1) < 0.01
