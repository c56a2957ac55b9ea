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


# ------------------------------------------------------- the dashpot's two modes
def _wall_impact(e, mode, dt, shift=0.0, v=(0.0, 0.0, -0.3), mu=0.0, forces=None):
    """One sphere-plane impact; returns the sphere's velocity and spin after it."""
    p = linear(KN, mu=mu, e=e)
    p["dashpot"] = mode
    sim = make_sim([[0, 0, R + 1e-7 + shift]], R, RHO, [list(v)], p, dt=dt, force_time_step=True)
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    seen = False
    for _ in range(100000):
        sim.step()
        if sim.n_contacts > 0:
            seen = True
            if forces is not None:
                forces.append(float(sim.wall_force[0, 2]))
        elif seen:
            return sim.state.body_velocity[0].copy(), sim.state.body_angular_velocity[0].copy()
    raise AssertionError("the impact did not end")


def test_no_tension_restitution_matches_the_equation_of_motion():
    """The closed form of e(zeta) with a force held >= 0 against the impact integrated
    (scipy, rtol 1e-10) to the moment the force reaches zero, under- and overdamped."""
    from scipy.integrate import solve_ivp

    from dem_core.dashpot import linear_damping_ratio as damping_ratio
    from dem_core.dashpot import no_tension_restitution

    for z in (0.05, 0.3, 0.7, 0.999, 1.0, 1.3, 4.0):
        def rhs(t, y, z=z):
            return [y[1], -y[0] - 2.0 * z * y[1]]

        def released(t, y, z=z):  # k u + c u' = 0 while separating
            return y[0] + 2.0 * z * y[1]
        released.terminal, released.direction = True, -1
        sol = solve_ivp(rhs, (0.0, 50.0), [0.0, 1.0], events=released, rtol=1e-10, atol=1e-12)
        e_ode = -sol.y_events[0][0][1]
        assert no_tension_restitution(z) == pytest.approx(e_ode, rel=1e-7), z
    for e in (0.9, 0.5, 0.3, 0.135, 0.05, 1e-4):  # the inverse, both sides of zeta = 1
        assert no_tension_restitution(damping_ratio(e, "no_tension")) == pytest.approx(e, rel=1e-9)
    assert damping_ratio(0.3, "no_tension") == pytest.approx(0.4972, abs=1e-4)
    assert damping_ratio(0.3, "full") == pytest.approx(0.3579, abs=1e-4)


@pytest.mark.parametrize("mode", ["no_tension", "full"])
@pytest.mark.parametrize("e", [0.1, 0.3, 0.8])
def test_restitution_converges_to_the_requested_e_at_first_order(mode, e):
    """Averaged over where the first touch falls between two steps, e is the requested
    one as dt -> 0, the error of first order in omega dt: within 1 % at dt = 0.002 x
    2/omega, and at least 2.5 times smaller than at 0.01 x 2/omega (first order: 5x)
    unless already below 0.1 %."""
    omega = math.sqrt(KN / sphere_mass(R, RHO))
    err = {}
    for f in (0.002, 0.01):
        dt = f * 2.0 / omega
        reb = [_wall_impact(e, mode, dt, shift=ph * 0.3 * dt)[0][2] / 0.3
               for ph in np.linspace(0.0, 1.0, 8, endpoint=False)]
        err[f] = abs(np.mean(reb) / e - 1.0)
    assert err[0.002] <= 0.01
    assert err[0.002] <= max(err[0.01] / 2.5, 1e-3)


def test_a_no_tension_dashpot_never_pulls_and_a_full_one_does():
    dt = 0.005 * 2.0 / math.sqrt(KN / sphere_mass(R, RHO))
    pulled = {}
    for mode in ("no_tension", "full"):
        f = []
        _wall_impact(0.3, mode, dt, forces=f)
        pulled[mode] = max(f)  # the force on the wall along +z: > 0 when the sphere pulls it
    assert pulled["no_tension"] <= 0.0
    assert pulled["full"] > 0.0


def test_oblique_sliding_impact_follows_the_impulse_relations_without_tension():
    """A sphere sliding through an oblique impact on a plane (v_t = 8 v_n, mu = 0.3,
    e = 0.5: v_t > 3.5 mu (1 + e) v_n, so it never rolls): the tangential impulse is mu
    times the normal one, v_t' = v_t - mu (1 + e) v_n and omega' = 5 mu (1 + e) v_n / (2 R)
    (Chung & Ooi's test 6 regime of gross sliding).  With the no-tension dashpot within
    1 % (the tangential spring sticks for the first t_s = mu c / (k_t v_t / v_n - mu k_n)
    = 0.023 / omega of the contact, which costs c t_s / (3 m) = 0.4 % of the impulse).
    The full dashpot pulls at the end of the contact: the net normal impulse is still
    m (1 + e) v_n, but the friction limit mu max(F_n, 0) sees only the push, which is
    larger, so the tangential impulse is 3 % above the relation."""
    vn, vt, mu, e = 0.3, 2.4, 0.3, 0.5  # peak overlap 1 % of R: the lever arm R - d/2 ~ R
    dt = 0.002 * 2.0 / math.sqrt(KN / sphere_mass(R, RHO))
    v, w = _wall_impact(e, "no_tension", dt, v=(vt, 0.0, -vn), mu=mu)
    assert v[2] == pytest.approx(e * vn, rel=0.01)
    assert vt - v[0] == pytest.approx(mu * (1 + e) * vn, rel=0.01)
    assert w[1] == pytest.approx(2.5 * mu * (1 + e) * vn / R, rel=0.01)
    v, w = _wall_impact(e, "full", dt, v=(vt, 0.0, -vn), mu=mu)
    assert v[2] == pytest.approx(e * vn, rel=0.01)  # the normal rebound is right...
    assert (vt - v[0]) / (mu * (1 + e) * vn) > 1.02  # ...the friction impulse too large


