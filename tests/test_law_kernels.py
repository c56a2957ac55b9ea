"""A contact law written as ``begin`` and ``force`` gets its kernels from
:mod:`dem_core.kernels.law_kernels`: a third-party law of a dozen lines runs between
particles and against walls, and an edited law is compiled afresh, never loaded stale."""

from __future__ import annotations

import importlib
import math
import sys

import numpy as np
import pytest
from pydantic import BaseModel

from dem_core.simulation import Simulation
from dem_core.state import SceneBuilder

LAW = '''
import math
from dem_core.config import jit
from dem_core.kernels.law_kernels import build

SCALE = {scale!r}


@jit(inline="always")
def begin(hist, k, d, row, wall, rs, inv_mass_sum, dt):
    return d > 0.0


@jit(inline="always")
def force(row, hist, k, d, vx, vy, vz, nx, ny, nz, dt, energy):
    fn = SCALE * row[0] * d
    return -fn * nx, -fn * ny, -fn * nz, False, SCALE * row[0], 0.0, 0.0, 0.0


pair_kernel, wall_kernel, pair_forces, wall_forces = build(__name__)
'''


class _Params(BaseModel):
    stiffness: float


def _plugin(module):
    class Spring:
        name = "test_spring"
        scale = module.SCALE
        Params = _Params
        history_width = 0
        n_coefficients = 1
        pack = staticmethod(lambda p: np.array([p.stiffness]))
        stiffness = staticmethod(lambda row, ri, rj: (float(row[0]) * module.SCALE, 0.0, 0.0, 0.0))
        provides_wall_stiffness = True
        pair_kernel, wall_kernel = module.pair_kernel, module.wall_kernel
        pair_forces, wall_forces = module.pair_forces, module.wall_forces
    return Spring


def _impact(plugin, k, wall):
    """Head-on impact of two spheres (or one on a plane) under a linear spring k [N/m]:
    (contact duration [s], rebound speed / approach speed, contact force in mid-contact [N])."""
    r, rho, v = 0.01, 2500.0, 0.5
    m = rho * 4.0 / 3.0 * math.pi * r**3
    b = SceneBuilder()
    if wall:
        b.add_spheres([[0.0, 0.0, r]], r, density=rho, velocity=[[0.0, 0.0, -v]])
    else:
        b.add_spheres([[0.0, 0.0, 0.0], [2 * r, 0.0, 0.0]], r, density=rho,
                      velocity=[[0.5 * v, 0.0, 0.0], [-0.5 * v, 0.0, 0.0]])
    sim = Simulation(b.build(), threads=1, safety_factor=0.02)
    sim.add_contact_model(plugin, {"stiffness": k})
    if wall:
        sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    meff = m if wall else 0.5 * m
    keff = k * plugin.scale
    tc = math.pi * math.sqrt(meff / keff)
    sim.prepare()
    touching, mid = 0, None
    for _ in range(int(3 * tc / sim.dt)):
        sim.step()
        touching += sim.n_contacts
        if mid is None and touching * sim.dt > 0.5 * tc:
            mid = sim.contact_forces()["wall_contact_force" if wall else "contact_force"]
    vel = sim.state.velocity
    rebound = vel[0, 2] if wall else vel[1, 0] - vel[0, 0]
    return touching * sim.dt, rebound / v, mid, tc, v * math.sqrt(meff * keff)


@pytest.fixture
def law_module(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))

    def write(scale):
        (tmp_path / "third_party_spring.py").write_text(LAW.format(scale=scale), encoding="utf-8")
        if "third_party_spring" in sys.modules:
            return importlib.reload(sys.modules["third_party_spring"])
        importlib.invalidate_caches()
        return importlib.import_module("third_party_spring")

    yield write
    sys.modules.pop("third_party_spring", None)


@pytest.mark.parametrize("wall", [False, True], ids=["pair", "wall"])
def test_generated_kernels_give_the_linear_spring_impact(law_module, wall):
    """Duration pi sqrt(m*/k) within 1 %, rebound at the approach speed (an elastic law)
    within 0.1 %, and the snapshot force in mid-contact near its peak m* v omega."""
    plugin = _plugin(law_module(1.0))
    k = 2.0e5
    duration, ratio, mid, tc, peak = _impact(plugin, k, wall)
    assert duration == pytest.approx(tc, rel=0.01)
    assert ratio == pytest.approx(1.0, rel=1e-3)  # leaving at the approach speed
    assert len(mid) == 1
    assert np.linalg.norm(mid[0]) == pytest.approx(peak, rel=0.02)


def test_an_edited_law_is_compiled_afresh(law_module):
    """The generated file is named by the law's source: a changed law (its spring 4x
    stiffer) gives a new file and the halved contact duration, not the cached kernels."""
    first = law_module(1.0)
    d1 = _impact(_plugin(first), 2.0e5, wall=True)[0]
    path1 = first.pair_kernel.py_func.__code__.co_filename
    second = law_module(4.0)
    d2 = _impact(_plugin(second), 2.0e5, wall=True)[0]
    assert second.pair_kernel.py_func.__code__.co_filename != path1
    assert d2 == pytest.approx(0.5 * d1, rel=0.02)


def test_a_law_without_force_is_refused(tmp_path, monkeypatch):
    from dem_core.kernels.law_kernels import build

    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "half_law.py").write_text("def begin():\n    pass\n", encoding="utf-8")
    importlib.invalidate_caches()
    mod = importlib.import_module("half_law")
    try:
        with pytest.raises(TypeError, match="must define force"):
            build(mod.__name__)
    finally:
        sys.modules.pop("half_law", None)
