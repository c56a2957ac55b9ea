"""Servo-controlled walls reach their target stress on a sphere pack (issue 2, item 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import linear
from dem_core import SceneBuilder, Simulation, registry
from dem_core.kernels import integrate as ki


def _pack_in_cylinder(n_side=6, r=0.005, R=0.04):
    rng = np.random.default_rng(5)
    s = 2.3 * r
    g = np.arange(n_side) * s
    pts = np.stack(np.meshgrid(g, g, np.arange(2 * n_side) * s, indexing="ij"), -1).reshape(-1, 3)
    pts[:, :2] -= pts[:, :2].mean(0)
    pts = pts[np.linalg.norm(pts[:, :2], axis=1) < R - 1.2 * r]
    pts[:, 2] += r * 1.2
    pts += rng.uniform(-0.05 * r, 0.05 * r, pts.shape)
    radii = rng.uniform(0.8 * r, r, len(pts))
    return pts, radii


@pytest.mark.parametrize("target", [2e4, 1e5])
def test_servo_plate_and_cylinder_reach_target_stress(target):
    wall_plugin = registry.load("boundary", "rigid_wall")
    protocol = registry.load("protocol", "servo_compression")
    pts, radii = _pack_in_cylinder()
    R = 0.04
    b = SceneBuilder()
    b.add_spheres(pts, radii, density=2700.0)
    sim = Simulation(b.build(), local_damping=0.5, safety_factor=0.2)
    sim.add_contact_model("linear_elastic", dict(effective_modulus=5e7, stiffness_ratio=1.167,
                                                 friction_coefficient=0.3))
    top_z = float(pts[:, 2].max() + 0.006)
    walls = [
        wall_plugin.setup(sim, wall_plugin.Params(shape="plane", point=(0, 0, 0), normal=(0, 0, 1))),
        wall_plugin.setup(sim, wall_plugin.Params(
            shape="disk", point=(0, 0, top_z), normal=(0, 0, -1), radius=R,
            servo=dict(target_stress=target, max_speed=0.5, tolerance=1e-3))),
        wall_plugin.setup(sim, wall_plugin.Params(
            shape="cylinder", point=(0, 0, 0), normal=(0, 0, 1), radius=R,
            servo=dict(target_stress=target, max_speed=0.05, tolerance=1e-3))),
    ]
    res = protocol.run(sim, protocol.Params(max_steps=300_000, check_every=200,
                                            unbalanced_ratio=1e-2), walls)
    assert res["converged"], res
    top, side = walls[1], walls[2]
    # measured independently of the servo's own bookkeeping
    assert sim.wall_normal_force[top.index] / (math.pi * R**2) == pytest.approx(target, rel=1e-3)
    assert side.stress() == pytest.approx(target, rel=1e-3)
    # no gravity: the particle pairs cancel, so the walls' resultant is the bodies' summed
    # net force (Newton's third law), bounded by the sum of its magnitudes (round-off
    # aside); and that sum is what the stop criterion held below 1e-2 of the mean contact
    # force on each free body (the bottom carries the top load less what friction on the
    # cylinder takes)
    sm = sim.summary
    total = np.linalg.norm(sim.wall_force.sum(axis=0))
    assert total <= sm[ki.S_UNBALANCED_SUM] + 1e-12 * np.linalg.norm(sim.wall_force[top.index])
    ratio = (sm[ki.S_UNBALANCED_SUM] / sm[ki.S_N_FREE]) / (sm[ki.S_FORCE_SUM] / sm[ki.S_ACTIVE])
    assert ratio <= 1e-2
