"""The energy account (:mod:`dem_core.energy`): each term against its analytic value, and
the balance closing on impacts, sliding, moving walls, constraints, clumps and the
membrane, the closer the smaller the time step (second order for the linear law).

Tolerances: the balance of a run is its largest |balance| over the largest energy that went
through the scene; at the safety factors used here (0.2 and 0.05 of critical) it is
measured at 0.03 % to 0.9 % and falls 4x to 25x per 4x smaller step.  The bars below
are 1 % and a fall of at least 3x."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dem_core.simulation import Simulation
from dem_core.state import SceneBuilder

R, RHO = 0.01, 2500.0
M = RHO * 4.0 / 3.0 * math.pi * R**3
LINEAR = dict(normal_stiffness=1.0e5, shear_stiffness=8.0e4)
HERTZ = dict(youngs_modulus=1.0e8, poissons_ratio=0.25)


def _run(sim, duration, every=1):
    """Step for ``duration`` [s]; (the account at the end, largest |balance| seen [J])."""
    sim.prepare()
    worst = 0.0
    for k in range(int(duration / sim.dt)):
        sim.step()
        if k % every == 0:
            worst = max(worst, abs(sim.energy()["balance"]))
    e = sim.energy()
    return e, max(worst, abs(e["balance"]))


def _impact(law, sf, e=1.0, mu=0.0, vt=0.0, dashpot="no_tension"):
    b = SceneBuilder()
    b.add_spheres([[0, 0, 0], [2 * R + 1e-4, 0, 0]], R, density=RHO,
                  velocity=[[0.5, vt, 0], [-0.5, -vt, 0]])
    sim = Simulation(b.build(), threads=1, safety_factor=sf, track_energy=True)
    sim.add_contact_model(law, dict(LINEAR if law == "linear_elastic" else HERTZ, friction_coefficient=mu,
                                    restitution_coefficient=e, dashpot=dashpot))
    return sim


@pytest.mark.parametrize("law", ["linear_elastic", "hertz_mindlin"])
@pytest.mark.parametrize("e, dashpot", [(1.0, "no_tension"), (0.5, "no_tension"), (0.5, "full")])
def test_impact_balance_closes_and_shrinks_with_the_step(law, e, dashpot):
    """Head-on impact: what the dashpot dissipated is the kinetic energy lost, and the
    balance is within 1 % of the impact's energy at all times, falling with dt.  The full
    dashpot's tensile force vanishes within the step the contact ends, and the account
    sees only half of that step's dashpot work: a first-order error (measured 2.8 % and
    0.5 % for the linear law), within 3 % at 0.2 of critical and 1 % at 0.05."""
    tol = 0.03 if dashpot == "full" else 0.01
    errs = []
    for sf in (0.2, 0.05):
        sim = _impact(law, sf, e, dashpot=dashpot)
        ke0 = sim.state.kinetic_energy()
        acct, worst = _run(sim, 0.01)
        assert acct["complete"] and acct["missing"] == []
        assert abs(acct["strain_contacts"]) < 1e-12 * ke0  # apart again
        lost = ke0 - acct["kinetic"]
        assert acct["dissipated_dashpot"] == pytest.approx(lost, abs=tol * ke0)
        # head-on, frictionless, no gravity: nothing else at work (round-off at most)
        assert abs(acct["dissipated_friction"]) < 1e-12 * ke0 and abs(acct["work_gravity"]) < 1e-12 * ke0
        errs.append(worst / acct["scale"])
        assert acct["scale"] == pytest.approx(ke0, rel=1e-3)
    assert errs[0] < tol and errs[1] < 0.01
    assert errs[1] < errs[0] / 3.0


@pytest.mark.parametrize("vt, mu", [(0.2, 0.3), (0.05, 0.3)], ids=["sliding", "rolling_in"])
def test_oblique_impact_with_friction_closes_for_the_linear_law(vt, mu):
    errs = []
    for sf in (0.2, 0.05):
        acct, worst = _run(_impact("linear_elastic", sf, 1.0, mu, vt), 0.01)
        assert acct["dissipated_friction"] > 0.0
        errs.append(worst / acct["scale"])
    assert errs[0] < 0.01 and errs[1] < errs[0] / 3.0


def test_hertz_mindlin_tangential_spring_is_not_conservative_and_the_balance_says_so():
    """The no-slip Mindlin spring's stiffness follows the overlap, so its energy
    ``|F_t|^2 / 2 k_t`` changes with no work done: an oblique impact's balance stays near
    1 % whatever the step (a property of the law, not of the integration)."""
    errs = [_run(_impact("hertz_mindlin", sf, 1.0, 0.3, 0.2), 0.01) for sf in (0.05, 0.0125)]
    rel = [w / a["scale"] for a, w in errs]
    assert 3e-3 < rel[1] < 0.02
    assert rel[1] > 0.5 * rel[0]  # it does not fall with dt


def test_sliding_and_rolling_down_an_incline_matches_the_analytic_friction_work():
    """A sphere on a plane inclined at 60 degrees with mu = 0.3 (tan alpha > 3.5 mu: it
    slides while it rolls): the slip speed grows at g (sin a - 3.5 mu cos a), so friction
    dissipates mu m g cos a x g (sin a - 3.5 mu cos a) t^2 / 2; gravity's work is
    m g sin a times the distance."""
    a, mu, g, t_end = math.radians(60.0), 0.3, 9.81, 0.3
    b = SceneBuilder()
    b.add_spheres([[0, 0, R]], R, density=RHO)
    sim = Simulation(b.build(), threads=1, safety_factor=0.1, track_energy=True,
                     gravity=(g * math.sin(a), 0.0, -g * math.cos(a)))
    sim.add_contact_model("linear_elastic", dict(LINEAR, friction_coefficient=mu))
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    acct, worst = _run(sim, t_end, every=10)
    t = sim.time
    friction = mu * M * g * math.cos(a) * 0.5 * g * (math.sin(a) - 3.5 * mu * math.cos(a)) * t**2
    assert acct["dissipated_friction"] == pytest.approx(friction, rel=0.01)
    assert acct["work_gravity"] == pytest.approx(M * g * math.sin(a) * sim.state.position[0, 0], rel=1e-3)
    assert worst / acct["scale"] < 1e-3


def test_damped_drop_on_a_plane_balances_gravity_against_damping_and_dashpot():
    b = SceneBuilder()
    b.add_spheres([[0, 0, 0.05]], R, density=RHO)
    errs = []
    for sf in (0.2, 0.05):
        sim = Simulation(b.build(), threads=1, safety_factor=sf, gravity=(0, 0, -9.81),
                         local_damping=0.3, track_energy=True)
        sim.add_contact_model("linear_elastic", dict(LINEAR, friction_coefficient=0.3,
                                                     restitution_coefficient=0.5))
        sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
        acct, worst = _run(sim, 0.4, every=5)
        drop = 0.05 - sim.state.position[0, 2]
        assert acct["work_gravity"] == pytest.approx(M * 9.81 * drop, rel=1e-3)
        assert acct["dissipated_damping"] > 0.3 * acct["work_gravity"]  # damping took its share
        assert acct["kinetic"] < 1e-6 * acct["work_gravity"]  # at rest
        errs.append(worst / acct["scale"])
    assert errs[0] < 0.01 and errs[1] < errs[0] / 3.0


def test_a_moving_wall_does_the_work_the_contact_stores():
    """A plate pushed down at 5 cm/s onto a sphere resting on a floor: the wall's work is
    what the two contacts store (k/2 per contact, in series) plus the dashpots' share."""
    b = SceneBuilder()
    b.add_spheres([[0, 0, R]], R, density=RHO)
    sim = Simulation(b.build(), threads=1, safety_factor=0.05, track_energy=True)
    sim.add_contact_model("linear_elastic", dict(LINEAR, friction_coefficient=0.3,
                                                 restitution_coefficient=0.5))
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    sim.add_wall("plane", (0, 0, 2 * R + 0.002), (0, 0, -1), velocity=(0, 0, -0.05))
    acct, worst = _run(sim, 0.05, every=5)
    squeeze = 0.05 * sim.time - 0.002  # total overlap of the two contacts
    assert acct["strain_contacts"] == pytest.approx(2 * 0.5 * 1e5 * (squeeze / 2) ** 2, rel=0.01)
    assert acct["work_walls"] == pytest.approx(acct["strain_contacts"] + acct["dissipated_dashpot"]
                                               + acct["kinetic"], rel=1e-3)
    assert worst / acct["scale"] < 0.01


