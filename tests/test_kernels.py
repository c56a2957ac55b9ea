"""Each kernel against a naive NumPy reference on random configurations."""

from __future__ import annotations

import math
from collections import namedtuple

import numba
import numpy as np
import pytest
from scipy.spatial import cKDTree

from conftest import linear
from dem_core import SceneBuilder, Simulation
from dem_core.config import set_threads
from dem_core.kernels.integrate import even_chunks
from dem_core.kernels.pairs import ForceOutput, PairView, ParticleView, WallPairView, WallView
from dem_plugins.contact import linear_elastic as le


def _random_pack(rng, n_big, n_small, r_big, ratio, box):
    r_small = r_big / ratio
    pos = rng.uniform(0, box, (n_big + n_small, 3))
    rad = np.r_[np.full(n_big, r_big), np.full(n_small, r_small)]
    return pos, rad


def _brute_pairs(pos, rad, cut_extra, body=None):
    tree = cKDTree(pos)
    cand = tree.query_pairs(2 * rad.max() + cut_extra, output_type="ndarray")
    d = np.linalg.norm(pos[cand[:, 0]] - pos[cand[:, 1]], axis=1)
    keep = d < rad[cand[:, 0]] + rad[cand[:, 1]] + cut_extra
    if body is not None:
        keep &= body[cand[:, 0]] != body[cand[:, 1]]
    return {tuple(sorted(p)) for p in cand[keep]}


@pytest.mark.parametrize("ratio", [1.0, 3.0, 20.0])
@pytest.mark.parametrize("threads", [1, 2])
def test_neighbour_list_matches_brute_force(ratio, threads):
    rng = np.random.default_rng(int(ratio * 10) + threads)
    pos, rad = _random_pack(rng, 300, 3000 if ratio > 1 else 0, 0.01, ratio, 0.25)
    b = SceneBuilder()
    b.add_spheres(pos, rad, density=1000.0)
    sim = Simulation(b.build(), dt=1e-6, threads=threads, skin=0.002)
    sim.add_contact_model("linear_elastic", linear(1e3))
    sim.prepare()
    i, j, _ = sim.particle_pairs()
    ours = {tuple(sorted(p)) for p in zip(i.tolist(), j.tolist())}
    assert len(ours) == len(i)  # no duplicates
    assert ours == _brute_pairs(pos, rad, sim.skin)
    # rows are sorted by (owner, partner)
    key = i.astype(np.int64) * len(rad) + j
    assert np.all(np.diff(key) > 0)


def test_history_survives_rebuild_and_pairs_within_a_body_are_excluded():
    b = SceneBuilder()
    # a two-pebble clump and a free sphere touching it
    b.add_bodies([[0, 0, 0]], [[1, 0, 0, 0]], [[-0.006, 0, 0], [0.006, 0, 0]], [0.01, 0.01],
                 mass=1.0, principal_inertia=[1e-4, 2e-4, 2e-4])
    b.add_spheres([[0.0, 0.018, 0]], 0.01, density=1000.0)
    sim = Simulation(b.build(), dt=1e-6, skin=0.001)
    sim.add_contact_model("linear_elastic", linear(1e3))
    sim.prepare()
    i, j, h = sim.particle_pairs()
    assert {(int(a), int(c)) for a, c in zip(i, j)} == {(0, 2), (1, 2)}  # never (0, 1)
    h[:, :] = np.arange(h.size).reshape(h.shape) + 1.0
    before = {(int(a), int(c)): h[k].copy() for k, (a, c) in enumerate(zip(i, j))}
    sim.rebuild_neighbours()
    i2, j2, h2 = sim.particle_pairs()
    for k, (a, c) in enumerate(zip(i2, j2)):
        np.testing.assert_array_equal(h2[k], before[(int(a), int(c))])


