"""The fused multi-step path (:mod:`dem_core.fused`) gives the step-by-step loop's numbers
bit for bit (same machine, same kernels), stops where the loop stops, and steps aside
for scenes with hooks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dem_core import fused
from dem_core.simulation import NumericalBlowUp, Simulation
from dem_core.state import SceneBuilder

LAW = dict(normal_stiffness=1.0e5, shear_stiffness=8.0e4, friction_coefficient=0.4,
           restitution_coefficient=0.5)


def _scene(fuse: bool, energy: bool = True, **kw) -> Simulation:
    """Two tumbling clumps and a sphere in a box whose lid comes down: rebuilds, wall
    work, friction, damping."""
    r = 0.005
    off = np.array([[-0.006, 0, 0], [0.006, 0, 0], [0, 0.005, 0.002]])
    m = 2500 * 3 * 4 / 3 * math.pi * r**3
    q = np.array([math.cos(0.3), math.sin(0.3) * 0.6, math.sin(0.3) * 0.8, 0.0])
    b = SceneBuilder()
    b.add_bodies([[0, 0, 0.02], [0.001, 0.0005, 0.04]], [q, q], off, [r, r, r], m,
                 np.array([4e-5, 5e-5, 6e-5]) * m, velocity=[[0.2, 0, 0], [0, 0.1, -0.2]],
                 angular_velocity=[[5, 0, 3], [0, -4, 1]])
    b.add_spheres([[0.01, -0.01, 0.03]], 0.006, density=2500.0, velocity=[[0, 0.3, 0]])
    sim = Simulation(b.build(), threads=1, gravity=(0, 0, -9.81), local_damping=0.1,
                     track_energy=energy, fuse_steps=fuse, **kw)
    sim.add_contact_model("linear_elastic", LAW)
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    sim.add_wall("plane", (0, 0, 0.08), (0, 0, -1), velocity=(0, 0, -0.05))
    sim.add_wall("cylinder", (0, 0, 0), (0, 0, 1), radius=0.04)
    return sim


def _state(sim) -> dict:
    st = sim.state
    out = {k: v.copy() for k, v in vars(st).items() if isinstance(v, np.ndarray)}
    out.update(summary=sim.summary.copy(), account=sim.energy_account.copy(),
               walls=sim.wall_point.copy(), time=np.array(sim.time), step=np.array(sim.step_count),
               rebuilds=np.array(sim.n_rebuilds))
    return out


@pytest.mark.parametrize("energy", [False, True])
def test_fused_steps_equal_the_loop_bit_for_bit(energy):
    a, b = _scene(False, energy), _scene(True, energy)
    a.prepare()
    b.prepare()
    assert not fused.eligible(a) and fused.eligible(b)
    for n in (1, 37, 250, 1000, 713):  # calls of every size, across energy checks
        a.step(n)
        b.step(n)
    sa, sb = _state(a), _state(b)
    assert sa["rebuilds"] > 3  # the path returned for neighbour builds
    for k in sa:
        assert np.array_equal(sa[k], sb[k]), k


def test_a_blow_up_on_the_fused_path_is_the_loops():
    """Three times the critical step: both paths stop at the same step, naming it."""
    msgs = []
    for fuse in (False, True):
        sim = _scene(fuse, energy=False, dt=None, safety_factor=1.0)
        sim.prepare()
        sim.dt = 3.0 * sim.dt_critical
        with pytest.raises(NumericalBlowUp) as err:
            sim.step(5000)
        msgs.append((sim.step_count, str(err.value)))
    assert msgs[0] == msgs[1]
    assert f"step {msgs[0][0]}" in msgs[0][1]


def test_scenes_with_hooks_take_the_loop():
    sim = _scene(True)
    seen = []
    sim.add_hook("post_integrate", lambda s: seen.append(s.step_count))
    sim.prepare()
    assert not fused.eligible(sim)
    sim.step(5)
    assert seen == [1, 2, 3, 4, 5]
