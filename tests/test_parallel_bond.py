"""Contact model ``parallel_bond``: the simplified linear parallel bond (paper Eq. 12-15).

Analytic answers with stated bounds: the four stiffnesses, objectivity under rigid
rotation, energy and frequency of a free vibration, a cantilever chain against its exact
discrete answer (and the Euler-Bernoulli limit), strength, the critical time step, and the
paper's membrane parameters.  SI units throughout.

The bond's history (force ``F`` and moment ``M`` on particle j, world frame) holds the
values of the last force evaluation, i.e. at the positions *before* the last integration;
tests compare it with the geometry recorded at that evaluation (a ``post_force`` hook) or
count ``steps - 1`` increments (the first update of a bond only records its geometry).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from conftest import linear, sphere_mass
from dem_core import DOF_ALL, SceneBuilder, Simulation
from dem_core.kernels.integrate import even_chunks
from dem_core.kernels.pairs import N_CONTACT_STATS, ForceOutput, PairView, ParticleView
from dem_core.registry import PluginError, check_interface
from dem_core.simulation import NumericalBlowUp
from dem_plugins.contact import parallel_bond as pb
from dem_plugins.contact.parallel_bond import ParallelBond

KN = 1.0e9  # bond normal stiffness per area [Pa/m]
KT = 7.0e8  # bond shear stiffness per area [Pa/m]
RI, RJ = 1.0e-3, 1.2e-3  # unequal radii: the bond radius is min(r_i, r_j)
D0 = 0.72 * (RI + RJ)  # centre spacing of the paper's membrane (0.72 diameters)
RHO = 1000.0
SOFT = linear(1.0)  # contact model for non-bonded pairs (none touch in these scenes)


def section(rb):
    """(A, I, J) of a bond of radius rb [m^2, m^4, m^4]."""
    return math.pi * rb**2, math.pi * rb**4 / 4.0, math.pi * rb**4 / 2.0


def lever_arms(d, ri=RI, rj=RJ):
    """Distances from the centres of i and j to the bond centre (middle of the overlap)."""
    li = 0.5 * (d + ri - rj)
    return li, d - li


def pair_sim(dt=1e-7, params=None, radii=(RI, RJ), d0=D0, velocities=None, fixed=True,
             **kw) -> Simulation:
    """Particle 0 at the origin, particle 1 at (d0, 0, 0), one bond; both fully fixed (at
    rest until a test prescribes their motion) unless ``fixed`` is False."""
    b = SceneBuilder()
    b.add_spheres([[0.0, 0.0, 0.0], [d0, 0.0, 0.0]], np.array(radii), density=RHO,
                  velocity=velocities)
    st = b.build()
    if fixed:
        st.set_fixed([0, 1], DOF_ALL, velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0))
    sim = Simulation(st, dt=dt, threads=1, record_body_forces=True, **kw)
    sim.add_contact_model("linear_elastic", SOFT)
    sim.add_bonds(ParallelBond, params or dict(normal_stiffness=KN, shear_stiffness=KT), [[0, 1]])
    return sim


class Recorder:
    """post_force hook: the positions and bond history of every force evaluation."""

    def __init__(self, bond_set=0):
        self.k = bond_set
        self.position, self.velocity, self.angular_velocity, self.hist = [], [], [], []

    def __call__(self, sim):
        st = sim.state
        self.position.append(st.position.copy())
        self.velocity.append(st.velocity.copy())
        self.angular_velocity.append(st.angular_velocity.copy())
        self.hist.append(sim.interactions.bonds[self.k].hist.copy())

    def arrays(self):
        return (np.array(self.position), np.array(self.velocity),
                np.array(self.angular_velocity), np.array(self.hist))


def rel(a, b):
    """|a - b| / |b| for vectors."""
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


# --------------------------------------------------------------------- 1. the four stiffnesses
def test_axial_stretch_gives_kn_A_delta():
    """i fixed, j pulled along the bond at 1 m/s: after 201 steps (200 increments of 1e-7 m,
    a strain of 1.3 %) F_n = kn A (d - d0) to 1e-9 relative, along the bond, no moment;
    the recorded body forces and ``pair_forces`` show the same force on both particles."""
    sim = pair_sim()
    st = sim.state
    st.set_fixed([1], DOF_ALL, velocity=(1.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0))
    rec = Recorder()
    sim.add_hook("post_force", rec)
    sim.step(201)
    pos, _, _, hist = rec.arrays()
    delta = pos[-1, 1, 0] - pos[-1, 0, 0] - D0
    assert delta == pytest.approx(200 * 1e-7, rel=1e-9)
    A, _, _ = section(RI)
    f_j = hist[-1, 0, 0:3]
    np.testing.assert_allclose(f_j, [-KN * A * delta, 0.0, 0.0], rtol=1e-9, atol=1e-9 * KN * A * delta)
    assert np.all(hist[-1, 0, 3:6] == 0.0)
    np.testing.assert_allclose(st.body_force[1], f_j, rtol=1e-12)
    np.testing.assert_allclose(st.body_force[0], -f_j, rtol=1e-12)
    assert np.abs(st.body_torque).max() < 1e-12 * KN * A * delta * D0
    out = np.zeros((1, 3))
    b = sim.interactions.bonds[0]
    ParallelBond.pair_forces(b.view, sim.particle_view, b.table, b.model_of, 0, out)
    np.testing.assert_array_equal(out[0], -f_j)  # force on i


def test_shear_from_equal_spins_gives_kt_A_delta():
    """Centres fixed, both particles spinning at w about z: no relative rotation, the bond's
    direction does not change, and the material points at the bond centre slide by
    ``d w dt`` per step (i's up, j's down).  F_s = kt A d theta on j along +y, no moment;
    the couple of the shear force is carried by the torques ``(c - x) x F`` (checked
    against the angular momentum balance).  1e-9 relative."""
    sim = pair_sim()
    st = sim.state
    w = 50.0
    st.set_fixed([0, 1], DOF_ALL, velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, w))
    sim.step(201)
    theta = 200 * w * sim.dt
    A, _, _ = section(RI)
    li, lj = lever_arms(D0)
    hist = sim.interactions.bonds[0].hist[0]
    fs = KT * A * D0 * theta
    np.testing.assert_allclose(hist[0:3], [0.0, fs, 0.0], rtol=1e-9, atol=1e-9 * fs)
    np.testing.assert_allclose(hist[3:6], 0.0, atol=1e-12 * fs * D0)
    np.testing.assert_allclose(st.body_torque[1], [0.0, 0.0, -lj * fs], rtol=1e-9, atol=1e-9 * fs * D0)
    np.testing.assert_allclose(st.body_torque[0], [0.0, 0.0, -li * fs], rtol=1e-9, atol=1e-9 * fs * D0)
    total = (st.body_torque.sum(0) + np.cross(st.position[0], st.body_force[0])
             + np.cross(st.position[1], st.body_force[1]))
    assert np.linalg.norm(total) < 1e-12 * fs * D0


def test_shear_from_transverse_translation_follows_the_turning_bond():
    """j moved across the bond (1e-3 m/s along y, 1001 steps, s/d0 = 0.63 %).  The bond turns
    by phi = atan(s/d0) and the shear force turns with it, so the model's answer is
    F_s = kt A d0 asinh(s/d0) along the current tangent (integral of cos(phi) ds) and
    F_n = kn A (sqrt(d0^2 + s^2) - d0) along the current normal.  Bounds: F_n to 1e-9 relative
    (the normal increment is the exact change of distance); F_s to 1e-7 (the sum over steps
    is a right-endpoint rule of that integral, error phi^2/(4 steps) = 1e-8); the difference
    from the small-strain answer kt A s is (s/d0)^2/6 = 6.6e-6, which the test sees."""
    sim = pair_sim(dt=1e-5)
    st = sim.state
    st.set_fixed([1], DOF_ALL, velocity=(0.0, 1e-3, 0.0), angular_velocity=(0.0, 0.0, 0.0))
    rec = Recorder()
    sim.add_hook("post_force", rec)
    sim.step(1001)
    pos, _, _, hist = rec.arrays()
    s = pos[-1, 1, 1]
    assert s / D0 == pytest.approx(1000 * 1e-8 / D0, rel=1e-9)
    A, _, _ = section(RI)
    d = math.hypot(D0, s)
    n = np.array([D0, s, 0.0]) / d
    t = np.array([-s, D0, 0.0]) / d
    f = hist[-1, 0, 0:3]
    fn = -f @ n
    fs = -f @ t
    assert fn == pytest.approx(KN * A * (d - D0), rel=1e-9)
    assert fs == pytest.approx(KT * A * D0 * math.asinh(s / D0), rel=1e-7)
    assert abs(f[2]) < 1e-12 * abs(fs)
    small_strain = fs / (KT * A * s) - 1.0
    assert small_strain == pytest.approx(-((s / D0) ** 2) / 6.0, rel=1e-2)


def test_relative_twist_gives_kt_J_theta():
    """j spinning about the bond axis: M_t = kt J theta (Eq. 15) on j against the twist, the
    opposite on i, no force; 1e-9 relative."""
    sim = pair_sim()
    st = sim.state
    w = 40.0
    st.set_fixed([1], DOF_ALL, velocity=(0.0, 0.0, 0.0), angular_velocity=(w, 0.0, 0.0))
    sim.step(201)
    theta = 200 * w * sim.dt
    _, _, J = section(RI)
    mt = KT * J * theta
    hist = sim.interactions.bonds[0].hist[0]
    np.testing.assert_allclose(hist[3:6], [-mt, 0.0, 0.0], rtol=1e-9, atol=1e-9 * mt)
    np.testing.assert_allclose(hist[0:3], 0.0, atol=1e-12 * mt / D0)
    np.testing.assert_allclose(st.body_torque[1], [-mt, 0.0, 0.0], rtol=1e-9, atol=1e-9 * mt)
    np.testing.assert_allclose(st.body_torque[0], [mt, 0.0, 0.0], rtol=1e-9, atol=1e-9 * mt)
    assert np.abs(st.body_force).max() < 1e-12 * mt / D0


def test_relative_bend_gives_kn_I_theta_and_the_shear_couple():
    """j spinning about y (perpendicular to the bond) with both centres fixed: the bending
    moment M_b = kn I theta (Eq. 14) and, because j's material point at the bond centre
    moves by l_j theta, a shear force kt A l_j theta.  Checked on j: F = -kt A l_j theta e_z,
    M = -kn I theta e_y, net torque -(kn I + kt A l_j^2) theta e_y; on i: the opposite force
    and the torque (kn I - kt A l_i l_j) theta e_y; angular momentum balance.  1e-9."""
    sim = pair_sim()
    st = sim.state
    w = 40.0
    st.set_fixed([1], DOF_ALL, velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, w, 0.0))
    sim.step(201)
    theta = 200 * w * sim.dt
    A, I, _ = section(RI)
    li, lj = lever_arms(D0)
    hist = sim.interactions.bonds[0].hist[0]
    fs = KT * A * lj * theta
    mb = KN * I * theta
    scale = fs * D0 + mb
    np.testing.assert_allclose(hist[0:3], [0.0, 0.0, -fs], rtol=1e-9, atol=1e-9 * fs)
    np.testing.assert_allclose(hist[3:6], [0.0, -mb, 0.0], rtol=1e-9, atol=1e-9 * mb)
    np.testing.assert_allclose(st.body_force[1], [0.0, 0.0, -fs], rtol=1e-9, atol=1e-9 * fs)
    np.testing.assert_allclose(st.body_force[0], [0.0, 0.0, fs], rtol=1e-9, atol=1e-9 * fs)
    np.testing.assert_allclose(st.body_torque[1], [0.0, -(mb + KT * A * lj**2 * theta), 0.0],
                               rtol=1e-9, atol=1e-9 * scale)
    np.testing.assert_allclose(st.body_torque[0], [0.0, mb - KT * A * li * lj * theta, 0.0],
                               rtol=1e-9, atol=1e-9 * scale)
    total = (st.body_torque.sum(0) + np.cross(st.position[0], st.body_force[0])
             + np.cross(st.position[1], st.body_force[1]))
    assert np.linalg.norm(total) < 1e-12 * scale


# --------------------------------------------------------------------- 2. objectivity
def _rigid_rotation_hook(axis, phi, dt, centre):
    """pre_force hook: both bodies turn rigidly about ``axis`` through ``centre`` by ``phi``
    per step; the translational velocity is the exact chord ``(R - I)(x - c)/dt`` (the
    leapfrog then keeps every distance), the spin ``phi/dt axis``."""
    R = Rotation.from_rotvec(phi * axis).as_matrix()

    def hook(sim):
        st = sim.state
        st.prescribed_velocity[:] = (st.position - centre) @ (R - np.eye(3)).T / dt
        st.prescribed_angular_velocity[:] = phi / dt * axis

    return hook


@pytest.mark.parametrize("preload", ["stretch", "general"])
def test_rigid_rotation_turns_the_bond_load_with_the_pair(preload):
    """A loaded bond turned rigidly by 1 rad about an oblique axis (500 steps of 2e-3 rad):
    F and M end as the initial ones turned by the same rotation.  What is not exact: the
    spurious shear of a rigid rotation, at most ``e d`` per step with
    ``e = 2 tan(phi/2) - phi ~ phi^3/12`` (lever arms at the mid-step normal; Cayley:
    the chord is ``2 tan(phi/2) a x d_mid``), and the error of the spin angle about the
    bond, ``|2 atan(tan(phi/2) a.n) - phi a.n| <= e``.  Over theta = N phi the errors are
    bounded by ``N e (kt A d + |F|)`` for F and ``N e |M|`` for M (measured: 96 % of the
    F bound, which is the leading term, |a x n| = 0.96).  With a pure stretch the force's
    normal part keeps its value to 1e-9 (the normal increment is the change of distance,
    which the motion keeps) and its part across the bond stays within ``N e kt A d``
    (4e-4 of the force here)."""
    sim = pair_sim(dt=1e-6)
    st = sim.state
    if preload == "stretch":
        st.set_fixed([1], DOF_ALL, velocity=(1e-2, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0))
    else:
        st.set_fixed([1], DOF_ALL, velocity=(1e-2, 4e-3, -3e-3), angular_velocity=(20.0, -8.0, 12.0))
    sim.step(100)  # loading: 99 increments
    rec = Recorder()
    sim.add_hook("post_force", rec)
    axis = np.array([1.0, 2.0, 3.0]) / math.sqrt(14.0)
    phi, steps = 2e-3, 500
    centre = 0.5 * (st.position[0] + st.position[1])
    sim.add_hook("pre_force", _rigid_rotation_hook(axis, phi, sim.dt, centre))
    sim.step(steps + 1)
    pos, _, _, hist = rec.arrays()
    f0, m0 = hist[0, 0, 0:3], hist[0, 0, 3:6]
    f1, m1 = hist[-1, 0, 0:3], hist[-1, 0, 3:6]
    R = Rotation.from_rotvec(steps * phi * axis).as_matrix()
    d0 = pos[0, 1] - pos[0, 0]
    np.testing.assert_allclose(pos[-1, 1] - pos[-1, 0], R @ d0, atol=1e-12 * D0)
    A, _, _ = section(RI)
    d = np.linalg.norm(d0)
    e = steps * (2.0 * math.tan(0.5 * phi) - phi)
    bound_f = e * (KT * A * d + np.linalg.norm(f0))
    assert np.linalg.norm(f1 - R @ f0) <= bound_f + 1e-12 * np.linalg.norm(f0)
    assert abs(np.linalg.norm(f1) - np.linalg.norm(f0)) <= bound_f + 1e-12 * np.linalg.norm(f0)
    if preload == "stretch":
        n1 = (pos[-1, 1] - pos[-1, 0]) / d
        assert np.linalg.norm(np.cross(f1, n1)) <= e * KT * A * d + 1e-12 * np.linalg.norm(f1)
        assert -f1 @ n1 == pytest.approx(np.linalg.norm(f0), rel=1e-9)
        assert np.all(m1 == 0.0)
    else:
        assert np.linalg.norm(m1 - R @ m0) <= e * np.linalg.norm(m0) + 1e-12 * np.linalg.norm(m0)


# --------------------------------------------------------------------- 3. free vibration
def test_free_axial_vibration_conserves_energy_and_has_the_bond_frequency():
    """Two free spheres of unequal mass, bonded at rest length, launched apart along the bond
    with zero total momentum; omega dt = 0.05, 10 periods.

    * Leapfrog's exact invariant ``sum m v(n-1/2).v(n+1/2)/2 + kn A delta_n^2/2`` is constant
      to 1e-10 relative (the bond force is exactly kn A delta, a linear spring);
    * the plain energy ``KE(v(n+1/2)) + kn A delta_n^2/2`` differs from it by
      ``k dt delta_n v(n+1/2)/2``, at most ``(omega dt/2)/(1 - omega dt/2)`` relative (a
      supremum the run attains: 2.564 %), checked against ``(omega dt/2)(1 + omega dt)``;
    * the frequency from the zero crossings of delta is omega = sqrt(kn A (1/m_i + 1/m_j))
      within 1 %, and leapfrog's own frequency ``2 asin(omega dt/2)/dt`` (1.04e-4 above
      omega) within 1e-6; the amplitude is (v_j - v_i)/omega within 1 %.
    """
    A, _, _ = section(RI)
    k = KN * A
    mi, mj = sphere_mass(RI, RHO), sphere_mass(RJ, RHO)
    omega = math.sqrt(k * (1.0 / mi + 1.0 / mj))
    u = 0.1  # initial relative velocity [m/s] (amplitude 0.18 % of d0: round-off stays small)
    vel = np.array([[-u * mj / (mi + mj), 0.0, 0.0], [u * mi / (mi + mj), 0.0, 0.0]])
    dt = 0.05 / omega
    sim = pair_sim(dt=dt, velocities=vel, fixed=False)
    rec = Recorder()
    sim.add_hook("post_force", rec)
    steps = int(10 * 2 * math.pi / (omega * dt))
    sim.step(steps + 1)
    pos, v, _, hist = rec.arrays()
    delta = pos[:, 1, 0] - pos[:, 0, 0] - D0
    np.testing.assert_allclose(-hist[:, 0, 0], k * delta, rtol=1e-9, atol=1e-9 * k * u / omega)
    m = np.array([mi, mj])
    pot = 0.5 * k * delta[:-1] ** 2
    shadow = 0.5 * np.einsum("b,sbc,sbc->s", m, v[:-1], v[1:]) + pot
    plain = 0.5 * np.einsum("b,sbc,sbc->s", m, v[1:], v[1:]) + pot
    e0 = shadow[0]
    assert e0 == pytest.approx(0.5 * (mi * mj / (mi + mj)) * u**2, rel=1e-12)
    assert np.max(np.abs(shadow - e0)) < 1e-10 * e0
    wdt = omega * dt
    assert np.max(np.abs(plain - e0)) <= 0.5 * wdt * (1.0 + wdt) * e0
    # zero crossings (delta starts at 0 going up): interpolate
    s = np.flatnonzero(np.sign(delta[1:-1]) != np.sign(delta[2:])) + 1
    tz = (s - delta[s] / (delta[s + 1] - delta[s])) * dt
    half_periods = np.diff(tz)
    measured = math.pi / half_periods.mean()
    assert len(half_periods) >= 18
    assert measured == pytest.approx(omega, rel=1e-2)
    assert measured == pytest.approx(2 * math.asin(0.5 * wdt) / dt, rel=1e-6)
    assert np.abs(delta).max() == pytest.approx(u / omega, rel=1e-2)


def test_bond_dashpot_gives_the_damping_ratio_of_the_normal_mode():
    """``damping = zeta`` adds ``2 zeta sqrt(kn A m_eff)`` on the normal relative velocity:
    successive maxima of delta of the free pair shrink by exp(-2 pi zeta/sqrt(1 - zeta^2))
    (zeta = 0.05: 0.730); within 1 % (the dashpot reads the half-step velocity, an
    O(omega dt) = 5 % lag of its phase, and the peaks are sampled every step: measured
    5e-4)."""
    zeta = 0.05
    A, _, _ = section(RI)
    k = KN * A
    mi, mj = sphere_mass(RI, RHO), sphere_mass(RJ, RHO)
    omega = math.sqrt(k * (1.0 / mi + 1.0 / mj))
    u = 0.1
    vel = np.array([[-u * mj / (mi + mj), 0.0, 0.0], [u * mi / (mi + mj), 0.0, 0.0]])
    dt = 0.05 / omega
    sim = pair_sim(dt=dt, velocities=vel, fixed=False,
                   params=dict(normal_stiffness=KN, shear_stiffness=KT, damping=zeta))
    rec = Recorder()
    sim.add_hook("post_force", rec)
    sim.step(int(4 * 2 * math.pi / (omega * dt)))
    pos, _, _, _ = rec.arrays()
    delta = pos[:, 1, 0] - pos[:, 0, 0] - D0
    peaks = np.flatnonzero((delta[1:-1] > delta[:-2]) & (delta[1:-1] >= delta[2:])) + 1
    assert len(peaks) >= 3
    ratio = delta[peaks[1:]] / delta[peaks[:-1]]
    expected = math.exp(-2 * math.pi * zeta / math.sqrt(1 - zeta**2))
    np.testing.assert_allclose(ratio, expected, rtol=1e-2)


# --------------------------------------------------------------------- 4. cantilever
def chain_deflection(P, n, d, kb, ks):
    """Exact small-deflection answer of a chain of n + 1 rigid spheres (spacing d, sphere 0
    clamped, tip force P on sphere n, perpendicular) joined at the bond centres
    c_k = (k + 1/2) d, k = 0..n-1, by bending springs kb = kn I [N m/rad] and shear springs
    ks = kt A [N/m].

    Statics: behind joint k the bond carries the shear force P and the moment
    P (n d - c_k), so the joint turns by dtheta_k = P (n d - c_k)/kb and slides by
    ds_k = P/ks.  Each joint's deformation moves the rigid rest rigidly, so sphere m moves by
    ``w_m = sum_{k<m} [dtheta_k (m d - c_k) + ds_k]`` and turns by ``sum_{k<m} dtheta_k``.
    At the tip, with sum_{j<n} (j + 1/2)^2 = n^3/3 - n/12 and L = n d::

        delta = P d^2 (n^3/3 - n/12)/kb + n P/ks
              = P L^3/(3 EI) (1 - 1/(4 n^2)) + P L/(GA),   EI = kb d, GA = ks d
        theta_tip = P d^2 n^2/(2 kb) = P L^2/(2 EI)  (exactly Euler-Bernoulli's)

    (EI)_eff = kn I d: a moment M bends one joint by M/kb over the length d (curvature
    M/(kb d)); (GA)_eff = kt A d likewise.  For large n this is Timoshenko's cantilever and
    tends to Euler-Bernoulli's P L^3/(3 EI) (shear share 3 kb/(ks L^2) -> 0).
    Returns (w [m] per sphere, theta [rad] per sphere).
    """
    c = (np.arange(n) + 0.5) * d
    dtheta = P * (n * d - c) / kb
    w = np.zeros(n + 1)
    theta = np.zeros(n + 1)
    for m in range(1, n + 1):
        w[m] = np.sum(dtheta[:m] * (m * d - c[:m])) + m * P / ks
        theta[m] = np.sum(dtheta[:m])
    return w, theta


def test_chain_formula_closed_form_and_continuum_limit():
    """The sum in :func:`chain_deflection` equals its closed form; for large n it tends to
    Euler-Bernoulli's P L^3/(3 EI) (and the tip rotation is P L^2/(2 EI) for every n)."""
    r, d = 1e-3, 1.44e-3
    A, I, _ = section(r)
    kb, ks = KN * I, KT * A
    P = 1e-6
    for n in (1, 2, 19, 200):
        w, th = chain_deflection(P, n, d, kb, ks)
        closed = P * d**2 * (n**3 / 3 - n / 12) / kb + n * P / ks
        assert w[-1] == pytest.approx(closed, rel=1e-12)
        EI, L = kb * d, n * d
        assert th[-1] == pytest.approx(P * L**2 / (2 * EI), rel=1e-12)
        timoshenko = P * L**3 / (3 * EI) + P * L / (ks * d)
        assert w[-1] / timoshenko - 1 == pytest.approx(-P * L**3 / (12 * n**2 * EI) / timoshenko, rel=1e-9)
    n = 2000
    L, EI = n * d, kb * d
    w, _ = chain_deflection(P, n, d, kb, ks)
    assert w[-1] == pytest.approx(P * L**3 / (3 * EI), rel=1e-6)


def test_cantilever_chain_matches_the_exact_discrete_answer():
    """20 equal spheres (r = 1 mm, spacing 0.72 diameters), sphere 0 clamped, a transverse tip
    force (post_force hook into ``force_buf[0]``), local damping 0.7 until the unbalanced
    force ratio is below 1e-7.  The deflection of every sphere and the tip rotation match
    :func:`chain_deflection` to 1e-4 of the tip deflection: the geometric nonlinearity is
    (delta/L)^2 ~ 1e-8 and the remaining residual ~1e-7 (measured: 5e-7 for deflection and
    rotation, 71,000 steps).  The continuum Euler-Bernoulli answer differs by the discrete
    correction -1/(4 n^2) and the shear term 3 EI/(GA L^2) (together +0.074 % here), which
    the test checks too."""
    N, r, d = 20, 1e-3, 1.44e-3
    n = N - 1
    b = SceneBuilder()
    b.add_spheres(np.c_[np.arange(N) * d, np.zeros(N), np.zeros(N)], r, density=RHO)
    st = b.build()
    st.set_fixed([0], DOF_ALL, velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0))
    sim = Simulation(st, local_damping=0.7, threads=1)
    sim.add_contact_model("linear_elastic", SOFT)
    sim.add_bonds(ParallelBond, dict(normal_stiffness=KN, shear_stiffness=KT),
                  np.c_[np.arange(n), np.arange(1, N)])
    A, I, _ = section(r)
    kb, ks = KN * I, KT * A
    L, EI = n * d, kb * d
    P = 1e-4 * L / (L**3 / (3 * EI))  # tip deflection ~ 1e-4 L

    def tip_load(s):
        s.force_buf[0, N - 1, 2] += P

    sim.add_hook("post_force", tip_load)
    sim.run(400_000, until=lambda s: s.unbalanced_force_ratio < 1e-7, check_every=1000)
    assert sim.unbalanced_force_ratio < 1e-7
    w, theta = chain_deflection(P, n, d, kb, ks)
    np.testing.assert_allclose(st.position[:, 2], w, rtol=0, atol=1e-4 * w[-1])
    np.testing.assert_allclose(st.position[:, 0], np.arange(N) * d, rtol=0, atol=1e-4 * w[-1])
    # rotation about -y (a +z deflection along +x): angle = -2 q_y for small angles
    q = st.body_orientation[-1]
    tip_rot = -2.0 * math.atan2(q[2], q[0])
    assert tip_rot == pytest.approx(theta[-1], rel=1e-4)
    continuum = P * L**3 / (3 * EI)
    expected_gap = (w[-1] - continuum) / continuum  # -1/(4 n^2) + 3 EI/(GA L^2)
    assert expected_gap == pytest.approx(-1 / (4 * n**2) + 3 * EI / (ks * d * L**2), rel=1e-9)
    assert st.position[-1, 2] / continuum - 1 == pytest.approx(expected_gap, abs=1e-4)