def test_a_frictionless_oblique_impact_keeps_its_tangential_velocity_and_no_spin():
    """mu = 0 on the same oblique impact: the law carries no tangential spring (its history
    stays zero), so the tangential velocity comes out as it went in, the sphere does not
    spin (both to round-off), and the normal rebound is e as with friction; and two
    spheres grazing each other (the pair kernel) keep no spring either."""
    vn, vt, e = 0.3, 2.4, 0.5
    dt = 0.002 * 2.0 / math.sqrt(KN / sphere_mass(R, RHO))
    v, w = _wall_impact(e, "no_tension", dt, v=(vt, 0.0, -vn), mu=0.0)
    # no tangential force: v_t and the spin change by round-off of the normal force's
    # direction at most (a millionth of a millionth of the impact's scale)
    assert abs(v[0] - vt) <= 1e-12 * vt and abs(v[1]) <= 1e-12 * vt
    assert np.abs(w).max() <= 1e-12 * vt / R
    assert v[2] == pytest.approx(e * vn, rel=0.01)
    sim = make_sim([[0, 0, 0], [2 * R - 1e-4, 0.0, 0.0]], R, RHO,
                   [[0, 0, 0], [0, 0.5, 0]], linear(KN, mu=0.0, e=e), dt=dt)
    for _ in range(20):
        sim.step()
        assert sim.n_contacts == 1
        _, _, hist = sim.particle_pairs()
        assert np.all(hist[:, :3] == 0.0)  # the law writes the constant 0: exact anywhere
    # (no tangential force: spin only from round-off of r x F with F along n)
    assert np.abs(sim.state.body_angular_velocity).max() < 1e-12 * 0.5 / R


@pytest.mark.parametrize("mode", ["no_tension", "full"])
@pytest.mark.parametrize("e", [0.1, 0.5, 0.9])
def test_restitution_tolerance_picks_a_time_step_that_holds_every_impact_within_it(mode, e):
    """restitution_tolerance = 1 %: the automatic step is at most tol e / (1.5 (1 - e))
    of 2/omega, and there every impact (eight start phases, mean and spread) rebounds
    within 1 % of e."""
    tol = 0.01
    omega = math.sqrt(KN / sphere_mass(R, RHO))
    p = linear(KN, mu=0.0, e=e)
    p.update(dashpot=mode, restitution_tolerance=tol)
    sim = make_sim([[0, 0, R + 1e-7]], R, RHO, [[0, 0, -0.3]], p)
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    sim.prepare()
    dt = sim.dt
    assert dt <= tol * e / (1.5 * (1 - e)) * 2.0 / omega * (1 + 1e-12)
    free = make_sim([[0, 0, R + 1e-7]], R, RHO, [[0, 0, -0.3]], linear(KN, mu=0.0, e=e))
    free.add_wall("plane", (0, 0, 0), (0, 0, 1))
    free.prepare()
    assert dt < free.dt  # the rule, not the stability bound, set it
    err = np.array([_wall_impact(e, mode, dt, shift=ph * 0.3 * dt)[0][2] / 0.3 / e - 1.0
                    for ph in np.linspace(0.0, 1.0, 8, endpoint=False)])
    assert abs(err.mean()) + err.std() <= tol


def test_an_explicit_step_above_the_restitution_rule_is_warned_of():
    p = linear(KN, mu=0.0, e=0.5)
    p["restitution_tolerance"] = 0.01
    sim = make_sim([[0, 0, R + 1e-7]], R, RHO, [[0, 0, -0.3]], p, dt=1e-5)
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    with pytest.warns(UserWarning, match="restitution_tolerance"):
        sim.prepare()


def test_sphere_orientations_left_out_change_nothing_else():
    """``sim.sphere_orientation = False`` (nothing reads a single sphere's orientation):
    the orientations stay as they were, and every position, velocity and spin of a
    spinning, colliding pair is bit for bit that of the run that integrates them."""
    runs = []
    for flag in (True, False):
        sim = make_sim([[0, 0, 0], [2 * R - 1e-4, 0.003, 0.0]], R, RHO,
                       [[0.1, 0, 0], [-0.1, 0.2, 0]], linear(KN, mu=0.4, e=0.5))
        sim.state.body_angular_momentum[0] = (0.0, 0.0, 1e-6)
        sim.state.refresh_particles()
        sim.sphere_orientation = flag
        sim.step(300)
        runs.append(sim.state)
    on, off = runs
    assert np.any(on.body_orientation[:, 0] != 1.0)  # they did turn
    assert np.all(off.body_orientation == np.array([1.0, 0.0, 0.0, 0.0]))
    for name in ("body_position", "body_velocity", "body_angular_velocity"):
        np.testing.assert_array_equal(getattr(on, name), getattr(off, name))
