"""Consolidation in the membrane (issue 5, items 3-4): the paper's stop criteria with the
membrane servo, and stability under the paper's stiffness contrast (clast E 2 GPa against
the membrane's 1.06 MPa) at the paper's bond stiffnesses and at 10x and 0.1x them."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from dem_core.scenario import check_file
from dem_core.scenario.run import build, run_stages

R, H, T = 0.03, 0.06, 0.0025


def _cubic_pack(r=0.004, gap=1.02):
    """Sphere centres on a simple cubic lattice inside the membrane (solid fraction
    ~0.45), so the membrane consolidates a pack that is already dense."""
    s = 2 * r * gap
    g = np.arange(-R, R + 1e-12, s)
    z = np.arange(r * gap, H - r, s)
    x, y, zz = np.meshgrid(g, g, z, indexing="ij")
    p = np.c_[x.ravel(), y.ravel(), zz.ravel()]
    keep = np.linalg.norm(p[:, :2], axis=1) < R - r * 1.05
    return p[keep].tolist(), r


def _scene(tmp_path, clast_modulus=5e7, bond_factor=1.0, protocol=True, steps=30000,
           pressure=2.0e4):
    pos, r = _cubic_pack()
    d = {
        "name": "consolidation_test", "groups": ["spheres", "membrane", "steel"],
        "local_damping": 0.7,
        "particles": [{"kind": "explicit", "group": "spheres", "positions": pos, "radius": r,
                       "density": 2710.0}],
        "boundaries": [
            {"type": "rigid_wall", "params": {"shape": "plane", "point": [0, 0, 0],
                                              "normal": [0, 0, 1], "group": "steel"}},
            {"type": "rigid_wall", "params": {
                "shape": "disk", "point": [0, 0, H], "normal": [0, 0, -1], "radius": 1.3 * R,
                "group": "steel", "servo": {"target_stress": pressure, "max_speed": 0.05,
                                            "tolerance": 1e-3, "area": float(np.pi * R * R)}}},
            {"type": "membrane", "params": {
                "radius": R, "height": H, "thickness": T, "group": "membrane",
                "normal_stiffness": 3.4e8 * bond_factor, "shear_stiffness": 2.4e8 * bond_factor,
                "confining_pressure": pressure, "bottom_plate": 0, "top_plate": 1}}],
        "contacts": [
            {"type": "linear_elastic", "between": [["spheres", "spheres"], ["spheres", "steel"]],
             "params": {"effective_modulus": clast_modulus, "stiffness_ratio": 1.167,
                        "friction_coefficient": 0.5}},
            {"type": "linear_elastic", "between": [["spheres", "membrane"]],
             "params": {"effective_modulus": 2.12e6, "stiffness_ratio": 1.46,
                        "friction_coefficient": 0.5}},
            {"type": "linear_elastic", "between": [["membrane", "membrane"], ["membrane", "steel"]],
             "params": {"effective_modulus": 1.06e6, "stiffness_ratio": 1.46,
                        "friction_coefficient": 0.5}}],
        "stages": [{"name": "consolidate", "steps": steps, "until_protocol": protocol}],
    }
    if protocol:
        d["protocol"] = {"type": "consolidation", "params": {
            "check_every": 500, "hold_checks": 2, "unbalanced_ratio": 2e-3,
            "pressure_tolerance": 1e-3}}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    sc, params = check_file(f)
    return build(sc, params, str(f))


def test_consolidation_stops_at_the_measured_pressure(tmp_path):
    run = _scene(tmp_path)
    res = run_stages(run, progress=False)
    assert res[0]["stopped_by"] == "protocol"
    out = run.results()
    target = 2.0e4
    assert out["converged"][0] == 1
    assert abs(out["measured_confining_pressure"][0] - target) <= 1e-3 * target
    assert out["axial_stress"][0][0] == pytest.approx(target, rel=1e-3)
    # independently: the specimen's mean stress from its contact forces (Love-Weber,
    # sigma = -(1/V) sum_c f_c (x_c - x_p), V the membrane's Eq. 18 volume): its lateral
    # part is the confining pressure the spheres feel.  3 %: the sum runs over the
    # specimen, the measured pressure over the membrane's normals, and the pack's
    # stress is not uniform near the plates.
    sim = run.sim
    mem = run.boundaries[2]
    st, g = sim.state, sim.state.group
    c = sim.contact_forces()
    S = np.zeros((3, 3))
    for (i, j), f, x in zip(c["contact_pairs"], c["contact_force"], c["contact_point"]):
        if g[i] == 0:
            S -= np.outer(f, x - st.position[i])
        if g[j] == 0:
            S += np.outer(f, x - st.position[j])
    for (_, p), f, x in zip(c["wall_contact_pairs"], c["wall_contact_force"],
                            c["wall_contact_point"]):
        if g[p] == 0:
            S -= np.outer(f, x - st.position[p])
    sigma = S / mem.volume()
    assert 0.5 * (sigma[0, 0] + sigma[1, 1]) == pytest.approx(target, rel=0.03)
    # the membrane's own hoop stiffness carries part of the applied load: the servo
    # applied more than the target so that the specimen feels the target
    assert out["applied_pressure"][0] > target


@pytest.mark.parametrize("bond_factor", [0.1, pytest.param(1.0, marks=pytest.mark.slow), 10.0])
def test_membrane_is_stable_under_the_paper_stiffness_contrast(tmp_path, bond_factor):
    """Clasts at E = 2 GPa inside the 1.06 MPa membrane, bonds at 0.1x, 1x and 10x the
    paper's: no blow-up (the core raises NumericalBlowUp), no sphere escapes, bonded
    neighbours stay within 0.6-1.6 of their spacing."""
    run = _scene(tmp_path, clast_modulus=2e9, bond_factor=bond_factor, protocol=False,
                 steps=2000)  # 20 ms: an unstable mode of the stiff contacts grows in tens of steps
    run_stages(run, progress=False)
    sim, mem = run.sim, run.boundaries[2]
    st = sim.state
    spheres = st.group == 0
    rho = np.linalg.norm(st.position[spheres, :2], axis=1) + st.radius[spheres]
    ring = np.linalg.norm(st.position[mem.sl, :2], axis=1)
    assert np.all(rho <= ring.max())  # no sphere outside the membrane
    assert np.all(np.isfinite(st.position))
    b = mem.lattice.bonds + mem.first
    length = np.linalg.norm(st.position[b[:, 1]] - st.position[b[:, 0]], axis=1)
    s = mem.lattice.spacing_circumferential
    assert 0.6 * s < length.min() and length.max() < 1.6 * s


def test_spheres_added_to_a_running_scene_leave_it_bit_for_bit():
    """Particles appended mid-run (as the membrane is when it replaces a cylinder) change
    nothing for the others: the same trajectories, bit for bit, as a scene that held the
    (distant, resting) newcomers from the start; contacts and history are kept."""
    from dem_core import SceneBuilder, Simulation

    rng = np.random.default_rng(2)
    g = np.arange(4) * 0.0085
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)[:60]
    pos += rng.uniform(-2e-4, 2e-4, pos.shape)
    vel = rng.uniform(-0.2, 0.2, pos.shape)
    far = np.array([[1.0, 1.0, 1.0], [1.02, 1.0, 1.0]])

    def scene(with_far):
        b = SceneBuilder()
        b.add_spheres(pos, 0.004, density=2700.0, velocity=vel)
        if with_far:
            b.add_spheres(far, 0.004, density=2700.0)
        sim = Simulation(b.build(), dt=2e-6, local_damping=0.1)
        sim.add_contact_model("linear_elastic", dict(normal_stiffness=1e4, shear_stiffness=8e3,
                                                     friction_coefficient=0.4))
        return sim

    a, b = scene(False), scene(True)
    a.step(3000)
    assert a.n_contacts > 0  # contacts with history exist when the spheres are added
    new = a.add_spheres(far, 0.004, density=2700.0)
    assert list(new) == [60, 61]
    a.step(3000)  # the next neighbour build merges the old rows: history kept
    b.step(6000)
    assert np.array_equal(a.state.position, b.state.position)
    assert np.array_equal(a.state.body_angular_momentum, b.state.body_angular_momentum)


def test_the_membrane_replaces_the_rigid_cylinder_in_a_running_scene(tmp_path):
    """The paper's consolidation step 1: the pack, compacted in a rigid cylinder, keeps
    its state when the cylinder is removed and the membrane added at the same radius;
    the membrane then holds it (no sphere escapes)."""
    pos, r = _cubic_pack()
    d = {
        "name": "replace", "groups": ["spheres", "membrane", "steel"], "local_damping": 0.7,
        "particles": [{"kind": "explicit", "group": "spheres", "positions": pos, "radius": r,
                       "density": 2710.0}],
        "boundaries": [
            {"type": "rigid_wall", "params": {"shape": "plane", "point": [0, 0, 0],
                                              "normal": [0, 0, 1], "group": "steel"}},
            {"type": "rigid_wall", "params": {
                "shape": "disk", "point": [0, 0, H], "normal": [0, 0, -1], "radius": 1.3 * R,
                "group": "steel", "servo": {"target_stress": 1e4, "max_speed": 0.05,
                                            "area": float(np.pi * R * R)}}},
            {"type": "rigid_wall", "params": {"shape": "cylinder", "point": [0, 0, 0],
                                              "normal": [0, 0, 1], "radius": R,
                                              "group": "steel"}}],
        "contacts": [
            {"type": "linear_elastic", "between": [["spheres", "spheres"], ["spheres", "steel"]],
             "params": {"effective_modulus": 5e7, "stiffness_ratio": 1.167,
                        "friction_coefficient": 0.5}},
            {"type": "linear_elastic", "between": [["spheres", "membrane"]],
             "params": {"effective_modulus": 2.12e6, "stiffness_ratio": 1.46,
                        "friction_coefficient": 0.5}},
            {"type": "linear_elastic", "between": [["membrane", "membrane"], ["membrane", "steel"]],
             "params": {"effective_modulus": 1.06e6, "stiffness_ratio": 1.46,
                        "friction_coefficient": 0.5}}],
        "stages": [
            {"name": "compact", "steps": 4000},
            {"name": "membrane", "steps": 4000, "remove_boundaries": [2],
             "add_boundaries": [{"type": "membrane", "params": {
                 "radius": R, "height": H, "thickness": T, "group": "membrane",
                 "confining_pressure": 1e4, "bottom_plate": 0, "top_plate": 1}}]}],
    }
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    sc, params = check_file(f)
    run = build(sc, params, str(f))
    n_spheres = run.sim.state.n_particles
    res = run_stages(run, progress=False)
    sim = run.sim
    mem = run.boundaries[3]
    assert mem.first == n_spheres and sim.state.n_particles == n_spheres + mem.n
    assert res[1]["stopped_by"] == "steps"
    st = sim.state
    rho = np.linalg.norm(st.position[:n_spheres, :2], axis=1) + st.radius[:n_spheres]
    ring = np.linalg.norm(st.position[mem.sl, :2], axis=1)
    assert np.all(rho <= ring.max())
    assert np.all(np.isfinite(st.position))
