"""Shared helpers for the test suite (SI units throughout)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from dem_core import SceneBuilder, Simulation


def linear(kn: float, ks: float | None = None, mu: float = 0.5, e: float = 1.0) -> dict:
    """linear_elastic parameters given by stiffness [N/m]."""
    return dict(normal_stiffness=kn, shear_stiffness=kn / 1.167 if ks is None else ks,
                friction_coefficient=mu, restitution_coefficient=e)


def sphere_mass(r: float, rho: float) -> float:
    return rho * 4.0 / 3.0 * math.pi * r**3


def make_sim(positions, radius, rho=2500.0, velocities=None, params=None, threads=1, **kw):
    b = SceneBuilder()
    b.add_spheres(positions, radius, density=rho, velocity=velocities)
    sim = Simulation(b.build(), threads=threads, **kw)
    sim.add_contact_model("linear_elastic", params or linear(1e5))
    return sim


@pytest.fixture
def sim_factory():
    return make_sim


PLUGIN_SRC = Path(__file__).resolve().parent / "data" / "thirdparty_plugin"


@pytest.fixture(scope="session")
def installed_thirdparty(tmp_path_factory):
    """Really install the demo distribution (pip, no network, no build isolation) into a
    private target folder and expose it on PYTHONPATH of child processes."""
    target = tmp_path_factory.mktemp("site")
    res = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index",
                          "--no-build-isolation", "--target", str(target), str(PLUGIN_SRC)],
                         capture_output=True, text=True, timeout=600)
    if res.returncode != 0:
        pytest.fail("pip could not install the demo plugin:\n" + res.stdout + res.stderr)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(target), env.get("PYTHONPATH", "")])
    return env