def test_a_prescribed_body_does_work_through_its_constraint():
    """A sphere driven at 0.3 m/s pushes a free one away: the constraint's work is the
    free sphere's kinetic energy plus the dashpot's loss."""
    b = SceneBuilder()
    b.add_spheres([[0, 0, 0], [2 * R + 1e-3, 0, 0]], R, density=RHO, velocity=[[0.3, 0, 0], [0, 0, 0]])
    st = b.build()
    st.set_fixed([0], velocity=(0.3, 0.0, 0.0))
    sim = Simulation(st, threads=1, safety_factor=0.05, track_energy=True)
    sim.add_contact_model("linear_elastic", dict(LINEAR, friction_coefficient=0.3,
                                                 restitution_coefficient=0.5))
    acct, worst = _run(sim, 0.02)
    v_free = sim.state.velocity[1, 0]
    assert v_free > 0.3  # it was pushed off
    assert acct["work_constraints"] == pytest.approx(
        acct["kinetic"] - 0.5 * M * 0.3**2 + acct["dissipated_dashpot"], rel=1e-3)
    assert worst / acct["scale"] < 0.01


def test_tumbling_clumps_balance_to_second_order():
    r = 0.005
    off = np.array([[-0.006, 0, 0], [0.006, 0, 0], [0, 0.005, 0.002]])
    m = RHO * 3 * 4 / 3 * math.pi * r**3
    q = np.array([math.cos(0.3), math.sin(0.3) * 0.6, math.sin(0.3) * 0.8, 0.0])
    errs = []
    for sf in (0.2, 0.05):
        b = SceneBuilder()
        b.add_bodies([[0, 0, 0.02], [0.001, 0.0005, 0.04]], [q, q], off, [r, r, r], m,
                     np.array([4e-5, 5e-5, 6e-5]) * m, velocity=[[0.2, 0, 0], [0, 0.1, -0.2]],
                     angular_velocity=[[5, 0, 3], [0, -4, 1]])
        sim = Simulation(b.build(), threads=1, safety_factor=sf, gravity=(0, 0, -9.81), track_energy=True)
        sim.add_contact_model("linear_elastic", dict(LINEAR, friction_coefficient=0.5,
                                                     restitution_coefficient=0.6))
        sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
        acct, worst = _run(sim, 0.3, every=5)
        assert acct["dissipated_friction"] > 0 and acct["dissipated_dashpot"] > 0
        errs.append(worst / acct["scale"])
    assert errs[0] < 0.01 and errs[1] < errs[0] / 3.0