# --------------------------------------------------------------------- 5. strength
@pytest.mark.parametrize("mode", ["tension", "twist"])
def test_bond_breaks_at_its_strength_and_then_carries_nothing(mode):
    """tension: j pulled at 0.1 m/s, tensile strength 1.0037e4 Pa: the last intact update has
    sigma = F_n/A in (strength - kn v dt, strength], the next one breaks the bond
    (sigma grows by kn v dt = 10 Pa per step).  twist: j spinning about the bond, shear
    strength 1.0037e4 Pa: tau = |M_t| R/J = kt R theta, increment kt R w dt per step.  After the
    break the bond stays broken, applies nothing and counts as no contact."""
    A, _, J = section(RI)
    strength = 1.0037e4  # not a whole number of increments
    if mode == "tension":
        params = dict(normal_stiffness=KN, shear_stiffness=KT, tensile_strength=strength)
        v, w = (0.1, 0.0, 0.0), (0.0, 0.0, 0.0)
    else:
        params = dict(normal_stiffness=KN, shear_stiffness=KT, shear_strength=strength)
        v, w = (0.0, 0.0, 0.0), (1e2, 0.0, 0.0)
    sim = pair_sim(params=params)
    st = sim.state
    st.set_fixed([1], DOF_ALL, velocity=v, angular_velocity=w)
    rec = Recorder()
    sim.add_hook("post_force", rec)
    sim.step(2000)
    _, _, _, hist = rec.arrays()
    broken = hist[:, 0, pb.H_BROKEN]
    assert broken[-1] == 1.0
    kb_ = int(np.argmax(broken))  # first update that found the bond broken
    last = hist[kb_ - 1, 0]
    if mode == "tension":
        stress, step_inc = -last[0] / A, KN * 0.1 * sim.dt
    else:
        stress, step_inc = abs(last[3]) * RI / J, KT * RI * 1e2 * sim.dt
    assert strength - step_inc * (1 + 1e-9) < stress <= strength
    assert kb_ > 900  # it did load up first (1000 steps to the strength)
    assert np.all(broken[kb_:] == 1.0)
    assert np.all(hist[kb_:, 0, :pb.H_BROKEN] == 0.0)
    assert np.all(st.body_force == 0.0) and np.all(st.body_torque == 0.0)
    assert sim.n_contacts == 0


