"""Rigid walls for a triaxial: the PI servo (convergence, stability, a target change, a
wall that loses its contacts), stress on the current area, walls that change role
between stages, wall state in the time series, and the box triaxial from YAML alone."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from conftest import shared_across_workers

from dem_core.cli import main
from dem_plugins.boundary import rigid_wall as rw

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------- the servo on a spring
class SpringPlant:
    """One plate pressing a linear spring of stiffness k [N/m] whose far end moves at
    ``drift`` [m/s] (a specimen that dilates under shear): the fake simulation a
    ServoWall reads and drives (the members of Simulation it uses)."""

    def __init__(self, k=1e6, dt=1e-5, drift=0.0, gap=0.0):
        self.k, self.dt, self.drift = k, dt, drift
        self.x = 0.0  # plate position along its inward normal [m]
        self.base = gap  # where the spring starts to be compressed [m]
        self.wall_axis = np.array([[0.0, 0.0, 1.0]])
        self.wall_velocity = np.zeros((1, 3))
        self.wall_radius_rate = np.zeros(1)
        self.wall_normal_force = np.zeros(1)
        self.wall_stiffness = np.zeros(1)
        self.wall_force = np.zeros((1, 3))
        self.hooks = []

    def add_hook(self, when, fn):
        self.hooks.append(fn)

    def remove_hooks_of(self, owner):
        self.hooks = [h for h in self.hooks if getattr(h, "__self__", None) is not owner]

    def step(self, n=1):
        for _ in range(n):
            self.x += float(self.wall_velocity[0] @ self.wall_axis[0]) * self.dt
            self.base += self.drift * self.dt
            c = self.x - self.base
            self.wall_normal_force[0] = self.k * c if c > 0 else 0.0
            self.wall_stiffness[0] = self.k if c > 0 else 0.0
            self.wall_force[0] = (0.0, 0.0, -self.wall_normal_force[0])
            for h in self.hooks:
                h(self)


def _plate(plant, **servo):
    p = rw.Params(shape="disk", point=(0, 0, 0), normal=(0, 0, 1), radius=0.1, area=0.01,
                  servo=rw.Servo(**{"target_stress": 1e5, "max_speed": 1.0, **servo}))
    h = rw.ServoWall(plant, 0, p, 0)
    h.set_servo(p.servo)
    return h


@pytest.mark.parametrize("relaxation, integral", [(0.25, 0.01), (0.5, 0.01), (0.5, 0.1),
                                                   (1.0, 0.0), (1.0, 0.25)])
def test_the_servo_reaches_its_target_without_oscillation_on_a_spring(relaxation, integral):
    """Up to integral = relaxation / 4 the closed loop has real roots: from a plate
    short of the specimen the stress rises to the target, crosses it at most once, by at
    most b / (a - 2 b) of the 5 % band where the integral acts, and settles."""
    plant = SpringPlant(gap=1e-4)
    h = _plate(plant, relaxation=relaxation, integral=integral)
    sigma = []
    for _ in range(6000):
        plant.step()
        sigma.append(h.sigma)
    e = 1.0 - np.array(sigma) / 1e5
    touching = np.flatnonzero(e < 1.0)[0]
    e = e[touching:]
    bound = (integral / (relaxation - 2 * integral) if integral < relaxation / 2 else 1.0) \
        * rw.INTEGRAL_BAND
    assert -e.min() <= bound * (1 + 1e-6) + 1e-12
    if integral == 0.0:
        assert -e.min() <= 1e-9  # proportional alone: no overshoot on a spring
    signs = np.sign(e[np.abs(e) > 1e-9])
    assert np.count_nonzero(np.diff(signs)) <= 1  # crosses the target at most once
    assert abs(e[-1]) <= 1e-6


def test_a_step_inside_the_band_overshoots_by_the_stated_bound():
    """The slow root's share b / (a - 2 b) of a 4 % step: at the defaults 0.1 % of the
    target (the spring's exact response, integral acting throughout)."""
    plant = SpringPlant(gap=0.0)
    h = _plate(plant)
    plant.step(3000)
    h.servo = h.servo.model_copy(update={"target_stress": 1.04e5})
    peak = 0.0
    for _ in range(3000):
        plant.step()
        peak = max(peak, h.sigma)
    a, b = 0.5, 0.01
    over = (peak - 1.04e5) / 1.04e5
    e0 = 0.04e5 / 1.04e5
    assert 0.0 < over <= b / (a - 2 * b) * e0 * 1.05
    assert h.sigma == pytest.approx(1.04e5, rel=1e-6)


def test_an_integral_gain_above_the_bound_is_refused():
    with pytest.raises(ValueError, match="oscillate"):
        rw.Servo(target_stress=1e5, max_speed=1.0, relaxation=0.4, integral=0.2)
    assert rw.Servo(target_stress=1e5, max_speed=1.0, relaxation=0.02).integral == 0.005


@pytest.mark.parametrize("integral, steady", [(0.0, "lags"), (0.01, "exact")])
def test_the_integral_term_removes_the_lag_behind_a_moving_specimen(integral, steady):
    """A specimen face that pushes into the wall at 1 cm/s (a specimen dilating under
    shear): the proportional servo lets the stress rise by drift / G (G = relaxation A /
    (k dt)); the PI servo's steady error is zero."""
    k, dt, drift, a, area = 1e8, 1e-5, -1e-2, 0.5, 0.01
    plant = SpringPlant(k=k, dt=dt, drift=drift, gap=0.0)
    h = _plate(plant, relaxation=a, integral=integral)
    plant.step(20000)
    lag = -drift / (a * area / (k * dt))  # stress above the target of the P servo [Pa]
    err = 1e5 - h.sigma
    if steady == "lags":
        assert -err == pytest.approx(lag, rel=1e-3)
        assert lag / 1e5 > 0.01  # a lag worth removing: 2 % here
    else:
        assert abs(err) <= 1e-6 * 1e5
        assert h.bias == pytest.approx(drift, rel=1e-6)  # the wall gives way with the face


def test_a_target_changed_mid_stage_is_reached_from_where_the_wall_is():
    plant = SpringPlant(gap=0.0)
    h = _plate(plant)
    plant.step(3000)
    assert h.sigma == pytest.approx(1e5, rel=1e-6)
    x = plant.x
    h.set_servo(h.servo.model_copy(update={"target_stress": 2e5}))
    assert plant.x == x  # the wall stays where it is
    plant.step(3000)
    assert h.sigma == pytest.approx(2e5, rel=1e-6)


def test_a_wall_that_loses_every_contact_advances_at_max_speed_and_holds_its_integral():
    plant = SpringPlant(gap=0.0, drift=-1e-3)
    h = _plate(plant, max_speed=0.05)
    plant.step(20000)
    bias = h.bias
    plant.base += 0.01  # the specimen face jumps 1 cm away: no contact
    plant.step(1)
    assert plant.wall_normal_force[0] == 0.0
    assert float(plant.wall_velocity[0, 2]) == pytest.approx(0.05)
    plant.step(50)
    assert h.bias == bias  # not wound up while it had no contact
    plant.step(20000)  # back in contact: the target again, no blow-up
    assert h.sigma == pytest.approx(1e5, rel=1e-4)


# ---------------------------------------------------------------- the box in YAML
def _box(tmp_path, edits: dict, name="box.yaml") -> Path:
    d = yaml.safe_load((ROOT / "scenarios" / "triaxial_box.yaml").read_text())
    d["particles"][0].update(count=250, box_max=[0.0795, 0.0795, 0.1195], seed=1)
    for k, pt in ((1, [0.08, 0, 0]), (3, [0, 0.08, 0]), (5, [0, 0, 0.12])):
        d["boundaries"][k]["params"]["point"] = pt
    d["outputs"] = {"record_every": 200, "checkpoint_every": 0}
    d["protocol"]["params"]["axial_strain"] = 0.02
    for key, v in edits.items():
        node = d
        *path, last = key.split(".")
        for p in path:
            node = node[int(p) if isinstance(node, list) else p]
        node[int(last) if isinstance(node, list) else last] = v
    f = tmp_path / name
    f.write_text(yaml.safe_dump(d))
    return f


@pytest.fixture(scope="module")
def box_run(tmp_path_factory):
    def make(tmp):
        f = _box(tmp, {"outputs.contact_forces": True})
        assert main([str(f), "--no-progress", "--out", str(tmp / "out")]) == 0
        with h5py.File(tmp / "out" / "results.h5") as h:
            ts = {k: v[()] for k, v in h["time_series"].items()}
            units = {k: v.attrs.get("units") for k, v in h["time_series"].items()}
            res = {k: v[()] for k, v in h["results"].items()}
        return ts, units, res, tmp / "out"
    return shared_across_workers(tmp_path_factory, "box_triaxial", make)


def test_the_box_triaxial_holds_its_side_stress_on_target_through_the_shear(box_run):
    """The PI servo on the current area, its integral at the no-oscillation bound (the
    scenario's gains): no bias (a proportional servo sits about 1 % above its target
    here, the integral term removes that), and the granular noise of a 250-sphere box
    held within 0.2 % (a chaotic scene: statistics, not one trajectory's maximum; seeds
    1-3 here: |mean| <= 1.4e-5, 90 % within 2.3e-4, every record within 1.0e-3; single
    spheres striking a wall raise spikes a few steps long, which a sample may catch,
    hence the 0.5 % bound on the largest)."""
    ts, _, res, _ = box_run
    assert res["steps_to_consolidate"] > 0
    shear = ts["step"] > res["steps_to_consolidate"]
    assert shear.sum() >= 100
    for s in ("sigma_2", "sigma_3"):
        e = ts[s][shear] / 5e4 - 1.0
        assert abs(e.mean()) <= 2e-4, s  # on target: a tenth of the 0.2 % band
        assert np.quantile(np.abs(e), 0.9) <= 1e-3, s
        assert np.quantile(np.abs(e), 0.99) <= 2e-3, s  # within 0.2 %
        assert np.max(np.abs(e)) <= 5e-3, s
    assert res["max_lateral_stress_error"] <= 5e-3
    # Eq. 19 at the shear's start: 0.1 1/s, mean diameter 10 mm (radii uniform in 4-6 mm)
    assert res["inertia_number"] == pytest.approx(0.1 * 0.01 / (5e4 / 2650.0) ** 0.5, rel=0.05)
    assert res["final_axial_strain"] >= 0.02
    assert res["peak_stress_ratio"] > 0.3  # the sample carries a deviator


def test_the_end_walls_move_at_the_true_strain_rate(box_run):
    ts, _, res, _ = box_run
    shear = np.flatnonzero(ts["step"] > res["steps_to_consolidate"])[1:]
    h = ts["wall5_position"][shear] - ts["wall4_position"][shear]
    # each end wall at 0.05 x the height: dh/dt = -0.1 h
    assert np.allclose(ts["wall5_velocity"][shear], -0.05 * h, rtol=1e-9)
    assert np.allclose(ts["wall4_velocity"][shear], 0.05 * h, rtol=1e-9)
    assert np.allclose(ts["specimen_height"][shear], h, rtol=1e-12)


def test_the_specimen_measures_follow_from_the_wall_series(box_run):
    """Eq. 20-23 recomputed from the wall columns alone."""
    ts, units, res, _ = box_run
    for k in range(6):
        for q, u in (("position", "m"), ("velocity", "m/s"), ("force", "N"), ("stress", "Pa"),
                     ("area", "m^2")):
            assert units[f"wall{k}_{q}"] == u
    lx = ts["wall1_position"] - ts["wall0_position"]
    ly = ts["wall3_position"] - ts["wall2_position"]
    h = ts["wall5_position"] - ts["wall4_position"]
    np.testing.assert_allclose(ts["wall0_area"], ly * h, rtol=1e-12)  # area: box, current
    np.testing.assert_allclose(ts["wall4_area"], lx * ly, rtol=1e-12)
    np.testing.assert_allclose(ts["wall0_stress"], ts["wall0_force"] / (ly * h), rtol=1e-12)
    s1 = 0.5 * (ts["wall4_force"] + ts["wall5_force"]) / (lx * ly)
    s2 = 0.5 * (ts["wall2_force"] + ts["wall3_force"]) / (lx * h)
    s3 = 0.5 * (ts["wall0_force"] + ts["wall1_force"]) / (ly * h)
    p, q = (s1 + s2 + s3) / 3, s1 - 0.5 * (s2 + s3)
    # round-off tolerances from the magnitudes: q = sigma_1 - (sigma_2 + sigma_3) / 2 nearly
    # cancels while the box is isotropic, so its error is relative to the stresses, not to q
    scale = float(np.max(np.abs(s1)))
    for name, v in (("sigma_1", s1), ("sigma_2", s2), ("sigma_3", s3), ("p", p), ("q", q)):
        np.testing.assert_allclose(ts[name], v, rtol=0, atol=1e-12 * scale, err_msg=name)
    loaded = p > 1e-6 * scale  # q/p: where p is not round-off itself
    np.testing.assert_allclose(ts["stress_ratio"][loaded], (q / np.where(loaded, p, 1.0))[loaded],
                               rtol=0, atol=1e-9)
    assert np.all(np.isnan(ts["stress_ratio"][p == 0.0]))
    np.testing.assert_allclose(ts["specimen_volume"], lx * ly * h, rtol=1e-12)
    shear = np.flatnonzero(ts["step"] > res["steps_to_consolidate"])
    h0 = ts["specimen_height"][shear[0] - 1]  # the last record of the consolidation
    v0 = ts["specimen_volume"][shear[0] - 1]
    # the strains count from the shear stage's start, which lies between these records
    eps1 = ts["axial_strain"][shear]
    assert np.all(np.diff(eps1) > 0) and eps1[0] < 0.002
    np.testing.assert_allclose(eps1[-1], (h0 - h[shear[-1]]) / h0, atol=5e-4)
    np.testing.assert_allclose(ts["volumetric_strain"][shear][-1],
                               (v0 - lx[shear[-1]] * ly[shear[-1]] * h[shear[-1]]) / v0, atol=5e-4)
    assert units["q"] == "Pa" and units["axial_strain"] == "1"


def test_a_box_stopped_in_the_shear_continues_bit_for_bit(tmp_path):
    """The wall roles, the servo integral and the protocol's reference height and peak
    live in the checkpoint: the shear continued from a checkpoint taken in it gives the
    uninterrupted run's numbers."""
    # a lattice that touches its walls from the start: a short consolidation suffices
    lattice = {"kind": "lattice", "group": "spheres", "counts": [6, 6, 9], "spacing": 0.0121,
               "origin": [0.006, 0.006, 0.006], "radius": 0.006, "jitter": 0.00005,
               "density": 2650.0, "seed": 2}
    edits = {"outputs.checkpoint_every": 1000, "stages.1.until_protocol": False,
             "particles.0": lattice, "stages.0.steps": 2000, "stages.0.until_protocol": False}
    f = _box(tmp_path, {**edits, "stages.1.steps": 3000})
    assert main([str(f), "--no-progress", "--out", str(tmp_path / "a")]) == 0
    g = _box(tmp_path, {**edits, "stages.1.steps": 1500}, name="cut.yaml")
    assert main([str(g), "--no-progress", "--out", str(tmp_path / "b")]) == 0
    import shutil

    from dem_core.io import checkpoint as ck

    info = ck.inspect(tmp_path / "b" / "checkpoint.h5")
    assert info.stage_index == 1 and info.stage_done > 500  # a state in the shear
    shutil.copy(tmp_path / "b" / "checkpoint.h5", tmp_path / "ck.h5")
    with h5py.File(tmp_path / "ck.h5", "r+") as h:  # the same scene with the full shear stage
        text = h.attrs["scenario"]
        assert "steps: 1500" in text
        h.attrs["scenario"] = text.replace("steps: 1500", "steps: 3000")
    assert main(["--restart", str(tmp_path / "ck.h5"), "--no-progress", "--overwrite", "--out",
                 str(tmp_path / "c")]) == 0
    with h5py.File(tmp_path / "a" / "results.h5") as a, h5py.File(tmp_path / "c" / "results.h5") as c:
        ta, tc = a["time_series"], c["time_series"]
        assert ta["step"][-1] == tc["step"][-1]
        for k in ("wall0_position", "wall0_velocity", "wall5_velocity", "sigma_3", "q",
                  "axial_strain", "lateral_stress_error"):
            np.testing.assert_array_equal(ta[k][-1], tc[k][-1])
        assert float(ta["wall0_force"][-1]) > 0.0  # a specimen in contact with its walls
        for k in a["results"]:
            np.testing.assert_array_equal(a["results"][k][()], c["results"][k][()])


# ---------------------------------------------------------------- roles: checks, Python
@pytest.mark.parametrize("role, message", [
    ({"strain_rate": 0.1}, "strain_rate and against go together"),
    ({"velocity": [0, 0, 1], "fixed": True}, "exactly one"),
    ({}, "exactly one"),
    ({"strain_rate": 0.1, "against": 2}, "facing"),
    ({"strain_rate": 0.1, "against": 40}, "no boundaries.40"),
    ({"servo": {"target_stress": 1e4, "max_speed": 0.1, "area": "plates"}}, "not an area of a plane"),
    ({"velocity": [0, 0, float("nan")]}, "velocity"),
    ({"speed": 1.0}, "speed"),
])
def test_a_bad_wall_role_is_refused_by_name_before_the_run(tmp_path, capsys, role, message):
    f = _box(tmp_path, {})
    d = yaml.safe_load(f.read_text())
    d["stages"][1]["walls"] = {4: role}
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--check"]) == 2
    err = capsys.readouterr().err
    assert "stages.1.walls.4" in err and message in err and "Traceback" not in err


def test_a_role_for_a_boundary_that_is_no_wall_or_not_there_is_refused(tmp_path, capsys):
    f = _box(tmp_path, {})
    d = yaml.safe_load(f.read_text())
    d["stages"][1]["walls"] = {9: {"fixed": True}}
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--check"]) == 2
    assert "stages.1.walls: boundary 9 does not exist" in capsys.readouterr().err
    d["stages"][1]["walls"] = {4: {"fixed": True}}
    d["stages"][1]["remove_boundaries"] = [4]
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--check"]) == 2
    assert "boundary 4 does not exist" in capsys.readouterr().err


def test_roles_from_python_keep_the_wall_where_it_is():
    from dem_core import SceneBuilder, Simulation

    b = SceneBuilder()
    b.add_spheres(np.array([[0.0, 0.0, 0.01]]), np.array([0.005]), density=2500.0)
    sim = Simulation(b.build())
    sim.add_contact_model("linear_elastic", dict(normal_stiffness=1e4, shear_stiffness=1e4,
                                                 friction_coefficient=0.3))
    lo = rw.setup(sim, rw.Params(shape="plane", point=(0, 0, 0), normal=(0, 0, 1)))
    hi = rw.setup(sim, rw.Params(shape="plane", point=(0, 0, 0.1), normal=(0, 0, -1)))
    sim.step(1)
    hi.set_velocity((0.0, 0.0, -0.01))
    sim.step(100)
    z = float(sim.wall_point[hi.index, 2])
    assert z == pytest.approx(0.1 - 100 * sim.dt * 0.01, rel=1e-9)
    hi.set_strain_rate(0.5, lo.index)
    assert float(sim.wall_point[hi.index, 2]) == z
    sim.step(1)
    assert float(sim.wall_velocity[hi.index, 2]) == pytest.approx(-0.5 * float(sim.wall_point[hi.index, 2]),
                                                                  rel=1e-6)
    hi.fix()
    z = float(sim.wall_point[hi.index, 2])
    sim.step(10)
    assert float(sim.wall_point[hi.index, 2]) == z and not sim.hooks["post_integrate"]
    with pytest.raises(ValueError, match="facing"):
        hi.set_strain_rate(0.5, hi.index)
    with pytest.raises(ValueError, match="area"):
        hi.set_servo(rw.Servo(target_stress=1e3, max_speed=0.1))  # a plane needs an area


def test_a_yes_no_value_is_no_boundary_index(tmp_path, capsys):
    f = _box(tmp_path, {})
    d = yaml.safe_load(f.read_text())
    d["stages"][1]["walls"] = {4: {"strain_rate": 0.1, "against": True}}
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--check"]) == 2
    err = capsys.readouterr().err
    assert "stages.1.walls.4.against: must be a boundary index" in err and "Traceback" not in err


def test_the_contact_stress_of_the_consolidated_box_matches_its_wall_stresses(box_run):
    """Eq. 27 summed over the spheres, sum_p V_p sigma_p / V, equals the stresses the servo
    walls read, in a specimen at rest (the end of consolidation): within 2 %."""
    from dem_core.analysis import micro, read_snapshot

    ts, _, res, out = box_run
    step = int(res["steps_to_consolidate"])
    snap = read_snapshot(out / "snapshots" / f"snapshot_{step:010d}.h5")
    sel = snap.bodies_of(["spheres"])
    k = int(np.flatnonzero(ts["step"] == step)[0])
    sigma = micro.average_stress(micro.particle_stress(snap), snap, sel,
                                 float(ts["specimen_volume"][k]))
    walls = {0: ts["sigma_3"][k], 1: ts["sigma_2"][k], 2: ts["sigma_1"][k]}  # x, y, z walls
    for axis, s in walls.items():
        assert s == pytest.approx(5e4, rel=0.01)
        assert sigma[axis, axis] == pytest.approx(s, rel=0.02), axis
    # at rest, every sphere's moments balance: the average stress is symmetric (its shear
    # parts, a few kPa in 250 spheres, are the packing's own: smooth walls can carry them
    # as uneven normal forces)
    assert np.abs(sigma - sigma.T).max() <= 1e-3 * 5e4
