"""Rigid multi-pebble bodies (clumps) in the core: rotation, rest, collisions, constraints."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from conftest import linear
from dem_core import DOF_ALL, SceneBuilder, Simulation

# an asymmetric three-pebble clump; its "true" mass properties are given, as a clast's
# would be from its mesh (the pebbles only carry contacts)
OFFSETS = np.array([[-0.012, 0.0, 0.0], [0.01, 0.004, 0.0], [0.002, -0.006, 0.005]])
RADII = np.array([0.008, 0.007, 0.006])
MASS = 0.01  # kg
INERTIA = np.array([1.0e-7, 2.0e-7, 2.6e-7])  # kg m^2, principal


def _quat_wxyz(rot: Rotation) -> np.ndarray:
    x, y, z, w = rot.as_quat()
    return np.array([w, x, y, z])


def _one_clump(omega, q=(1.0, 0, 0, 0), position=(0, 0, 0.5), velocity=(0, 0, 0), dt=1e-5,
               **kw):
    b = SceneBuilder()
    b.add_bodies([position], [q], OFFSETS, RADII, MASS, INERTIA, velocity=[velocity],
                 angular_velocity=[omega])
    sim = Simulation(b.build(), dt=dt, **kw)
    sim.add_contact_model("linear_elastic", linear(1e3))
    return sim


def test_free_asymmetric_body_conserves_angular_momentum_and_follows_euler():
    """Torque-free rotation about no principal axis (intermediate-axis tumbling).

    Bounds: the world angular momentum is the integrated variable, so it is conserved to
    round-off (1e-12 relative); kinetic energy drifts by less than 1e-6 over 20,000 steps;
    the body-frame angular velocity matches Euler's equations (scipy, rtol 1e-11) within
    1e-3 relative after 0.2 s (the motion is second-order accurate, dt = 1e-5 s).
    """
    q0 = _quat_wxyz(Rotation.from_euler("xyz", [0.3, -0.2, 0.5]))
    omega0 = np.array([1.0, 40.0, 2.0])  # rad/s, mostly about the unstable axis
    sim = _one_clump(omega0, q0)
    st = sim.state
    L0 = st.body_angular_momentum[0].copy()
    e0 = st.kinetic_energy()
    steps = 20000
    sim.step(steps)
    L1 = st.body_angular_momentum[0]
    np.testing.assert_allclose(L1, L0, rtol=1e-12, atol=1e-12 * np.linalg.norm(L0))
    assert abs(st.kinetic_energy() - e0) / e0 < 1e-6
    assert abs(np.linalg.norm(st.body_orientation[0]) - 1.0) < 1e-12

    def euler(_, w):
        i1, i2, i3 = INERTIA
        return [(i2 - i3) / i1 * w[1] * w[2], (i3 - i1) / i2 * w[2] * w[0], (i1 - i2) / i3 * w[0] * w[1]]

    # initial body-frame omega: R0^T omega_world
    R0 = Rotation.from_quat([q0[1], q0[2], q0[3], q0[0]])
    wb0 = R0.inv().apply(omega0)
    ref = solve_ivp(euler, (0.0, steps * sim.dt), wb0, rtol=1e-11, atol=1e-12).y[:, -1]
    q = st.body_orientation[0]
    R = Rotation.from_quat([q[1], q[2], q[3], q[0]])
    wb = R.inv().apply(st.body_angular_velocity[0])
    np.testing.assert_allclose(wb, ref, rtol=0, atol=1e-3 * np.linalg.norm(ref))
    # the pebbles stay rigidly attached
    pebbles = st.position[:3] - st.body_position[0]
    np.testing.assert_allclose(np.linalg.norm(pebbles, axis=1), np.linalg.norm(OFFSETS, axis=1),
                               rtol=1e-12)


def test_clump_dropped_on_a_plane_rests_carrying_its_weight():
    sim = _one_clump([3.0, -2.0, 1.0], position=(0, 0, 0.03), dt=2e-5,
                     gravity=(0, 0, -9.81), local_damping=0.7)
    w = sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    sim.run(400_000, until=lambda s: s.step_count > 1000 and s.unbalanced_force_ratio < 1e-8,
            check_every=1000)
    assert sim.unbalanced_force_ratio < 1e-8
    assert sim.wall_normal_force[w] == pytest.approx(MASS * 9.81, rel=1e-6)
    assert np.linalg.norm(sim.state.body_velocity[0]) < 1e-6


def test_two_clumps_collide_conserving_momentum_and_angular_momentum():
    """Contact forces are equal and opposite at one point, so the leapfrog conserves
    sum m v and sum (x_(n) x m v_(n+1/2) + L_spin) exactly (round-off, 1e-12 relative)."""
    b = SceneBuilder()
    qa = _quat_wxyz(Rotation.from_euler("z", 0.4))
    qb = _quat_wxyz(Rotation.from_euler("xy", [1.0, -0.3]))
    b.add_bodies([[0, 0, 0], [0.045, 0.006, -0.003]], [qa, qb], OFFSETS, RADII, MASS, INERTIA,
                 velocity=[[0.5, 0, 0], [-0.4, 0.05, 0]],
                 angular_velocity=[[0, 0, 5.0], [2.0, 0, -1.0]])
    sim = Simulation(b.build(), dt=2e-6)
    sim.add_contact_model("linear_elastic", linear(2e3, mu=0.4, e=0.6))
    st = sim.state

    def momenta():
        p = (st.body_mass[:, None] * st.body_velocity).sum(0)
        x_n = st.body_position - sim.dt * st.body_velocity
        L = (np.cross(x_n, st.body_mass[:, None] * st.body_velocity) + st.body_angular_momentum).sum(0)
        return p, L

    sim.prepare()
    p0, L0 = momenta()
    touched = False
    for _ in range(300):
        sim.step(100)
        touched |= sim.n_contacts > 0
    assert touched and sim.n_contacts == 0  # they met and separated
    p1, L1 = momenta()
    np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-12 * np.linalg.norm(p0))
    np.testing.assert_allclose(L1, L0, rtol=0, atol=1e-12 * np.linalg.norm(L0))


def test_bodies_attached_to_a_wall_move_with_it():
    b = SceneBuilder()
    b.add_spheres([[0, 0, 0.1], [0.05, 0, 0.1]], 0.005, density=1000.0)
    sim = Simulation(b.build(), dt=1e-5, gravity=(0, 0, -9.81))
    sim.add_contact_model("linear_elastic", linear(1e3))
    w = sim.add_wall("disk", (0, 0, 0.2), (0, 0, -1), extent=0.1, velocity=(0, 0, -0.3))
    sim.state.set_fixed([0], dof=DOF_ALL, wall=w)
    sim.step(1000)
    z0, z1 = sim.state.body_position[:, 2]
    assert z0 == pytest.approx(0.1 - 0.3 * sim.time, rel=1e-12)  # follows the wall
    assert z1 == pytest.approx(0.1 - 0.5 * 9.81 * sim.time**2, rel=1e-3)  # falls freely


def test_prescribed_velocity_body_pushes_through_contacts():
    """A body with prescribed velocity keeps it whatever the contacts do (a loading
    ram), and the free body it pushes picks up the contact force."""
    b = SceneBuilder()
    b.add_spheres([[0, 0, 0], [0.0205, 0, 0]], 0.01, density=1000.0)
    sim = Simulation(b.build(), dt=1e-5, record_body_forces=True)
    sim.add_contact_model("linear_elastic", linear(1e3))
    sim.state.set_fixed([0], dof=DOF_ALL, velocity=(0.05, 0, 0), angular_velocity=(0, 0, 1.0))
    sim.step(2000)
    np.testing.assert_allclose(sim.state.body_velocity[0], [0.05, 0, 0], rtol=0, atol=0)
    np.testing.assert_allclose(sim.state.body_angular_velocity[0], [0, 0, 1.0], rtol=0, atol=0)
    assert sim.state.body_position[0, 0] == pytest.approx(0.05 * sim.time, rel=1e-12)
    assert sim.state.body_velocity[1, 0] > 0.05  # the free sphere was pushed ahead of it
