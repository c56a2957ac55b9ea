"""The critical step of a clump's contact (a bound on its exact single-contact mode) and
selective mass scaling (``dem_core.mass_scaling``): what it scales, what it keeps, and
its scenario key."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest
import yaml
from conftest import linear, make_sim, sphere_mass

from dem_core import SceneBuilder, Simulation
from dem_core.cli import main
from dem_core.errors import EXIT_BAD_INPUT, EXIT_OK
from dem_core.mass_scaling import MassScaling, real_masses, report
from dem_core.state import State
from dem_core.timestep import pair_mode, point_compliance


def _one_pebble(o, r, inertia, m=1.0):
    b = SceneBuilder()
    b.add_bodies([[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0, 0.0]], [o], [r], mass=m,
                 principal_inertia=inertia)
    return b.build()


def _exact_wall_mode(o, r, inertia, m, kn, kt, n_normals=40000):
    """Largest omega^2 of one contact against a wall, over the contact normals: the
    eigenvalue of K^1/2 W K^1/2, W the contact point's compliance (translation and the
    rotation about every principal axis with its own moment), K = kn nn + kt (1 - nn)."""
    n = np.random.default_rng(0).normal(size=(n_normals, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    p = np.asarray(o) + r * n
    x = np.zeros((n_normals, 3, 3))
    x[:, 0, 1], x[:, 0, 2], x[:, 1, 2] = -p[:, 2], p[:, 1], -p[:, 0]
    x[:, 1, 0], x[:, 2, 0], x[:, 2, 1] = p[:, 2], -p[:, 1], p[:, 0]
    w = np.eye(3) / m + np.einsum("nji,j,njk->nik", x, 1.0 / np.asarray(inertia), x)
    kh = math.sqrt(kt) * np.eye(3) + (math.sqrt(kn) - math.sqrt(kt)) * np.einsum(
        "ni,nj->nij", n, n)
    return float(np.linalg.eigvalsh(kh @ w @ kh)[:, 2].max())


@pytest.mark.parametrize("o, r, inertia", [
    ((2.0, 0.0, 0.0), 0.5, (0.2, 1.5, 1.5)),     # the tip of a rod
    ((1.0, 0.5, 0.0), 0.4, (0.3, 0.5, 0.7)),     # the edge of a flat clast
    ((0.3, 0.1, 0.05), 0.6, (0.25, 0.3, 0.33)),  # a big pebble near the centre
])
@pytest.mark.parametrize("kr", [1.0, 1.5, 3.0])
def test_a_clump_contacts_bound_is_above_its_exact_mode_and_close_to_it(o, r, inertia, kr):
    """The bound (dem_core.timestep.pair_mode) is never below the exact mode (a step
    from it is stable) and within 1.7x of it in omega^2 (1.3x in the step); the former
    estimate, (|o| + r)^2 / I_min and the normal force through the centre, was up to 6x
    above it at a rod's tip and 0.73x of it (unstable) at a flat clast's edge for kr = 3."""
    st = _one_pebble(o, r, inertia)
    kn, kt = 1.0, 1.0 / kr
    p, c, e = point_compliance(st)
    bound = float(pair_mode(np.array([kn]), np.array([kt]), p, c, e)[0])
    exact = _exact_wall_mode(o, r, inertia, 1.0, kn, kt)
    assert bound >= exact * (1 - 1e-9)
    assert bound <= 1.7 * exact


def test_for_spheres_the_bound_is_the_classical_normal_and_sticking_modes():
    rho, ri, rj = 2500.0, 0.01, 0.004
    b = SceneBuilder()
    b.add_spheres([[0, 0, 0], [0.1, 0, 0]], [ri, rj], density=rho)
    st = b.build()
    p, c, e = point_compliance(st)
    assert np.all(c == 0.0)
    mi, mj = sphere_mass(ri, rho), sphere_mass(rj, rho)
    kn, kt = 1e5, 4e4
    w = pair_mode(np.array([kn]), np.array([kt]), p[:1] + p[1:], c[:1] + c[1:], e[:1] + e[1:])
    classical = max(kn * (1 / mi + 1 / mj), kt * (1 / mi + 1 / mj + 2.5 / mi + 2.5 / mj))
    assert float(w[0]) == pytest.approx(classical, rel=1e-12)


def _two_sizes(gain=None, groups=None, n_small=10):
    """60 spheres on a grid, the first n_small half the others' radius, in two groups
    (small 0)."""
    pos = 0.01 * np.stack(np.meshgrid(np.arange(5), np.arange(4), np.arange(3),
                                      indexing="ij"), -1).reshape(-1, 3) + 0.005
    small = np.arange(60) < n_small
    b = SceneBuilder()
    b.add_spheres(pos, np.where(small, 0.002, 0.004), density=2600.0,
                  group=np.where(small, 0, 1))
    sim = Simulation(b.build(), gravity=(0.0, 0.0, -9.81))
    if gain is not None:
        sim.mass_scaling = MassScaling(gain, groups)
    sim.add_contact_model("linear_elastic", {"effective_modulus": 1e8, "stiffness_ratio": 1.5,
                                             "friction_coefficient": 0.5})
    sim.prepare()
    return sim


@pytest.mark.parametrize("gain", [1.5, 2.0, 3.0])
def test_mass_scaling_lengthens_the_step_by_the_gain_and_reports_what_it_added(gain):
    real = _two_sizes()
    sim = _two_sizes(gain)
    st = sim.state
    assert sim.dt_critical == pytest.approx(gain * real.dt_critical, rel=1e-6)
    assert sim.dt == pytest.approx(gain * real.dt, rel=1e-6)
    rep = report(sim)
    assert rep["time_step_gain"] == pytest.approx(gain, rel=1e-6)
    # the small spheres, four times as fast (k ~ r, m ~ r^3), take the largest factor
    assert np.all(st.body_mass_scale[:10] == pytest.approx(rep["max_factor"]))
    assert rep["max_factor"] == pytest.approx(gain**2, rel=1e-6)
    real_mass = st.body_mass / st.body_mass_scale
    np.testing.assert_allclose(real_mass, real.state.body_mass, rtol=1e-14)
    np.testing.assert_allclose(st.body_inertia / st.body_mass_scale[:, None],
                               real.state.body_inertia, rtol=1e-14)
    assert rep["added_mass_fraction"] == pytest.approx(
        (st.body_mass.sum() - real_mass.sum()) / real_mass.sum(), rel=1e-12)
    assert rep["bodies"] == float(np.sum(st.body_mass_scale > 1.0))
    before = st.body_mass.copy(), st.body_inertia.copy(), st.inv_mass.copy()
    with real_masses(st):  # the real masses inside, the scaled ones back bit for bit
        np.testing.assert_allclose(st.body_mass, real.state.body_mass, rtol=1e-14)
        np.testing.assert_allclose(st.inv_mass, real.state.inv_mass, rtol=1e-14)
    for a, b in zip(before, (st.body_mass, st.body_inertia, st.inv_mass), strict=True):
        np.testing.assert_array_equal(a, b)


def test_mass_scaling_of_one_group_leaves_the_others_bit_for_bit():
    real = _two_sizes()
    sim = _two_sizes(3.0, groups=(0,))
    np.testing.assert_array_equal(sim.state.body_mass[10:], real.state.body_mass[10:])
    np.testing.assert_array_equal(sim.state.body_inertia[10:], real.state.body_inertia[10:])
    assert np.all(sim.state.body_mass_scale[:10] > 1.0)
    # the large spheres now hold the step: twice the radius, k ~ r and m ~ r^3, so their
    # own step is twice the small ones' real step, and the gain reached is 2, not 3; the
    # small ones are made no heavier than that needs (4x, not 9x)
    assert report(sim)["time_step_gain"] == pytest.approx(2.0, rel=1e-6)
    assert sim.dt_critical == pytest.approx(2.0 * real.dt_critical, rel=1e-6)
    assert report(sim)["max_factor"] == pytest.approx(4.0, rel=1e-6)


def test_a_scaled_sphere_falls_with_g_and_rebounds_with_its_restitution():
    """Gravity acts on the scaled mass, so a free fall is unchanged; the dashpot is set
    from the contact's (scaled) masses, so an impact (without gravity) keeps its
    restitution; it lasts sqrt(factor) times longer (pi sqrt(m/k)) and as many steps."""
    r, rho, kn, e = 0.005, 2500.0, 1e5, 0.5
    out = {}
    for gain in (None, 2.0):
        # touching at the start: both impacts begin at the same phase of their steps
        sim = make_sim([[0.0, 0.0, r], [0.3, 0.0, 0.5]], [r, 0.01], rho,
                       [[0.0, 0.0, -1.0], [0.0, 0.0, 0.0]], linear(kn, e=e))
        sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
        if gain is not None:  # the small sphere (8x lighter) holds the step
            sim.mass_scaling = MassScaling(gain)
        sim.prepare()
        v0, touched, left = None, None, None
        while left is None and sim.time < 0.2:
            sim.step(1)
            z, vz = sim.state.body_position[0, 2], sim.state.body_velocity[0, 2]
            if touched is None and z < r:
                touched, v0 = sim.step_count, -1.0
            elif touched is not None and z > r:
                left, v1 = sim.step_count, vz
        sim.gravity[:] = (0.0, 0.0, -9.81)  # the large sphere falls freely
        t0, vz0 = sim.time, sim.state.body_velocity[1, 2]
        sim.step(400)
        fall = (sim.state.body_velocity[1, 2] - vz0) / (sim.time - t0)
        out[gain] = (-v1 / v0, left - touched, sim.state.body_mass_scale.copy(), sim.dt, fall)
    (e1, n1, _, dt1, g1), (e2, n2, f, dt2, g2) = out[None], out[2.0]
    assert f.tolist() == pytest.approx([4.0, 1.0], rel=1e-6) and dt2 == pytest.approx(2 * dt1, rel=1e-6)
    assert e2 == pytest.approx(e1, rel=1e-9) and e1 == pytest.approx(e, rel=0.05)
    assert n2 == n1  # 2x the duration in 2x the step
    assert g1 == pytest.approx(-9.81, rel=1e-9) and g2 == pytest.approx(-9.81, rel=1e-9)


def test_a_state_without_factors_reads_as_real_masses():
    st = _two_sizes().state
    fields = st.fields_dict()
    fields.pop("body_mass_scale")
    back = State.from_fields(fields)
    np.testing.assert_array_equal(back.body_mass_scale, np.ones(st.n_bodies))


def _scenario(**over):
    d = {"name": "scaled", "groups": ["small", "large", "walls"], "gravity": [0.0, 0.0, -9.81],
         "particles": [
             {"kind": "lattice", "group": "small", "counts": [3, 3, 1], "spacing": 0.01,
              "origin": [0.01, 0.01, 0.005], "radius": 0.002, "density": 2600.0},
             {"kind": "lattice", "group": "large", "counts": [3, 3, 1], "spacing": 0.012,
              "origin": [0.01, 0.01, 0.02], "radius": 0.004, "density": 2600.0}],
         "boundaries": [{"type": "rigid_wall", "params": {"shape": "plane", "point": [0, 0, 0],
                                                          "normal": [0, 0, 1], "group": "walls"}}],
         "contacts": [{"type": "linear_elastic", "between": "all",
                       "params": {"effective_modulus": 1e8, "stiffness_ratio": 1.5,
                                  "friction_coefficient": 0.5}}],
         "stages": [{"name": "settle", "steps": 300}],
         "outputs": {"record_every": 100, "checkpoint_every": 0}}
    d.update(over)
    return d


def test_the_scenario_key_scales_and_the_results_say_how_much(tmp_path, capsys):
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(_scenario(mass_scaling={"time_step_gain": 2.0,
                                                        "groups": ["small"]})))
    assert main([str(f), "--no-progress", "--out", str(tmp_path / "out")]) == EXIT_OK
    with h5py.File(tmp_path / "out" / "results.h5") as h:
        r = h["results"]
        assert r["mass_scaling_max_factor"][()] > 1.0
        assert r["mass_scaling_added_mass_fraction"][()] > 0.0
        assert r["mass_scaling_bodies"][()] == 9.0  # the small ones only
        assert 1.0 < r["mass_scaling_time_step_gain"][()] <= 2.0 * (1 + 1e-9)
    last = sorted((tmp_path / "out" / "snapshots").glob("*.h5"))[-1]
    with h5py.File(last) as h:
        scale = h["body_mass_scale"][()]
    assert np.all(scale[:9] > 1.0) and np.all(scale[9:] == 1.0)


@pytest.mark.parametrize("value, says", [
    ({"time_step_gain": 0.5}, "time_step_gain"),
    ({"time_step_gain": float("nan")}, "time_step_gain"),
    ({"time_step_gain": "fast"}, "time_step_gain"),
    ({"time_step_gain": 1e6}, "time_step_gain"),
    ({"time_step_gain": 2.0, "groups": ["pebbles"]}, "mass_scaling.groups"),
    ({"time_step_gain": 2.0, "groups": []}, "groups"),
    ({"gain": 2.0}, "gain"),
])
def test_bad_mass_scaling_is_refused_naming_the_key(tmp_path, capsys, value, says):
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(_scenario(mass_scaling=value)))
    assert main([str(f), "--no-progress", "--out", str(tmp_path / "out")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert says in err and "mass_scaling" in err
    assert not (tmp_path / "out" / "results.h5").exists()


def test_a_checkpoint_keeps_the_factors_and_the_run_goes_on_bit_for_bit(tmp_path):
    from dem_core.io.checkpoint import read_simulation, write_simulation

    a = _two_sizes(2.0)
    a.add_wall("plane", (0, 0, 0), (0, 0, 1))
    a.step(200)
    with h5py.File(tmp_path / "c.h5", "w") as f:
        write_simulation(f, a)
    a.step(300)
    b = _two_sizes(2.0)
    b.add_wall("plane", (0, 0, 0), (0, 0, 1))
    with h5py.File(tmp_path / "c.h5") as f:
        read_simulation(f, b)
    b.step(300)
    for name in ("body_position", "body_velocity", "body_mass", "body_inertia",
                 "body_mass_scale", "inv_mass"):
        np.testing.assert_array_equal(getattr(a.state, name), getattr(b.state, name), name)
    assert a.dt == b.dt


def test_a_stage_turns_mass_scaling_on_from_its_start(tmp_path, capsys):
    """stages[].mass_scaling: the first stage (a deposition, gravity on) runs with the real
    masses, the second with the small spheres scaled and a longer step."""
    stages = [{"name": "deposit", "steps": 200},
              {"name": "quasi_static", "steps": 200, "gravity": [0.0, 0.0, 0.0],
               "mass_scaling": {"time_step_gain": 2.0, "groups": ["small"]}}]
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(_scenario(stages=stages)))
    assert main([str(f), "--no-progress", "--out", str(tmp_path / "out")]) == EXIT_OK
    snaps = sorted((tmp_path / "out" / "snapshots").glob("*.h5"))
    with h5py.File(snaps[0]) as a, h5py.File(snaps[-1]) as b:
        assert np.all(a["body_mass_scale"][()] == 1.0)
        assert np.all(b["body_mass_scale"][()][:9] > 1.0)
        assert np.all(b["body_mass_scale"][()][9:] == 1.0)
        t0, t1 = a.attrs["time"], b.attrs["time"]
    assert (t1 - t0) / t0 == pytest.approx(2.0, rel=1e-3)  # the same 200 steps, dt doubled
    with h5py.File(tmp_path / "out" / "results.h5") as h:
        assert h["results/mass_scaling_time_step_gain"][()] == pytest.approx(2.0, rel=1e-6)
    stages[1]["mass_scaling"]["groups"] = ["pebbles"]
    f.write_text(yaml.safe_dump(_scenario(stages=stages)))
    assert main([str(f), "--no-progress", "--out", str(tmp_path / "out2")]) == EXIT_BAD_INPUT
    assert "stages.1.mass_scaling.groups" in capsys.readouterr().err