def test_compressed_bond_does_not_break_in_tension():
    """Pushed together to a compressive stress 20 x the tensile strength: intact."""
    params = dict(normal_stiffness=KN, shear_stiffness=KT, tensile_strength=1e4)
    sim = pair_sim(params=params)
    sim.state.set_fixed([1], DOF_ALL, velocity=(-0.1, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0))
    sim.step(20_001)
    A, _, _ = section(RI)
    h = sim.interactions.bonds[0].hist[0]
    assert h[pb.H_BROKEN] == 0.0
    assert h[0] / A == pytest.approx(KN * 0.1 * 20_000 * sim.dt, rel=1e-9)  # F on j pushes j away


# --------------------------------------------------------------------- 6. time step
def bond_stiffness_matrix(r, d, row, eps=1e-9):
    """12 x 12 stiffness matrix of one bond (u_i, theta_i, u_j, theta_j) [N/m, N, N m/rad],
    probed through the kernel: one update at rest records the geometry, then each degree of
    freedom is moved by eps (eps d, or eps rad) within one step of dt = 1."""
    K = np.zeros((12, 12))
    table = row[None, None, :].copy()
    model_of = np.zeros((1, 1), dtype=np.int32)
    for c in range(12):
        pos = np.array([[0.0, 0.0, 0.0], [d, 0.0, 0.0]])
        vel = np.zeros((2, 3))
        omg = np.zeros((2, 3))
        hist = np.zeros((1, pb.HISTORY_WIDTH))
        view = PairView(np.array([0], np.int32), np.array([1], np.int32), hist,
                        np.array([0, 1], np.int64))
        force = np.zeros((1, 2, 3))
        torque = np.zeros((1, 2, 3))
        out = ForceOutput(force, torque, np.zeros((1, 0, 3)), np.zeros((1, 0, 2)),
                          np.zeros((1, N_CONTACT_STATS)))

        def particles():
            return ParticleView(pos, vel, omg, np.array([r, r]), np.zeros(2, np.int32), np.ones(2))

        ParallelBond.pair_kernel(view, particles(), table, model_of, 0, 1.0, out)
        body, kind, comp = c // 6, (c // 3) % 2, c % 3
        if kind == 0:
            pos[body, comp] += eps * d
            vel[body, comp] = eps * d
            scale = eps * d
        else:
            omg[body, comp] = eps
            scale = eps
        force[:] = 0.0
        torque[:] = 0.0
        ParallelBond.pair_kernel(view, particles(), table, model_of, 0, 1.0, out)
        K[:, c] = -np.concatenate([force[0, 0], torque[0, 0], force[0, 1], torque[0, 1]]) / scale
    return K


