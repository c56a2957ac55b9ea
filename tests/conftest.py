"""Shared helpers for the test suite (SI units throughout)."""

from __future__ import annotations

import fcntl
import math
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from dem_core import SceneBuilder, Simulation


def pytest_configure(config):
    """Under pytest-xdist (the workers inherit this process's environment): GNU OpenMP's
    threads spin for up to 300,000 iterations after each parallel region, so a worker's
    two-thread kernels spin on the core the other worker runs on (a two-thread test took
    17 s instead of 1.3 s, the suite 5.6 instead of 4.6 minutes on 2 cores).  20,000
    spins still span the gap between the kernel launches of one step."""
    if config.getoption("numprocesses", default=None) and not (
            {"GOMP_SPINCOUNT", "OMP_WAIT_POLICY"} & set(os.environ)):
        os.environ["GOMP_SPINCOUNT"] = "20000"


def shared_across_workers(tmp_path_factory, name: str, make):
    """``make(folder)`` computed once per test session, also when pytest-xdist spreads the
    tests that use it over several workers or sets a module fixture up again: the first
    to come computes it under a file lock, in a folder beside the workers' own, and
    pickles the value; the others wait and read it.  For expensive module fixtures; the
    value and the folder are shared, so tests only read them."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # this session's folder, above every worker's
    folder = base / f"shared_{name}"
    with open(base / f"shared_{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        done = folder / "fixture_value.pkl"
        if done.exists():
            return pickle.loads(done.read_bytes())
        folder.mkdir(exist_ok=True)
        value = make(folder)
        done.write_bytes(pickle.dumps(value))
        return value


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