def test_the_account_is_off_unless_asked_and_names_what_it_cannot_see():
    from dem_plugins.contact.linear_elastic import LinearElastic

    b = SceneBuilder()
    b.add_spheres([[0, 0, 0], [2 * R + 1e-4, 0, 0]], R, density=RHO, velocity=[[0.5, 0, 0], [-0.5, 0, 0]])
    sim = Simulation(b.build(), threads=1)
    sim.add_contact_model("linear_elastic", dict(LINEAR, friction_coefficient=0.3))
    sim.step(10)
    assert sim.contact_stats.shape[1] == 4 and sim.energy_account.shape == (0,)
    with pytest.raises(RuntimeError, match="track_energy=True"):
        sim.energy()
    sim.account_energy()  # on a running scene
    sim.step(200)
    assert sim.energy()["complete"] and abs(sim.energy()["balance_error"]) < 0.01

    blind = type("Blind", (LinearElastic,), {"accounts_energy": False, "name": "blind"})
    b2 = SceneBuilder()
    b2.add_spheres([[0, 0, 0]], R, density=RHO)
    sim2 = Simulation(b2.build(), threads=1, dt=1e-5, track_energy=True)
    sim2.add_contact_model(blind, dict(LINEAR, friction_coefficient=0.3))
    sim2.add_hook("post_force", lambda s: None)
    sim2.step(2)
    acct = sim2.energy()
    assert not acct["complete"]
    assert any("'blind'" in m for m in acct["missing"]) and any("post_force" in m for m in acct["missing"])