def test_critical_time_step_is_set_by_the_bond_and_is_conservative():
    """Two free equal spheres, bonded, under a very soft contact model.  The core's estimate
    is 2/omega_max over the bond's modes from ``stiffness()``: normal kn A (2/m), shear with
    rotation kt A (2/m + 2 r^2/I) (the core takes the radius as lever arm), bending/twist
    max(kn I, kt J) 2/I; it is below 2/omega of the normal mode.  The bond's stiffness
    matrix (probed through the kernel) is symmetric (the law is conservative) and its
    largest generalised eigenfrequency gives the true critical step, which the estimate
    does not exceed; a run at 0.98 of the true value stays bounded, one at 1.02 blows up."""
    r, d = 1e-3, 1.44e-3
    params = dict(normal_stiffness=KN, shear_stiffness=KT)
    A, I, J = section(r)
    m = sphere_mass(r, RHO)
    Ip = 0.4 * m * r**2
    w2 = [KN * A * 2 / m, KT * A * (2 / m + 2 * r**2 / Ip), max(KN * I, KT * J) * 2 / Ip]
    sim = pair_sim(dt=None, params=params, radii=(r, r), d0=d, fixed=False)
    sim.prepare()
    assert sim.critical_time_step() == pytest.approx(2 / math.sqrt(max(w2)), rel=1e-12)
    assert sim.critical_time_step() < 2 / math.sqrt(w2[0])
    assert sim.dt == pytest.approx(0.25 * sim.critical_time_step(), rel=1e-12)
    without = Simulation(sim.state, threads=1)
    without.add_contact_model("linear_elastic", SOFT)
    without.prepare()
    assert without.critical_time_step() > 10 * sim.critical_time_step()

    K = bond_stiffness_matrix(r, d, pb.pack(pb.Params(**params)))
    assert np.abs(K - K.T).max() < 1e-6 * np.abs(K).max()
    Minv = np.diag(np.tile(np.r_[np.full(3, 1 / m), np.full(3, 1 / Ip)], 2))
    omega_max = math.sqrt(np.linalg.eigvals(Minv @ (0.5 * (K + K.T))).real.max())
    exact = 2.0 / omega_max
    assert sim.critical_time_step() <= exact * (1 + 1e-6)

    rng = np.random.default_rng(3)
    for factor, stable in ((0.98, True), (1.02, False)):
        run = pair_sim(dt=factor * exact, params=params, radii=(r, r), d0=d, fixed=False,
                       force_time_step=True,
                       velocities=rng.normal(0, 1e-4, (2, 3)))
        run.state.body_angular_velocity[:] = rng.normal(0, 1e-1, (2, 3))
        run.state.body_angular_momentum[:] = Ip * run.state.body_angular_velocity
        run.state.refresh_particles()
        if stable:
            e0 = run.state.kinetic_energy()
            run.step(3000)
            assert run.state.kinetic_energy() < 10 * e0
        else:
            with pytest.raises(NumericalBlowUp):
                run.step(3000)