def _naive_linear(pos, vel, omg, rad, inv_m, row, pairs, hist, dt):
    """Straightforward NumPy version of the linear_elastic law (reference).

    hist rows: spring (3), k_n, k_t, c_n; k_n = 0 means the contact is born now and takes
    its parameters from the table row."""
    n = len(rad)
    F = np.zeros((n, 3))
    T = np.zeros((n, 3))
    H = hist.copy()
    mode, a, bb, mu, two_zeta, no_tension = row[:6]  # (row[6]: a time-step rule)
    for k, (i, j) in enumerate(pairs):
        d = pos[j] - pos[i]
        dist = np.linalg.norm(d)
        ov = rad[i] + rad[j] - dist
        if ov <= 0:
            H[k] = 0
            continue
        nrm = d / dist
        if H[k, 3] == 0.0:
            if mode == 1.0:
                kn, ks = a, bb
            else:
                kn = math.pi * a * min(rad[i], rad[j]) ** 2 / (rad[i] + rad[j])
                ks = kn / bb
            meff = 1.0 / (inv_m[i] + inv_m[j])
            H[k, 3:] = kn, ks, two_zeta * math.sqrt(kn * meff)
        kn, ks, cn = H[k, 3:]
        li, lj = rad[i] - ov / 2, rad[j] - ov / 2
        vrel = (vel[j] + np.cross(omg[j], -lj * nrm)) - (vel[i] + np.cross(omg[i], li * nrm))
        vn = vrel @ nrm
        fn = kn * ov - cn * vn
        if no_tension and fn < 0.0:
            fn = 0.0
        vt = vrel - vn * nrm
        h = H[k, :3]
        if h @ h > 0:
            proj = h - (h @ nrm) * nrm
            h = proj * np.linalg.norm(h) / np.linalg.norm(proj)
        h = h + vt * dt
        ft = ks * h
        fmax = mu * max(fn, 0.0)
        if np.linalg.norm(ft) > fmax:
            ft = ft * fmax / np.linalg.norm(ft)
            h = ft / ks
        H[k, :3] = h
        f = -fn * nrm + ft
        F[i] += f
        F[j] -= f
        T[i] += np.cross(li * nrm, f)
        T[j] += np.cross(-lj * nrm, -f)
    return F, T, H


def _random_contacts(rng, n=60):
    pos = rng.uniform(0, 0.05, (n, 3))
    rad = rng.uniform(0.004, 0.012, n)
    touching = sorted(_brute_pairs(pos, rad, 0.0))
    near = sorted(_brute_pairs(pos, rad, 0.004) - set(touching))[:20]  # in the list, apart
    pairs = np.array(touching + near, dtype=np.int32).reshape(-1, 2)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    pairs = pairs[order]
    vel = rng.normal(0, 0.1, (n, 3))
    omg = rng.normal(0, 5.0, (n, 3))
    inv_m = rng.uniform(1.0, 50.0, n)
    inv_m[0] = 0.0  # one fixed body
    # springs lie in the tangent plane of the previous step: tilt them by ~1e-3 rad
    nrm = pos[pairs[:, 1]] - pos[pairs[:, 0]]
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    hist = np.zeros((len(pairs), 6))
    spring = rng.normal(0, 1e-4, (len(pairs), 3))
    spring -= (spring * nrm).sum(1)[:, None] * nrm
    spring += 1e-3 * np.linalg.norm(spring, axis=1)[:, None] * nrm
    hist[:, :3] = spring
    # half the contacts exist already, with cached parameters deliberately off the table
    # value (the kernel must use the cached ones); the others are born now
    old = rng.random(len(pairs)) < 0.5
    hist[old, 3:] = [[2e4, 7e3, 0.5]] * int(old.sum())
    hist[~old, :3] = 0.0
    return pos, rad, pairs, vel, omg, inv_m, hist


@pytest.mark.parametrize("by_modulus,dashpot", [(False, "no_tension"), (True, "no_tension"),
                                               (False, "full")])