def test_the_account_survives_a_checkpoint_bit_for_bit(tmp_path):
    import h5py

    from dem_core.io.checkpoint import read_simulation, write_simulation

    def scene():
        sim = _impact("linear_elastic", 0.1, 0.5, 0.3, 0.2)
        sim.prepare()
        return sim

    a = scene()
    a.step(150)
    with h5py.File(tmp_path / "c.h5", "w") as f:
        write_simulation(f, a)
    a.step(150)
    b = scene()
    with h5py.File(tmp_path / "c.h5", "r") as f:
        read_simulation(f, b)
    b.step(150)
    ea, eb = a.energy(), b.energy()
    for k in ("kinetic", "dissipated_dashpot", "dissipated_friction", "balance"):
        assert ea[k] == eb[k]


def test_a_scenario_records_the_account(tmp_path):
    from pathlib import Path

    from dem_core.runner import run_scenario

    scenario = Path(__file__).resolve().parents[1] / "scenarios" / "two_sphere_impact.yaml"
    res = run_scenario(scenario, tmp_path / "run",
                       overrides=["outputs.energy=true", "contacts.0.params.restitution_coefficient=0.5"],
                       progress=False)
    assert res.status == "completed"
    import h5py

    with h5py.File(tmp_path / "run" / "results.h5", "r") as f:
        ts = f["time_series"]
        assert ts["energy_kinetic"].attrs["units"] == "J"
        assert ts["energy_dissipated_dashpot"][-1] > 0.0
        err = float(f["results/energy_balance_error"][()])
        assert 0.0 <= err < 0.01 and f["results/energy_account_complete"][()] == 1.0
        assert len(ts["energy_balance"]) == len(ts["step"])


def test_the_account_on_two_threads_is_the_same():
    """On two threads the account is the same physics: both laws in one scene
    (hertz_mindlin between the second group's spheres, linear_elastic for the rest), each
    term within 1 % of the energy through the scene of the one-thread run, and both
    balances within 1 %.  (The threads sum forces in another order, and a settling pile
    is chaotic, so the runs are compared by their energies, not bit for bit.)"""
    out = []
    for threads in (1, 2):
        b = SceneBuilder()
        rng = np.random.default_rng(4)
        xy = rng.uniform(-0.002, 0.002, (12, 2))  # a loose column, 0.1 mm gaps
        b.add_spheres(np.c_[xy, 0.0051 + 0.0101 * np.arange(12)], R * 0.5, density=RHO,
                      group=[0] * 6 + [1] * 6)
        sim = Simulation(b.build(), threads=threads, gravity=(0, 0, -9.81), local_damping=0.1,
                         safety_factor=0.1, track_energy=True)
        sim.add_contact_model("linear_elastic", dict(LINEAR, friction_coefficient=0.4,
                                                     restitution_coefficient=0.5))
        sim.add_contact_model("hertz_mindlin", dict(HERTZ, friction_coefficient=0.4,
                                                    restitution_coefficient=0.5), between=[(1, 1)])
        sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
        sim.add_wall("cylinder", (0, 0, 0), (0, 0, 1), radius=0.012)
        hertz = 0
        for _ in range(30):
            sim.step(100)
            g = sim.state.group[sim.contact_forces()["contact_pairs"]]
            hertz = max(hertz, int(np.sum(g.min(axis=1) == 1)))
        assert hertz > 0  # both laws at work
        out.append(sim.energy())
    a, b2 = out
    assert a["complete"] and a["dissipated_friction"] > 0 and a["dissipated_dashpot"] > 0
    for k in ("kinetic", "work_gravity", "dissipated_friction", "dissipated_dashpot", "dissipated_damping"):
        assert b2[k] == pytest.approx(a[k], abs=0.01 * a["scale"])
    assert abs(a["balance_error"]) < 0.01 and abs(b2["balance_error"]) < 0.01