# --------------------------------------------------------------------- 7. the paper's membrane
PAPER = dict(normal_stiffness=3.4e8, shear_stiffness=2.4e8)  # Table 1 [Pa/m]
PAPER_DIAMETER = 2.5e-3  # membrane particle diameter = thickness [m]
PAPER_DENSITY = 809.0  # [kg/m^3]


def bond_energy(hist, rb, kn, kt):
    """Elastic energy of the bonds [J] from their history (linear springs)."""
    A, I, J = section(rb)
    f, m = hist[:, 0:3], hist[:, 3:6]
    n = hist[:, 6:9]
    fn = np.einsum("ij,ij->i", f, n)
    mt = np.einsum("ij,ij->i", m, n)
    fs2 = np.einsum("ij,ij->i", f, f) - fn**2
    mb2 = np.einsum("ij,ij->i", m, m) - mt**2
    return float(np.sum(fn**2 / (kn * A) + fs2 / (kt * A) + mt**2 / (kt * J) + mb2 / (kn * I)) / 2)


def test_paper_membrane_patch_is_stable_at_the_default_time_step():
    """A flat hexagonal patch (8 x 8, spacing 0.72 diameters, 6 bonds per inner particle)
    with Table 1's bond stiffnesses, diameter 2.5 mm, density 809 kg/m^3, and the
    membrane-membrane linear contact (E = 1.06 MPa, kr = 1.46, mu = 0.9) for the other
    pairs.  The critical time step is finite: the bond's fastest mode is shear with
    rotation (7 kt A/m, 2/omega = 5.67e-5 s), but the membrane-membrane contact is stiffer
    (k_n = pi E r/2 = 2.08e3 N/m > kn A = 1.67e3 N/m) and sets the estimate, 5.15e-5 s.
    Random velocities and spins, 3000 steps at 0.25 x critical: no blow-up, and leapfrog's
    energy invariant (kinetic from v(n-1/2).v(n+1/2), plus the bonds' elastic energy) stays
    within 1e-3 of its start (measured 3e-6; the patch turns only slightly, so the law is
    nearly a linear spring network; the bonds then hold half the energy)."""
    r = 0.5 * PAPER_DIAMETER
    s = 0.72 * PAPER_DIAMETER
    nx = ny = 8
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    pos = np.c_[(ii + 0.5 * (jj % 2)).ravel() * s, jj.ravel() * s * math.sqrt(3) / 2,
                np.zeros(nx * ny)]
    pairs = np.array(sorted(cKDTree(pos).query_pairs(1.01 * s)))
    assert len(pairs) == ny * (nx - 1) + (ny - 1) * (2 * nx - 1)  # rows + zig-zags
    rng = np.random.default_rng(7)
    m = sphere_mass(r, PAPER_DENSITY)
    Ip = 0.4 * m * r**2
    b = SceneBuilder()
    b.add_spheres(pos, r, density=PAPER_DENSITY, velocity=rng.normal(0, 1e-3, pos.shape),
                  angular_velocity=rng.normal(0, 1.0, pos.shape))
    sim = Simulation(b.build(), threads=1)
    E, kr = 1.06e6, 1.46
    sim.add_contact_model("linear_elastic", dict(effective_modulus=E, stiffness_ratio=kr,
                                                 friction_coefficient=0.9))
    sim.add_bonds(ParallelBond, PAPER, pairs)
    sim.prepare()
    A, I, J = section(r)
    kn, kt = PAPER["normal_stiffness"], PAPER["shear_stiffness"]
    w2_bond = [kn * A * 2 / m, kt * A * 7 / m, max(kn * I, kt * J) * 2 / Ip]
    assert np.argmax(w2_bond) == 1
    assert 2 / math.sqrt(w2_bond[1]) == pytest.approx(5.666e-5, rel=1e-3)
    kn_c = math.pi * E * r**2 / (2 * r)  # Eq. 10, equal radii
    w2_contact = [kn_c * 2 / m, kn_c / kr * 7 / m]
    crit = sim.critical_time_step()
    assert math.isfinite(crit)
    assert crit == pytest.approx(2 / math.sqrt(max(w2_bond + w2_contact)), rel=1e-12)
    assert crit == pytest.approx(5.151e-5, rel=1e-3)
    rec = Recorder()
    sim.add_hook("post_force", rec)
    sim.step(3001)
    _, v, w, hist = rec.arrays()
    energy = []
    for k in (1, 1000, 2000, 2999):
        kin = 0.5 * m * np.sum(v[k] * v[k + 1]) + 0.5 * Ip * np.sum(w[k] * w[k + 1])
        energy.append(kin + bond_energy(hist[k], r, kn, kt))
    energy = np.array(energy)
    assert np.all(np.isfinite(sim.state.position))
    assert np.max(np.abs(energy / energy[0] - 1)) < 1e-3
    assert bond_energy(hist[-1], r, kn, kt) > 0.1 * energy[0]  # the bonds do work
    assert sim.n_contacts == len(pairs)  # every bond acts, no contact beyond them