@pytest.mark.parametrize("threads", [1, 2])
def test_linear_pair_kernel_matches_reference(by_modulus, dashpot, threads):
    rng = np.random.default_rng(7 + threads)
    pos, rad, pairs, vel, omg, inv_m, hist = _random_contacts(rng)
    if by_modulus:
        p = le.Params(effective_modulus=2e7, stiffness_ratio=1.167, friction_coefficient=0.4,
                      restitution_coefficient=0.5, dashpot=dashpot)
    else:
        p = le.Params(normal_stiffness=1e4, shear_stiffness=6e3, friction_coefficient=0.4,
                      restitution_coefficient=0.5, dashpot=dashpot)
    vel *= 300.0  # fast enough that some dashpots would pull (the two modes differ)
    row = le.pack(p)
    table = row[None, None, :].copy()
    model_of = np.zeros((1, 1), dtype=np.int32)
    T = threads
    out = ForceOutput(np.zeros((T, len(rad), 3)), np.zeros((T, len(rad), 3)), np.zeros((T, 1, 3)),
                      np.zeros((T, 1, 2)), np.zeros((T, 4)))
    set_threads(T)
    H = hist.copy()
    view = PairView(np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1]), H,
                    even_chunks(len(pairs), T))
    parts = ParticleView(pos, vel, omg, rad, np.zeros(len(rad), np.int32), inv_m)
    le.pair_kernel(view, parts, table, model_of, 0, 1e-4, out)
    F, Tq, Href = _naive_linear(pos, vel, omg, rad, inv_m, row, pairs, hist, 1e-4)
    other = row.copy()
    other[le.C_NO_TENSION] = 1.0 - other[le.C_NO_TENSION]
    assert not np.allclose(_naive_linear(pos, vel, omg, rad, inv_m, other, pairs, hist, 1e-4)[0], F)
    np.testing.assert_allclose(out.force.sum(0), F, rtol=1e-9, atol=1e-12 * abs(F).max())
    np.testing.assert_allclose(out.torque.sum(0), Tq, rtol=1e-9, atol=1e-12 * abs(Tq).max())
    np.testing.assert_allclose(H, Href, rtol=1e-9, atol=1e-15)
    n_touch = int(np.sum(np.linalg.norm(pos[pairs[:, 1]] - pos[pairs[:, 0]], axis=1)
                         < rad[pairs[:, 0]] + rad[pairs[:, 1]]))
    assert out.stats[:, 1].sum() == n_touch < len(pairs)
    assert np.all(H[Href[:, 3] == 0] == 0.0)  # pairs apart forget their history


