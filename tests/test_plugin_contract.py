"""The plugin contract (dem_core.contract) over every registered plugin of every group,
built-in or third-party: it loads, its defaults validate, its tiny scene runs.  A
third-party contact law that does not report its wall stiffness is refused (undeclared),
caught (declared but silent), or kept away from servo walls (declared absent)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dem_core import registry
from dem_core.contract import MEMBERS, BoundaryHandle, PressureBoundary, ServoBoundary
from dem_core.plugin_check import check_plugin

ROOT = Path(__file__).resolve().parents[1]
PLUGINS = [(p.category, p.name) for p in registry.list_plugins()]


def test_every_group_has_its_contract_and_plugins():
    assert set(MEMBERS) == set(registry.GROUPS)
    assert {c for c, _ in PLUGINS} == set(registry.GROUPS)


@pytest.mark.parametrize("plugin", PLUGINS, ids=[f"{c}:{n}" for c, n in PLUGINS])
def test_every_registered_plugin_satisfies_its_contract(plugin):
    assert check_plugin(*plugin) == []


def test_the_built_in_handles_declare_their_capabilities(tmp_path):
    """Protocols find boundaries by capability, the core removes them through remove()."""
    from dem_core.scenario import check_file
    from dem_core.scenario.run import build

    path = ROOT / "scenarios" / "membrane_consolidation.yaml"
    sc, params = check_file(path)
    run = build(sc, params, str(path))
    kinds = {type(h).__name__: h for h in run.boundaries}
    assert all(isinstance(h, BoundaryHandle) for h in run.boundaries)
    assert isinstance(kinds["Membrane"], PressureBoundary)
    assert isinstance(kinds["ServoWall"], ServoBoundary)
    assert not isinstance(kinds["Membrane"], ServoBoundary)
    wall = next(h for h in run.boundaries if isinstance(h, ServoBoundary) and h.servo is None)
    hooks = sum(map(len, run.sim.hooks.values()))
    wall.remove(run.sim)
    assert wall.removed and run.sim.wall_kind[wall.index] < 0
    assert sum(map(len, run.sim.hooks.values())) == hooks  # a fixed wall had no hook


def _child(code: str, env) -> dict:
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_third_party_laws_go_through_the_same_contract(installed_thirdparty):
    got = _child("""
import json
from dem_core.plugin_check import check_plugin
names = ['demo_hertz_free', 'demo_broken', 'demo_silent_wall', 'demo_quiet_wall',
         'demo_undeclared_wall']
print(json.dumps({n: check_plugin('contact_model', n) for n in names}))
""", installed_thirdparty)
    assert got["demo_hertz_free"] == [] and got["demo_quiet_wall"] == []
    assert "missing 'pair_kernel'" in " ".join(got["demo_broken"])
    (silent,) = got["demo_silent_wall"]
    assert "declares provides_wall_stiffness" in silent and "wall stiffness of 0" in silent
    (undeclared,) = got["demo_undeclared_wall"]
    assert "must declare provides_wall_stiffness" in undeclared


SERVO = ROOT / "scenarios" / "servo_compression.yaml"


def test_a_servo_wall_refuses_a_law_without_wall_stiffness_before_the_run(installed_thirdparty):
    res = subprocess.run([sys.executable, "-m", "dem_core.cli", str(SERVO), "--check",
                          "--set", "contacts.0.type=demo_quiet_wall",
                          "--set", "contacts.0.params={stiffness: 1.0e5}"],
                         capture_output=True, text=True, env=installed_thirdparty, timeout=600)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "contacts.0.type" in res.stderr and "provides_wall_stiffness" in res.stderr
    assert "Traceback" not in res.stderr


def test_a_servo_wall_pressed_by_a_silent_law_stops_the_run_with_the_reason(
        installed_thirdparty, tmp_path):
    """A law that declares the wall stiffness but does not write it passes --check; the
    servo finds out at the first contact and the run fails, saying why (instead of a
    wall driven at its top speed into the specimen)."""
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "dem_core.cli", str(SERVO), "--no-progress",
                          "--out", str(out), "--set", "contacts.0.type=demo_silent_wall",
                          "--set", "contacts.0.params={stiffness: 1.0e5}",
                          "--set", "stages.0.steps=20000"],
                         capture_output=True, text=True, env=installed_thirdparty, timeout=600)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "report no stiffness" in res.stderr and "Traceback" not in res.stderr
    import h5py

    with h5py.File(out / "results.h5") as f:
        assert f.attrs["status"] == "failed" and "no stiffness" in f.attrs["message"]