# --------------------------------------------------------------------- 8. interface, params
def test_plugin_satisfies_the_contact_model_interface():
    check_interface("contact_model", "parallel_bond", ParallelBond)
    assert ParallelBond.wall_kernel is None
    assert len(pb.pack(pb.Params(**PAPER))) == ParallelBond.n_coefficients
    with pytest.raises(PluginError, match="entry point"):
        check_interface("contact_model", "other_name", ParallelBond)


@pytest.mark.parametrize("bad, field", [
    (dict(normal_stiffness=-1.0, shear_stiffness=1.0), "normal_stiffness"),
    (dict(normal_stiffness=1.0, shear_stiffness=-1.0), "shear_stiffness"),
    (dict(shear_stiffness=1.0), "normal_stiffness"),
    (dict(normal_stiffness=1.0, shear_stiffness=1.0, radius=1e-3, radius_multiplier=1.0),
     "radius_multiplier"),
    (dict(normal_stiffness=1.0, shear_stiffness=1.0, radius=0.0), "radius"),
    (dict(normal_stiffness=1.0, shear_stiffness=1.0, tensile_strength=math.inf), "tensile_strength"),
    (dict(normal_stiffness=1.0, shear_stiffness=1.0, shear_strength=math.nan), "shear_strength"),
    (dict(normal_stiffness=1.0, shear_stiffness=1.0, damping=1.5), "damping"),
    (dict(normal_stiffness=1.0, shear_stiffness=1.0, stiffness=3.0), "stiffness"),
])
def test_bad_params_name_the_field(bad, field):
    with pytest.raises(ValidationError, match=field):
        pb.Params(**bad)


