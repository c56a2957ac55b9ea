"""Analytic impacts and energy (issue 2, item 8)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import linear, make_sim, sphere_mass

R = 0.01  # m
RHO = 2500.0  # kg/m^3
KN = 1e5  # N/m


def _contact_window(sim, max_steps=200000):
    """Step until a contact starts and ends; return (t_start, t_end) [s]."""
    t_in = t_out = None
    for _ in range(max_steps):
        sim.step()
        active = sim.n_contacts > 0
        if active and t_in is None:
            t_in = sim.time - sim.dt
        if t_in is not None and not active:
            t_out = sim.time - sim.dt
            return t_in, t_out
    raise AssertionError("contact never ended")


def test_two_sphere_impact_duration_and_rebound():
    """Undamped normal impact: duration pi sqrt(m*/kn), rebound speed = approach speed."""
    m = sphere_mass(R, RHO)
    meff = m / 2
    t_c = math.pi * math.sqrt(meff / KN)
    v0 = 0.5
    sim = make_sim([[0, 0, 0], [2 * R + 1e-5, 0, 0]], R, RHO, [[v0, 0, 0], [-v0, 0, 0]],
                   linear(KN, mu=0.5), dt=t_c / 200)
    t_in, t_out = _contact_window(sim)
    assert (t_out - t_in) == pytest.approx(t_c, rel=0.01)
    v = sim.state.body_velocity
    assert v[0, 0] == pytest.approx(-v0, rel=0.01)
    assert v[1, 0] == pytest.approx(v0, rel=0.01)
    # momentum is conserved to round-off
    assert abs(v[0, 0] + v[1, 0]) < 1e-12


@pytest.mark.parametrize("alpha", [0.1, 0.3, 0.5, 0.7])
def test_sphere_wall_impact_local_damping(alpha):
    """Cundall local damping: rebound ratio sqrt((1 - alpha) / (1 + alpha))."""
    m = sphere_mass(R, RHO)
    t_c = math.pi * math.sqrt(m / KN)
    v0 = 0.3
    sim = make_sim([[0, 0, R + 1e-5]], R, RHO, [[0, 0, -v0]], linear(KN), dt=t_c / 400,
                   local_damping=alpha)
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1), group=0)
    _contact_window(sim)
    ratio = sim.state.body_velocity[0, 2] / v0
    assert ratio == pytest.approx(math.sqrt((1 - alpha) / (1 + alpha)), rel=0.01)


def test_restitution_dashpot():
    """The normal dashpot gives the requested coefficient of restitution (sphere-wall)."""
    m = sphere_mass(R, RHO)
    t_c = math.pi * math.sqrt(m / KN)
    sim = make_sim([[0, 0, R + 1e-5]], R, RHO, [[0, 0, -0.3]], linear(KN, e=0.3), dt=t_c / 400)
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    _contact_window(sim)
    assert sim.state.body_velocity[0, 2] / 0.3 == pytest.approx(0.3, rel=0.01)


def _elastic_energy(sim):
    st = sim.state
    i, j, _ = sim.particle_pairs()
    d = np.linalg.norm(st.position[j] - st.position[i], axis=1)
    ov = np.clip(st.radius[i] + st.radius[j] - d, 0, None)
    e = 0.5 * KN * float(np.sum(ov**2))
    for w in range(sim.n_walls):
        gap = (st.position - sim.wall_point[w]) @ sim.wall_axis[w] - st.radius
        e += 0.5 * KN * float(np.sum(np.clip(-gap, 0, None) ** 2))
    return e


def test_energy_conservation_many_collisions():
    """No damping, no friction: total energy is conserved over hundreds of collisions.

    Bound: leapfrog with dt = T_contact / 100 has an energy error of order
    (omega dt)^2 / 8 ~ 1e-4 during a contact and no secular drift; we allow 1e-3 of the
    initial energy, checked when no contact is active (kinetic energy exact in flight).
    """
    rng = np.random.default_rng(1)
    L = 0.2
    n = 40
    g = np.stack(np.meshgrid(*[np.linspace(0.03, L - 0.03, 4)] * 3, indexing="ij"), -1).reshape(-1, 3)[:n]
    v = rng.normal(0, 1.0, (n, 3))
    m = sphere_mass(R, RHO)
    t_c = math.pi * math.sqrt(m / 2 / KN)
    sim = make_sim(g, R, RHO, v, linear(KN, ks=0.0, mu=0.0), dt=t_c / 100)
    for p, a in (((0, 0, 0), (1, 0, 0)), ((L, 0, 0), (-1, 0, 0)), ((0, 0, 0), (0, 1, 0)),
                 ((0, L, 0), (0, -1, 0)), ((0, 0, 0), (0, 0, 1)), ((0, 0, L), (0, 0, -1))):
        sim.add_wall("plane", p, a)
    e0 = sim.state.kinetic_energy()
    collisions = 0
    worst = 0.0
    checks = 0
    was_active = False
    for _ in range(3000):
        sim.step(20)
        active = sim.n_contacts > 0
        if active and not was_active:
            collisions += 1
        was_active = active
        if not active:
            worst = max(worst, abs(sim.state.kinetic_energy() - e0) / e0)
            checks += 1
    assert collisions > 100 and checks > 100
    assert worst < 1e-3
    # total energy including springs, checked at the end (contacts or not)
    e_end = sim.state.kinetic_energy() + _elastic_energy(sim)
    assert abs(e_end - e0) / e0 < 5e-3
