"""Resting contact, friction thresholds, critical time step and the blow-up monitor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import linear, make_sim, sphere_mass
from dem_core import DOF_ROTATION, NumericalBlowUp, TimeStepTooLarge

R = 0.01
RHO = 2500.0
KN = 1e5
G = 9.81


def test_sphere_resting_on_plane_carries_its_weight():
    m = sphere_mass(R, RHO)
    sim = make_sim([[0, 0, R]], R, RHO, None, linear(KN), gravity=(0, 0, -G), local_damping=0.7)
    w = sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    sim.run(20000, until=lambda s: s.unbalanced_force_ratio < 1e-9)
    assert sim.wall_normal_force[w] == pytest.approx(m * G, rel=1e-6)
    assert sim.wall_force[w][2] == pytest.approx(-m * G, rel=1e-6)  # particles push it down
    assert sim.state.body_position[0, 2] == pytest.approx(R - m * G / KN, rel=1e-6)


@pytest.mark.parametrize("mu", [0.3, 0.5])
@pytest.mark.parametrize("delta_deg", [-1.0, 1.0])
def test_block_that_cannot_roll_sticks_below_and_slips_above_tan_alpha(mu, delta_deg):
    """A sphere whose rotation is fixed, on a plane tilted by alpha (gravity tilted):
    at rest below atan(mu), sliding with a = g (sin a - mu cos a) above."""
    alpha = math.atan(mu) + math.radians(delta_deg)
    g = (G * math.sin(alpha), 0.0, -G * math.cos(alpha))
    m = sphere_mass(R, RHO)
    sim = make_sim([[0, 0, R - m * G * math.cos(alpha) / KN]], R, RHO, None, linear(KN, mu=mu),
                   gravity=g)
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    sim.state.set_fixed([0], dof=DOF_ROTATION)
    sim.prepare()
    sim.step(2000)  # the tangential spring loads up
    x1, v1, t1 = sim.state.body_position[0, 0], sim.state.body_velocity[0, 0], sim.time
    sim.step(4000)
    v2, t2 = sim.state.body_velocity[0, 0], sim.time
    if delta_deg < 0:
        assert abs(sim.state.body_position[0, 0] - x1) < 1e-6  # sticks (spring creep only)
        assert abs(v2) < 1e-4
    else:
        a = (v2 - v1) / (t2 - t1)
        assert a == pytest.approx(G * (math.sin(alpha) - mu * math.cos(alpha)), rel=0.01)


def _resting(ks, mu, lateral_speed, dt_factor):
    """A sphere pressed slightly into a plane under gravity, run at dt_factor x the
    critical estimate.  Returns (simulation, critical estimate)."""
    m = sphere_mass(R, RHO)
    args = ([[0, 0, R - 1.2 * m * G / KN]], R, RHO, [[lateral_speed, 0, 0]],
            linear(KN, ks=ks, mu=mu))
    probe = make_sim(*args, gravity=(0, 0, -G))
    probe.add_wall("plane", (0, 0, 0), (0, 0, 1))
    probe.prepare()
    crit = probe.dt_critical
    sim = make_sim(*args, gravity=(0, 0, -G), dt=dt_factor * crit, force_time_step=True)
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    sim.prepare()
    return sim, crit


@pytest.mark.parametrize("mode", ["normal", "tangential"])
def test_critical_time_step_estimate_and_monitor(mode):
    """The estimate is the exact single-contact limit: the normal mode sqrt(kn/m) when
    kr > 3.5, the sticking tangential-rotational mode sqrt(3.5 ks/m) of a sphere otherwise.
    1.5x the estimate blows up and the monitor names step, body and quantity (the energy
    monitor sees it first: the resting sphere gains energy with nothing working on it);
    0.9x stays bounded over 1e5 steps."""
    m = sphere_mass(R, RHO)
    if mode == "normal":
        ks, mu, vlat = KN / 5.0, 0.5, 0.0
        expected = 2.0 / math.sqrt(KN / m)
    else:
        ks, mu, vlat = KN / 1.167, 1e4, 1e-3  # mu so large that the contact sticks
        expected = 2.0 / math.sqrt(3.5 * ks / m)
    unstable, crit = _resting(ks, mu, vlat, 1.5)
    assert crit == pytest.approx(expected, rel=1e-12)
    with pytest.raises(NumericalBlowUp) as err:
        unstable.step(2000)
    e = err.value
    assert e.body == 0 and e.quantity in ("overlap", "speed", "position", "velocity", "energy")
    assert f"step {e.step}" in str(e) and "body 0" in str(e) and "critical" in str(e)
    assert e.step < 2000
    stable, _ = _resting(ks, mu, vlat, 0.9)
    z0 = stable.state.body_position[0, 2]
    for _ in range(10):
        stable.step(10000)
        assert np.isfinite(stable.state.body_position).all()
        assert abs(stable.state.body_position[0, 2] - z0) < 0.01 * R
        assert np.linalg.norm(stable.state.body_velocity[0]) < 0.1


def test_explicit_time_step_above_critical_is_refused():
    sim = make_sim([[0, 0, R]], R, RHO, None, linear(KN), dt=1.0)
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    with pytest.raises(TimeStepTooLarge, match="above the critical time step"):
        sim.prepare()


def test_non_finite_state_is_refused_at_start_and_reported_in_a_run():
    with pytest.raises(ValueError, match="body_velocity of body 0 is not finite"):
        make_sim([[0, 0, 0], [0.1, 0, 0]], R, RHO, [[np.nan, 0, 0], [0, 0, 0]], linear(KN), dt=1e-5)
    sim = make_sim([[0, 0, 0], [0.1, 0, 0]], R, RHO, None, linear(KN), dt=1e-5)
    sim.step(1)
    sim.state.body_velocity[0, 0] = np.nan  # as a blow-up inside a kernel leaves it
    with pytest.raises(NumericalBlowUp, match="body 0 has a non-finite"):
        sim.step(1)