def test_bond_radius_forms_and_stiffness():
    """Default R = min(r_i, r_j); radius_multiplier scales it; radius overrides it."""
    base = dict(normal_stiffness=KN, shear_stiffness=KT)
    A, I, J = section(RI)
    assert pb.stiffness(pb.pack(pb.Params(**base)), RI, RJ) == pytest.approx(
        (KN * A, KT * A, KN * I, KT * J), rel=1e-15)
    A2, I2, J2 = section(0.5 * RI)
    assert pb.stiffness(pb.pack(pb.Params(**base, radius_multiplier=0.5)), RJ, RI) == pytest.approx(
        (KN * A2, KT * A2, KN * I2, KT * J2), rel=1e-15)
    A3, I3, J3 = section(3e-4)
    assert pb.stiffness(pb.pack(pb.Params(**base, radius=3e-4)), RI, RJ) == pytest.approx(
        (KN * A3, KT * A3, KN * I3, KT * J3), rel=1e-15)


# --------------------------------------------------------------------- kernel vs reference
def _reference_update(pos, vel, omg, rad, pairs, hist, row, dt):
    """NumPy/scipy transcription of the module docstring's update (one bond at a time)."""
    n = pos.shape[0]
    force = np.zeros((n, 3))
    torque = np.zeros((n, 3))
    hist = hist.copy()
    kn, kt = row[pb.C_KN], row[pb.C_KS]
    for k, (i, j) in enumerate(pairs):
        if hist[k, 10]:
            continue
        dv = pos[j] - pos[i]
        d = np.linalg.norm(dv)
        nn = dv / d
        li = 0.5 * (d + rad[i] - rad[j])
        lj = d - li
        rb = row[pb.C_MULT] * min(rad[i], rad[j])
        A, I, J = section(rb)
        F, M, n_old, d_old = hist[k, 0:3], hist[k, 3:6], hist[k, 6:9], hist[k, 9]
        if np.any(n_old):
            axis = np.cross(n_old, nn)
            angle = math.atan2(np.linalg.norm(axis), n_old @ nn)
            rot = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle)
            mid = 0.5 * (n_old + nn)
            spin = 0.5 * dt * (omg[i] + omg[j]) @ mid  # mid-step axis unnormalised, as documented
            rot = Rotation.from_rotvec(spin * nn) * rot
            F, M = rot.apply(F), rot.apply(M)
            u = (vel[j] - vel[i] - np.cross(li * omg[i] + lj * omg[j], mid)) * dt
            us = u - (u @ nn) * nn
            F = F - kn * A * (d - d_old) * nn - kt * A * us
            th = (omg[j] - omg[i]) * dt
            tt = (th @ nn) * nn
            M = M - kt * J * tt - kn * I * (th - tt)
        hist[k, 0:3], hist[k, 3:6], hist[k, 6:9], hist[k, 9] = F, M, nn, d
        c = pos[i] + li * nn
        force[j] += F
        force[i] -= F
        torque[j] += M + np.cross(c - pos[j], F)
        torque[i] += -M + np.cross(c - pos[i], -F)
    return force, torque, hist


