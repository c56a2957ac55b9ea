"""The ``hertz_mindlin`` contact law against analytic solutions.

Chung & Ooi (2011), "Benchmark tests for verifying discrete element modelling codes at
particle impact level", Granular Matter 13:643-656, tests 1-3, with the materials of their
Table 2 (SI units)::

    test 1, two identical spheres, r = 0.010 m, +-10 m/s (relative speed 20 m/s):
        glass      E = 48 GPa, nu = 0.20, rho = 2800 kg/m^3
        limestone  E = 20 GPa, nu = 0.25, rho = 2500 kg/m^3
    test 2, a sphere on a rigid plane, r = 0.10 m, 0.2 m/s:
        aluminium alloy  E = 70 GPa, nu = 0.30, rho = 2699 kg/m^3
        magnesium alloy  E = 40 GPa, nu = 0.35, rho = 1800 kg/m^3
    test 3, restitution: aluminium oxide, E = 380 GPa, nu = 0.23, rho = 4000 kg/m^3,
        r = 2.5 mm, 3.9 m/s on a rigid plane

Analytic Hertz impact (no damping).  With the effective modulus, radius and mass
(two identical spheres: E* = E / (2 (1 - nu^2)), R* = r/2, m* = m/2; a sphere on a rigid
plane: E* = E / (1 - nu^2), R* = r, m* = m) the relative approach x obeys
``m* x'' = -(4/3) E* sqrt(R*) x^(3/2)``.  Energy conservation,
``m* v^2 / 2 = (8/15) E* sqrt(R*) x^(5/2)`` at the turning point, gives::

    delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5)
    F_max     = (4/3) E* sqrt(R*) delta_max^(3/2)
    t_c       = 2 int_0^delta_max dx / x' = 2 (delta_max / v) int_0^1 (1 - s^(5/2))^(-1/2) ds
              = 2.94396 delta_max / v = 2.8689 (m*^2 / (R* E*^2 v))^(1/5)

(the integral is B(2/5, 1/2) / (5/2) = 1.47198; Chung & Ooi round the last constant to
2.868).  Their Table 3 lists these values: glass 274.1 um, 10697 N, 40.3 us; aluminium alloy
49.7 um, 11370 N, 731.6 us.  Tolerances: 1 % for every benchmark quantity, the issue's
demand; the leapfrog at dt = t_c / 400 is far inside it (about 1e-5 on the peaks and
3e-4 on the duration), so the bound catches a wrong law or a wrong mixing, not round-off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dem_core import SceneBuilder, Simulation

TC_FACTOR = 2.94396  # t_c v / delta_max of an elastic Hertz impact (see the module docstring)
STEPS_PER_CONTACT = 400
G = 9.81  # [m/s^2]


def hertz_impact(E, nu, rho, r, v, wall):
    """(delta_max [m], F_max [N], t_c [s]) of an elastic impact at relative speed v [m/s]."""
    m = rho * 4.0 / 3.0 * math.pi * r**3
    e_star, r_star, m_star = (E / (1 - nu**2), r, m) if wall else (E / (2 * (1 - nu**2)), r / 2, m / 2)
    d = (15 * m_star * v**2 / (16 * e_star * math.sqrt(r_star))) ** 0.4
    return d, 4.0 / 3.0 * e_star * math.sqrt(r_star) * d**1.5, TC_FACTOR * d / v


def _crossing(t, x, k):
    """Time [s] at which x crosses 0 between samples k and k + 1 (linear)."""
    return t[k] + (t[k + 1] - t[k]) * x[k] / (x[k] - x[k + 1])


def _record(sim, overlap, steps):
    """Step until the contact has come and gone; per step: time, overlap [m], |force on
    body 0| [N]."""
    t, d, f = [0.0], [overlap()], [0.0]
    for _ in range(steps):
        sim.step()
        t.append(sim.time)
        d.append(overlap())
        f.append(float(np.linalg.norm(sim.state.body_force[0])))
        if d[-1] < 0.0 < max(d):
            break
    return np.array(t), np.array(d), np.array(f)


def _check_impact(t, d, f, ref):
    on = np.flatnonzero(d > 0.0)
    duration = _crossing(t, d, on[-1]) - _crossing(t, d, on[0] - 1)
    errors = {"delta_max": d.max() / ref[0] - 1, "F_max": f.max() / ref[1] - 1,
              "t_c": duration / ref[2] - 1}
    for name, err in errors.items():
        assert abs(err) < 0.01, (name, errors)
    return errors


def _scenario_text(E, nu, rho, r, v, dt):
    gap = 5.5 * v * dt  # a few steps of free flight before the contact
    return f"""