@pytest.mark.parametrize("kind", ["plane", "disk", "cylinder"])
def test_wall_kernel_matches_reference(kind):
    rng = np.random.default_rng(3)
    n = 200
    if kind == "cylinder":
        ang = rng.uniform(0, 2 * np.pi, n)
        rr = rng.uniform(0.085, 0.1, n)
        pos = np.c_[rr * np.cos(ang), rr * np.sin(ang), rng.uniform(-0.1, 0.1, n)]
        point, axis, wrad, ext = np.zeros(3), np.array([0, 0, 1.0]), 0.1, 0.08
    else:
        pos = np.c_[rng.uniform(-0.12, 0.12, (n, 2)), rng.uniform(-0.012, 0.012, n)]
        point, axis = np.zeros(3), np.array([0.0, 0.0, 1.0])
        wrad, ext = 0.0, (0.1 if kind == "disk" else math.inf)
    rad = np.full(n, 0.01)
    vel = rng.normal(0, 0.1, (n, 3))
    omg = rng.normal(0, 3, (n, 3))
    inv_m = np.full(n, 10.0)
    kn, ks, mu = 1e4, 5e3, 0.3
    wvel = np.array([0.01, -0.02, 0.03])
    rate = 0.05 if kind == "cylinder" else 0.0
    # reference gap and normal
    d = pos - point
    dn = d @ axis
    if kind == "plane":
        gap = dn - rad
        nrm = np.tile(-axis, (n, 1))
    elif kind == "disk":
        u = d - dn[:, None] * axis
        un = np.linalg.norm(u, axis=1)
        u = u * np.minimum(1.0, ext / un)[:, None]
        v = d - u
        dist = np.linalg.norm(v, axis=1)
        gap = dist - rad
        nrm = -v / dist[:, None]
    else:
        rv = d - dn[:, None] * axis
        rho = np.linalg.norm(rv, axis=1)
        gap = np.where(np.abs(dn) <= ext, wrad - rho - rad, np.inf)
        nrm = rv / rho[:, None]
    touching = np.flatnonzero(gap < 0)
    assert len(touching) > 10
    F = np.zeros((n, 3))
    Tq = np.zeros((n, 3))
    Fw = np.zeros(3)
    hist = np.zeros((n, 6))
    spring = rng.normal(0, 1e-4, (n, 3))
    spring -= (spring * nrm).sum(1)[:, None] * nrm  # tangent plane, tilted by ~1e-3 rad
    spring += 1e-3 * np.linalg.norm(spring, axis=1)[:, None] * nrm
    hist[:, :3] = spring
    hist[:, 3:5] = kn, ks  # existing contacts: cached parameters (no dashpot)
    Hn = np.zeros_like(hist)
    for p in touching:
        ov = -gap[p]
        nv = nrm[p]
        li = rad[p] - ov / 2
        surf = wvel + rate * nv
        vrel = surf - (vel[p] + np.cross(omg[p], li * nv))
        vn = vrel @ nv
        fn = kn * ov
        h = hist[p, :3]
        proj = h - (h @ nv) * nv
        h = proj * np.linalg.norm(h) / np.linalg.norm(proj) + (vrel - vn * nv) * 1e-4
        ft = ks * h
        if np.linalg.norm(ft) > mu * fn:
            ft *= mu * fn / np.linalg.norm(ft)
            h = ft / ks
        Hn[p, :3] = h
        Hn[p, 3:5] = kn, ks
        f = -fn * nv + ft
        F[p] += f
        Tq[p] += np.cross(li * nv, f)
        Fw -= f
    row = le.pack(le.Params(normal_stiffness=kn, shear_stiffness=ks, friction_coefficient=mu))
    kinds = {"plane": 0, "disk": 1, "cylinder": 2}
    walls = WallView(np.array([kinds[kind]], np.int32), point[None, :], axis[None, :],
                     np.array([wrad]), np.array([ext]), wvel[None, :], np.array([rate]),
                     np.zeros(1, np.int32))
    out = ForceOutput(np.zeros((1, n, 3)), np.zeros((1, n, 3)), np.zeros((1, 1, 3)),
                      np.zeros((1, 1, 2)), np.zeros((1, 4)))
    set_threads(1)
    allp = np.arange(n, dtype=np.int32)
    H = hist.copy()
    view = WallPairView(np.zeros(n, np.int32), allp, H, even_chunks(n, 1))
    parts = ParticleView(pos, vel, omg, rad, np.zeros(n, np.int32), inv_m)
    le.wall_kernel(view, parts, walls, row[None, None, :].copy(), np.zeros((1, 1), np.int32), 0,
                   1e-4, out)
    np.testing.assert_allclose(out.force[0], F, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(out.torque[0], Tq, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(out.wall_force[0, 0], Fw, rtol=1e-9)
    np.testing.assert_allclose(H[touching], Hn[touching], rtol=1e-9, atol=1e-15)
    assert np.all(H[gap >= 0] == 0.0)
    assert out.wall_stiffness[0, 0, 0] == pytest.approx(kn * len(touching))


def _naive_step(st, F, Tq, dt, g, alpha):
    """Reference leapfrog for isotropic free bodies with local damping."""
    m = st.body_mass[:, None]
    Fn = F + m * g
    v = st.body_velocity.copy()
    w = st.body_angular_velocity.copy()
    Fd = Fn - alpha * np.abs(Fn) * np.sign(v)
    Td = Tq - alpha * np.abs(Tq) * np.sign(w)
    v = v + dt * Fd / m
    x = st.body_position + dt * v
    L = st.body_angular_momentum + dt * Td
    return x, v, L / st.body_inertia, Fn


@pytest.mark.parametrize("threads", [1, 2])
def test_sphere_integrator_matches_reference(threads):
    rng = np.random.default_rng(11)
    n = 500
    b = SceneBuilder()
    b.add_spheres(rng.uniform(0, 1, (n, 3)), rng.uniform(0.01, 0.02, n), density=2000.0,
                  velocity=rng.normal(0, 0.1, (n, 3)), angular_velocity=rng.normal(0, 1, (n, 3)))
    st = b.build()
    sim = Simulation(st, dt=1e-4, gravity=(0, 0, -9.81), local_damping=0.3, threads=threads,
                     record_body_forces=True)
    sim.add_contact_model("linear_elastic", linear(1.0))
    sim.prepare()
    F = rng.normal(0, 1, (n, 3))
    Tq = rng.normal(0, 1e-3, (n, 3))
    x, v, w, Fn = _naive_step(st, F, Tq, sim.dt, sim.gravity, 0.3)
    # integrate only (no contacts: spheres are far apart); the forces arrive the way a
    # boundary plugin applies them, through a post_force hook into buffer 0
    sim.interactions.bindings.clear()

    def apply(s):
        s.force_buf[0] += F
        s.torque_buf[0] += Tq

    sim.add_hook("post_force", apply)
    sim.step(1)
    np.testing.assert_allclose(st.body_position, x, rtol=1e-12)
    np.testing.assert_allclose(st.body_velocity, v, rtol=1e-12)
    np.testing.assert_allclose(st.body_angular_velocity, w, rtol=1e-12)
    np.testing.assert_allclose(st.body_force, Fn, rtol=1e-12)
    assert np.all(sim.force_buf == 0)


def test_namedtuple_prange_pitfall():
    """Numba drops writes made through a namedtuple attribute inside prange; the kernels
    unpack fields first.  If numba ever fixes this, the first assertion tells us."""
    Out = namedtuple("Out", ["force"])

    @numba.njit(parallel=True)
    def through_attribute(out, chunks):
        for t in numba.prange(chunks.shape[0] - 1):
            for k in range(chunks[t], chunks[t + 1]):
                out.force[t, k] += 1.0

    @numba.njit(parallel=True)
    def unpacked(out, chunks):
        force = out.force
        for t in numba.prange(chunks.shape[0] - 1):
            for k in range(chunks[t], chunks[t + 1]):
                force[t, k] += 1.0

    o1, o2 = Out(np.zeros((2, 4))), Out(np.zeros((2, 4)))
    through_attribute(o1, np.array([0, 2, 4]))
    unpacked(o2, np.array([0, 2, 4]))
    assert o2.force.sum() == 4.0
    if o1.force.sum() == 4.0:
        pytest.skip("numba now keeps namedtuple writes in prange; the workaround can go")


def test_changing_friction_between_stages_keeps_contacts_and_history():
    b = SceneBuilder()
    b.add_spheres([[0, 0, 0], [0.0199, 0, 0]], 0.01, density=1000.0,
                  velocity=[[0, 0.01, 0], [0, -0.01, 0]])
    sim = Simulation(b.build(), dt=1e-5)
    sim.add_contact_model("linear_elastic", linear(1e3, mu=0.9))
    sim.step(5)
    _, _, h = sim.particle_pairs()
    before = h.copy()
    assert np.any(before != 0)
    sim.add_contact_model("linear_elastic", linear(1e3, mu=0.1))
    _, _, h2 = sim.particle_pairs()
    np.testing.assert_array_equal(h2, before)
    assert sim.interactions.bindings[0].table[0, 0, le.C_MU] == 0.1


def test_bonded_pairs_are_excluded_from_detection_and_act_once():
    """Membrane neighbours overlap and carry the bond only: the pair never enters the
    contact table, and the bond set's kernel applies its force exactly once."""
    b = SceneBuilder()
    b.add_spheres([[0, 0, 0], [0.018, 0, 0], [0.036, 0, 0]], 0.01, density=1000.0)
    sim = Simulation(b.build(), dt=1e-6, record_body_forces=True)
    sim.add_contact_model("linear_elastic", linear(1e3))
    sim.add_bonds("linear_elastic", linear(5e3), [[1, 0]])  # order within a pair is free
    sim.prepare()
    i, j, _ = sim.particle_pairs()
    assert {(int(a), int(c)) for a, c in zip(i, j)} == {(1, 2)}
    sim.step(1)
    f = sim.state.body_force
    # sphere 0: bond (5e3 N/m) over 2 mm only; sphere 2: contact (1e3 N/m) over 2 mm only
    assert f[0, 0] == pytest.approx(-5e3 * 0.002, rel=1e-9)
    assert f[2, 0] == pytest.approx(1e3 * 0.002, rel=1e-9)
    assert f[1, 0] == pytest.approx(5e3 * 0.002 - 1e3 * 0.002, rel=1e-9)


@pytest.mark.parametrize("threads", [1, 2])
def test_wall_history_survives_rebuild(threads):
    rng = np.random.default_rng(2)
    n = 400
    pos = np.c_[rng.uniform(0, 0.2, (n, 2)), rng.uniform(0.0095, 0.012, n)]
    b = SceneBuilder()
    b.add_spheres(pos, 0.01, density=1000.0)
    sim = Simulation(b.build(), dt=1e-6, threads=threads, skin=0.002)
    sim.add_contact_model("linear_elastic", linear(1e3))
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    sim.add_wall("plane", (0, 0, 0), (1, 0, 0))
    sim.prepare()
    w, p, h = sim.wall_pairs()
    key = p.astype(np.int64) * 2 + w
    assert np.all(np.diff(key) > 0)  # sorted by (particle, wall)
    expected = {(0, int(q)) for q in np.flatnonzero(pos[:, 2] - 0.01 < sim.skin)}
    expected |= {(1, int(q)) for q in np.flatnonzero(pos[:, 0] - 0.01 < sim.skin)}
    assert {(int(a), int(c)) for a, c in zip(w, p)} == expected
    h[:] = rng.normal(size=h.shape)
    before = {(int(a), int(c)): h[k].copy() for k, (a, c) in enumerate(zip(w, p))}
    sim.rebuild_neighbours()
    w2, p2, h2 = sim.wall_pairs()
    for k, (a, c) in enumerate(zip(w2, p2)):
        np.testing.assert_array_equal(h2[k], before[(int(a), int(c))])


def _settle(threads, steps=400):
    rng = np.random.default_rng(4)
    k = 10
    g = (np.arange(k) + 0.5) * 0.0205
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pos += rng.uniform(-1e-3, 1e-3, pos.shape)
    b = SceneBuilder()
    b.add_spheres(pos, rng.uniform(0.008, 0.0105, len(pos)), density=2500.0,
                  velocity=rng.normal(0, 0.05, pos.shape))
    sim = Simulation(b.build(), threads=threads, gravity=(0, 0, -9.81), safety_factor=0.2)
    sim.add_contact_model("linear_elastic", linear(1e4, e=0.5))
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    sim.add_wall("cylinder", (0.1, 0.1, 0), (0, 0, 1), radius=0.16)
    sim.step(steps)
    return sim


def test_two_threads_give_the_single_thread_trajectory():
    """Per-thread buffers, their index ranges and the chunked reductions lose nothing:
    the 2-thread run follows the 1-thread run to round-off (sums in another order)."""
    a, b = _settle(1), _settle(2)
    assert a.n_contacts > 200
    scale = np.abs(a.state.body_velocity).max()
    np.testing.assert_allclose(b.state.body_position, a.state.body_position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.state.body_velocity, a.state.body_velocity, rtol=0,
                               atol=1e-9 * scale)


def test_the_serial_twins_and_the_parallel_variants_agree_bit_for_bit_on_one_thread(monkeypatch):
    """On one thread a scene of PARALLEL_FROM particles or more runs the parallel variants
    (numba's parfor lowering, faster there) and a smaller one the serial twins
    (dem_core.config.ONE_THREAD_VARIANT): the same chunks and the same order of sums, so
    the same numbers bit for bit (one machine, one process)."""
    from dem_core import config

    before = config.set_threads(None)
    monkeypatch.setattr(config, "_scene_particles", config._scene_particles)
    monkeypatch.setattr(config, "_parallel_now", None)
    runs = {}
    try:
        config.set_threads(1)
        config.select_variant(config.PARALLEL_FROM - 1)
        assert not config.parallel_now()
        config.select_variant(config.PARALLEL_FROM)
        assert config.parallel_now()
        for variant in ("serial", "parallel"):
            monkeypatch.setattr(config, "ONE_THREAD_VARIANT", variant)
            monkeypatch.setattr(config, "_parallel_now", None)  # select_variant asks again
            runs[variant] = _settle(1)
            assert config.parallel_now() == (variant == "parallel")
    finally:
        config.set_threads(before)
    a, b = runs["serial"], runs["parallel"]
    assert a.n_contacts > 200
    # two runs of this test on this machine: the same chunks and sums, so equal bit for bit
    assert np.array_equal(a.state.body_position, b.state.body_position)
    assert np.array_equal(a.state.body_velocity, b.state.body_velocity)
    assert np.array_equal(a.state.body_angular_momentum, b.state.body_angular_momentum)


@pytest.mark.parametrize("dense", [True, False])
@pytest.mark.parametrize("ratio", [1.0, 20.0])
def test_neighbour_list_dense_grid_and_wrapped_table(dense, ratio):
    """Compact packings use a dense cell grid, sparse ones a wrapped table; both must
    find exactly the brute-force pairs (cells outside the grid, wrapped collisions)."""
    from dem_core.kernels import neighbors as kn

    rng = np.random.default_rng(int(ratio) + 3 * dense)
    r = 0.005
    g = (np.arange(12) + 0.5) * 2.05 * r
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pos += rng.uniform(-0.1 * r, 0.1 * r, pos.shape)
    rad = np.full(len(pos), r)
    if ratio > 1:  # beads on the box faces, like a membrane around the pack
        m = 2000
        face = np.c_[rng.uniform(0, g[-1], (m, 2)), np.full(m, -r - r / ratio)]
        pos = np.concatenate([pos, face])
        rad = np.r_[rad, np.full(m, r / ratio)]
    if not dense:  # a few stray particles far away make the bounding box sparse
        pos = np.concatenate([pos, [[5.0, 5.0, 5.0], [-3.0, 2.0, 7.0]]])
        rad = np.r_[rad, [r, r]]
    b = SceneBuilder()
    b.add_spheres(pos, rad, density=1000.0)
    sim = Simulation(b.build(), dt=1e-6, skin=0.3 * r / ratio)
    sim.add_contact_model("linear_elastic", linear(1e3))
    sim.prepare()
    c = sim.contacts
    _, _, _, grid = kn.build_hash(sim.state.position, c.level, 2 * c.level_rmax + sim.skin,
                                  len(c.level_rmax), c.row_chunks)
    assert bool(grid[-1, 6]) == dense  # the level of the large spheres
    i, j, _ = sim.particle_pairs()
    ours = {tuple(sorted(p)) for p in zip(i.tolist(), j.tolist())}
    assert len(ours) == len(i)
    assert ours == _brute_pairs(pos, rad, sim.skin)


@pytest.mark.parametrize("threads", [1, 2])
def test_clump_scene_pairs_match_brute_force(threads):
    """Scenes with clumps find pebble pairs through the bodies' bounding spheres
    (fill_rows_from_bodies): the same pairs as a brute-force search (pebbles of one body
    excluded, bonded pairs excluded), once each, rows sorted; history carried over."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(11)
    b = SceneBuilder()
    n_clumps, n_peb = 60, 25
    off = rng.normal(size=(n_peb, 3)) * 0.006
    rad = rng.uniform(0.002, 0.006, n_peb)
    centres = rng.uniform(0, 0.12, (n_clumps, 3))
    quats = Rotation.random(n_clumps, random_state=3).as_quat()[:, [3, 0, 1, 2]]
    b.add_bodies(centres, quats, off, rad, mass=0.01, principal_inertia=[1e-6, 2e-6, 3e-6])
    b.add_spheres(rng.uniform(0, 0.12, (300, 3)), 0.003, density=1000.0)  # free spheres
    sim = Simulation(b.build(), dt=1e-7, threads=threads, skin=0.002)
    sim.add_contact_model("linear_elastic", linear(1e3))
    n0 = n_clumps * n_peb
    bonded = [[n0, n0 + 1], [n0 + 2, n0 + 7]]
    sim.add_bonds("linear_elastic", linear(1e3), bonded)
    sim.prepare()
    assert sim.contacts.body_path
    st = sim.state
    i, j, h = sim.particle_pairs()
    ours = {tuple(p) for p in zip(i.tolist(), j.tolist())}
    assert len(ours) == len(i) and np.all(i < j)
    expect = _brute_pairs(st.position, st.radius, sim.skin, body=st.body) - {tuple(p) for p in bonded}
    assert ours == expect
    key = i.astype(np.int64) * st.n_particles + j
    assert np.all(np.diff(key) > 0)
    h[:, :] = np.arange(h.size).reshape(h.shape) + 1.0
    before = {(int(a), int(c)): h[k].copy() for k, (a, c) in enumerate(zip(i, j))}
    st.position[:] += rng.uniform(-1e-4, 1e-4, st.position.shape)  # within the skin
    sim.rebuild_neighbours()
    i2, j2, h2 = sim.particle_pairs()
    kept = 0
    for k, (a, c) in enumerate(zip(i2.tolist(), j2.tolist())):
        if (a, c) in before:
            np.testing.assert_array_equal(h2[k], before[(a, c)])
            kept += 1
    assert kept > 0.9 * len(before)


def test_solid_core_cylinder_pushes_particles_outwards():
    """A cylinder wall with outside=True is a solid core: a sphere overlapping it by delta
    feels k_n delta along the outward radial direction."""
    R, r, delta, kn = 0.05, 0.004, 1e-5, 1e4
    x = np.array([[R + r - delta, 0.0, 0.02], [0.0, -(R + r - delta), -0.01]])
    b = SceneBuilder()
    b.add_spheres(x, r, density=1000.0)
    sim = Simulation(b.build(), dt=1e-7)
    w = sim.add_wall("cylinder", (0, 0, 0), (0, 0, 1), radius=R, outside=True)
    sim.add_contact_model("linear_elastic", dict(normal_stiffness=kn, shear_stiffness=kn,
                                                 friction_coefficient=0.5))
    sim.record_body_forces = True
    sim.step(1)
    f = sim.state.body_force
    np.testing.assert_allclose(f[0], [kn * delta, 0, 0], rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(f[1], [0, -kn * delta, 0], rtol=1e-6, atol=1e-12)
    assert sim.wall_normal_force[w] == pytest.approx(2 * kn * delta, rel=1e-6)
    with pytest.raises(ValueError, match="cylinder"):
        sim.add_wall("plane", (0, 0, 0), (0, 0, 1), outside=True)