@pytest.mark.parametrize("chunks", [1, 2])
def test_kernel_matches_the_reference_update(chunks):
    """Random network (preloaded bonds, one new bond, one broken bond), one update, 1 or 2
    chunks (per-thread buffers): forces, torques and history match the NumPy reference to
    64 machine epsilons of the magnitudes of the terms they are summed from."""
    rng = np.random.default_rng(11)
    n, m = 12, 20
    pos = rng.uniform(0, 5e-3, (n, 3))
    rad = rng.uniform(0.8e-3, 1.2e-3, n)
    vel = rng.normal(0, 1e-2, (n, 3))
    omg = rng.normal(0, 10.0, (n, 3))
    pairs = np.array(sorted({tuple(sorted(rng.choice(n, 2, replace=False))) for _ in range(3 * m)}))[:m]
    pairs = pairs.astype(np.int32)
    hist = np.zeros((m, pb.HISTORY_WIDTH))
    dt = 1e-6
    dv = pos[pairs[:, 1]] - pos[pairs[:, 0]]
    d = np.linalg.norm(dv, axis=1)
    n_old = dv / d[:, None] + rng.normal(0, 1e-3, (m, 3))
    hist[:, 6:9] = n_old / np.linalg.norm(n_old, axis=1)[:, None]
    hist[:, 9] = d * (1 + rng.normal(0, 1e-4, m))
    hist[:, 0:6] = rng.normal(0, 1e-3, (m, 6))
    hist[3, :] = 0.0  # a new bond: geometry only
    hist[5, :10] = 0.0
    hist[5, 10] = 1.0  # a broken bond
    row = pb.pack(pb.Params(normal_stiffness=KN, shear_stiffness=KT, radius_multiplier=0.9))
    f_ref, t_ref, h_ref = _reference_update(pos, vel, omg, rad, pairs, hist, row, dt)
    T = chunks
    view = PairView(np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1]), hist,
                    even_chunks(m, T))
    particles = ParticleView(pos, vel, omg, rad, np.zeros(n, np.int32), np.ones(n))
    force = np.zeros((T, n, 3))
    torque = np.zeros((T, n, 3))
    stats = np.zeros((T, N_CONTACT_STATS))
    out = ForceOutput(force, torque, np.zeros((T, 0, 3)), np.zeros((T, 0, 2)), stats)
    ParallelBond.pair_kernel(view, particles, row[None, None, :].copy(),
                             np.zeros((1, 1), np.int32), 0, dt, out)
    # round-off bounds from the magnitudes of the terms (not from one CPU's bits): the
    # stretch d - d_old is a difference of lengths of size |x| (the positions), the
    # rotated force and moment carry their own size, the moment arm is a bond length
    eps = np.finfo(float).eps
    x_scale = np.abs(pos).max() + rad.max()
    A, I_, J_ = section(row[pb.C_MULT] * rad.max())
    f_scale = np.abs(hist[:, 0:3]).max() + (KN + KT) * A * x_scale
    m_scale = np.abs(hist[:, 3:6]).max() + (KN * I_ + KT * J_) * np.abs(omg).max() * dt
    t_scale = m_scale + x_scale * f_scale
    tol = 64 * eps
    np.testing.assert_allclose(force.sum(0), f_ref, rtol=0, atol=tol * f_scale)
    np.testing.assert_allclose(torque.sum(0), t_ref, rtol=0, atol=tol * t_scale)
    h_scale = np.array([f_scale] * 3 + [m_scale] * 3 + [1.0] * 3 + [x_scale] + [1.0] * (hist.shape[1] - 10))
    worst = np.max(np.abs(hist - h_ref) / h_scale, axis=0)
    assert np.all(worst <= tol), worst
    assert stats[:, 1].sum() == m - 1  # every intact bond is an active contact
    assert stats[:, 2].max() == 0.0  # bonded overlap is not reported