name: chung_ooi_test_1
groups: [spheres]
time_step: {dt!r}
threads: 1
particles:
  - kind: explicit
    group: spheres
    radius: {r!r}
    density: {rho!r}
    positions: [[0.0, 0.0, 0.0], [{2 * r + gap!r}, 0.0, 0.0]]
    velocities: [[{v / 2!r}, 0.0, 0.0], [{-v / 2!r}, 0.0, 0.0]]
contacts:
  - type: hertz_mindlin
    between: all
    params: {{youngs_modulus: {E!r}, poissons_ratio: {nu!r}, friction_coefficient: 0.35}}
stages:
  - {{name: impact, time: {40 * dt * STEPS_PER_CONTACT!r}}}
"""


@pytest.mark.parametrize("E, nu, rho", [(4.8e10, 0.20, 2800.0), (2.0e10, 0.25, 2500.0)],
                         ids=["glass", "limestone"])
def test_chung_ooi_1_two_spheres(E, nu, rho):
    """Test 1, built through the scenario path: peak overlap, peak force, duration within
    1 % of Hertz theory, and the spheres leave at their approach speed."""
    from dem_core.scenario import load_text, validate
    from dem_core.scenario.run import build

    r, v = 0.010, 20.0
    ref = hertz_impact(E, nu, rho, r, v, wall=False)
    if E == 4.8e10:  # Chung & Ooi's Table 3
        assert ref[0] == pytest.approx(274.1e-6, rel=1e-3) and ref[1] == pytest.approx(10697, rel=1e-3)
        assert ref[2] == pytest.approx(40.3e-6, rel=2e-3)
    data, lines = load_text(_scenario_text(E, nu, rho, r, v, ref[2] / STEPS_PER_CONTACT), "<test 1>")
    sim = build(*validate(data, lines, "<test 1>"), "<test 1>").sim
    sim.record_body_forces = True
    x = sim.state.body_position
    t, d, f = _record(sim, lambda: 2 * r - (x[1, 0] - x[0, 0]), 3 * STEPS_PER_CONTACT)
    _check_impact(t, d, f, ref)
    vel = sim.state.body_velocity
    assert vel[1, 0] - vel[0, 0] == pytest.approx(v, rel=1e-4)


def _sphere_on_plane(E, nu, rho, r, v, e=1.0, dt=None, gravity=(0.0, 0.0, 0.0), z=None, mu=0.0,
                     dashpot="no_tension", vt=0.0):
    b = SceneBuilder()
    b.add_spheres([[0.0, 0.0, r if z is None else z]], r, density=rho, velocity=[[vt, 0.0, -v]])
    sim = Simulation(b.build(), dt=dt, threads=1, gravity=gravity, record_body_forces=True)
    sim.add_contact_model("hertz_mindlin", dict(youngs_modulus=E, poissons_ratio=nu,
                                                friction_coefficient=mu, restitution_coefficient=e,
                                                dashpot=dashpot))
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    return sim


@pytest.mark.parametrize("E, nu, rho", [(7.0e10, 0.30, 2699.0), (4.0e10, 0.35, 1800.0)],
                         ids=["aluminium_alloy", "magnesium_alloy"])
def test_chung_ooi_2_sphere_on_rigid_plane(E, nu, rho):
    """Test 2: the plane is rigid (no wall material given); peaks and duration within 1 %."""
    r, v = 0.10, 0.2
    ref = hertz_impact(E, nu, rho, r, v, wall=True)
    if E == 7.0e10:
        assert ref[0] == pytest.approx(49.7e-6, rel=1e-3) and ref[1] == pytest.approx(11370, rel=1e-3)
        assert ref[2] == pytest.approx(731.6e-6, rel=1e-3)
    dt = ref[2] / STEPS_PER_CONTACT
    sim = _sphere_on_plane(E, nu, rho, r, v, dt=dt, z=r + 5.5 * v * dt)
    x = sim.state.body_position
    t, d, f = _record(sim, lambda: r - x[0, 2], 3 * STEPS_PER_CONTACT)
    _check_impact(t, d, f, ref)
    assert sim.state.body_velocity[0, 2] == pytest.approx(v, rel=1e-4)


@pytest.mark.parametrize("dashpot", ["no_tension", "full"])
@pytest.mark.parametrize("e", [0.9, 0.5, 0.3])
def test_chung_ooi_3_restitution(e, dashpot):
    """Test 3: the rebound speed / impact speed is the requested e within 1 % with either
    dashpot (each gives e exactly in the continuum: the full one by LIGGGHTS's constant, the
    no-tension one by the integrated impact; measured ~3e-4 off at t_c/400)."""
    E, nu, rho, r, v = 3.8e11, 0.23, 4000.0, 0.0025, 3.9
    dt = hertz_impact(E, nu, rho, r, v, wall=True)[2] / STEPS_PER_CONTACT
    sim = _sphere_on_plane(E, nu, rho, r, v, e=e, dt=dt, z=r + 5.5 * v * dt, dashpot=dashpot)
    x = sim.state.body_position
    _record(sim, lambda: r - x[0, 2], 3 * STEPS_PER_CONTACT)
    assert sim.state.body_velocity[0, 2] / v == pytest.approx(e, rel=0.01)


@pytest.mark.parametrize("dashpot", ["no_tension", "full"])
def test_chung_ooi_6_sliding_oblique_impact_impulse(dashpot):
    """Test 6's regime of gross sliding (aluminium oxide sphere on a rigid plane, 3.9 m/s
    normal, tangential 8x that, mu = 0.3, e = 0.5): the sphere slides throughout, so the
    tangential impulse is mu times the normal one, v_t' = v_t - mu (1 + e) v_n and
    omega' = 5 mu (1 + e) v_n / (2 r).  Without tension within 1 %; the full dashpot pulls
    at the end, the friction limit mu max(F_n, 0) sees only the larger push: about 3 %
    high."""
    E, nu, rho, r, vn, mu, e = 3.8e11, 0.23, 4000.0, 0.0025, 3.9, 0.3, 0.5
    vt = 8.0 * vn
    dt = hertz_impact(E, nu, rho, r, vn, wall=True)[2] / STEPS_PER_CONTACT
    sim = _sphere_on_plane(E, nu, rho, r, vn, e=e, dt=dt, z=r + 5.5 * vn * dt, mu=mu,
                           dashpot=dashpot, vt=vt)
    x = sim.state.body_position
    _record(sim, lambda: r - x[0, 2], 3 * STEPS_PER_CONTACT)
    v, w = sim.state.body_velocity[0], sim.state.body_angular_velocity[0]
    assert v[2] / vn == pytest.approx(e, rel=0.01)
    jt = (vt - v[0]) / (mu * (1 + e) * vn)  # tangential impulse over the relation's
    if dashpot == "no_tension":
        assert jt == pytest.approx(1.0, rel=0.01)
        assert w[1] == pytest.approx(2.5 * mu * (1 + e) * vn / r, rel=0.01)
    else:
        assert jt > 1.02


@pytest.mark.parametrize("ratio", [0.5, 0.9, 1.1, 2.0])
def test_sphere_on_incline_rolls_below_and_slides_above_tan_alpha_3_5_mu(ratio):
    """A sphere released on a plane inclined at alpha, tan(alpha) = ratio x 3.5 mu: it
    rolls without slip below the threshold (a = 5/7 g sin alpha, slip v - omega r ~ 0) and
    slides above it (a = g (sin alpha - mu cos alpha), slip growing at
    g (sin alpha - 3.5 mu cos alpha)).  Accelerations from a linear fit over the second half
    of 0.1 s, within 1 % (measured 1e-4); a rolling sphere's slip below 1e-3 of its speed."""
    E, nu, rho, r, mu = 1.0e8, 0.25, 2500.0, 0.01, 0.4
    alpha = math.atan(ratio * 3.5 * mu)
    s, c = math.sin(alpha), math.cos(alpha)
    m = rho * 4.0 / 3.0 * math.pi * r**3
    d0 = (m * G * c / (4.0 / 3.0 * E / (1 - nu**2) * math.sqrt(r))) ** (2.0 / 3.0)  # at rest
    sim = _sphere_on_plane(E, nu, rho, r, 0.0, e=0.5, gravity=(G * s, 0.0, -G * c), z=r - d0, mu=mu)
    sim.step()
    n = int(0.1 / sim.dt)
    st = sim.state
    t, u, slip = np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        sim.step()
        t[k], u[k] = sim.time, st.body_velocity[0, 0]
        slip[k] = u[k] - st.body_angular_velocity[0, 1] * r
    a = np.polyfit(t[n // 2:], u[n // 2:], 1)[0]
    if ratio < 1.0:
        assert a == pytest.approx(5.0 / 7.0 * G * s, rel=0.01)
        assert np.abs(slip[n // 2:]).max() < 1e-3 * u[-1]
    else:
        assert a == pytest.approx(G * (s - mu * c), rel=0.01)
        rate = np.polyfit(t[n // 2:], slip[n // 2:], 1)[0]
        assert rate == pytest.approx(G * (s - 3.5 * mu * c), rel=0.01)
    # the wall kernel reports the contact's stiffness and pressing force (servo walls)
    assert sim.wall_stiffness[0] == pytest.approx(2 * E / (1 - nu**2) * math.sqrt(r * d0), rel=0.01)
    assert -sim.wall_force[0][2] == pytest.approx(m * G * c, rel=0.01)


def test_mixing_rigid_wall_and_time_step_bound():
    """E*, G* mixing (a wall of the particles' material halves E* of the rigid wall), the
    partner material, and stiffness() is the tangent stiffness at max_relative_overlap."""
    from dem_plugins.contact import hertz_mindlin as hm

    E, nu = 7.0e10, 0.3
    G_ = E / (2 * (1 + nu))
    row = hm.pack(hm.Params(youngs_modulus=E, poissons_ratio=nu, friction_coefficient=0.5))
    assert row[hm.C_E] == pytest.approx(E / (2 * (1 - nu**2)), rel=1e-12)
    assert row[hm.C_EW] == pytest.approx(E / (1 - nu**2), rel=1e-12)
    assert row[hm.C_G] == pytest.approx(G_ / (2 * (2 - nu)), rel=1e-12)
    same = hm.pack(hm.Params(youngs_modulus=E, poissons_ratio=nu, friction_coefficient=0.5,
                             wall_youngs_modulus=E, wall_poissons_ratio=nu))
    assert same[hm.C_EW] == pytest.approx(row[hm.C_E], rel=1e-12)
    mixed = hm.pack(hm.Params(youngs_modulus=E, poissons_ratio=nu, friction_coefficient=0.5,
                              partner_youngs_modulus=2 * E, partner_poissons_ratio=0.2))
    assert mixed[hm.C_E] == pytest.approx(1 / ((1 - nu**2) / E + (1 - 0.04) / (2 * E)), rel=1e-12)
    r1, r2 = 0.01, 0.02
    kn, kt, _, _ = hm.stiffness(row, r1, r2)
    rs = r1 * r2 / (r1 + r2)
    assert kn == pytest.approx(2 * row[hm.C_E] * math.sqrt(rs * 0.05 * r1), rel=1e-12)
    assert kt == pytest.approx(8 * row[hm.C_G] * math.sqrt(rs * 0.05 * r1), rel=1e-12)
    assert hm.stiffness(row, r1, None)[0] == pytest.approx(2 * row[hm.C_EW] * math.sqrt(r1 * 0.05 * r1))
    with pytest.raises(ValueError, match="wall_poissons_ratio"):
        hm.Params(youngs_modulus=E, poissons_ratio=nu, friction_coefficient=0.5, wall_youngs_modulus=E)
