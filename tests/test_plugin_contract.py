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
    """Run ``code`` in a child process; its last line of output (JSON), with its stderr."""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    return {**json.loads(res.stdout.strip().splitlines()[-1]), "stderr": res.stderr}


SERVO = ROOT / "scenarios" / "servo_compression.yaml"


def test_third_party_laws_go_through_the_same_contract(installed_thirdparty, tmp_path):
    """In one child process with the demo distribution installed: each law through the
    contract; a law that declares no wall stiffness refused by a servo wall before the
    run; a law that declares it but stays silent stops the servo run with the reason
    (instead of a wall driven at its top speed into the specimen)."""
    got = _child(f"""
import json
from dem_core.plugin_check import check_plugin
from dem_core.cli import main
names = ['demo_hertz_free', 'demo_broken', 'demo_silent_wall', 'demo_quiet_wall',
         'demo_undeclared_wall']
out = {{n: check_plugin('contact_model', n) for n in names}}
law = ['--set', 'contacts.0.params={{stiffness: 1.0e5}}']
out['quiet_check'] = main([{str(SERVO)!r}, '--check', '--set', 'contacts.0.type=demo_quiet_wall'] + law)
out['silent_run'] = main([{str(SERVO)!r}, '--no-progress', '--out', {str(tmp_path / "run")!r},
                          '--set', 'contacts.0.type=demo_silent_wall', '--set',
                          'stages.0.steps=20000'] + law)
print(json.dumps(out))
""", installed_thirdparty)
    assert got["demo_hertz_free"] == [] and got["demo_quiet_wall"] == []
    assert "missing 'pair_kernel'" in " ".join(got["demo_broken"])
    (silent,) = got["demo_silent_wall"]
    assert "declares provides_wall_stiffness" in silent and "wall stiffness of 0" in silent
    (undeclared,) = got["demo_undeclared_wall"]
    assert "must declare provides_wall_stiffness" in undeclared
    assert got["quiet_check"] == 2 and got["silent_run"] == 1
    stderr = got["stderr"]
    assert "contacts.0.type" in stderr and "provides_wall_stiffness" in stderr
    assert "report no stiffness" in stderr and "Traceback" not in stderr
    import h5py

    with h5py.File(tmp_path / "run" / "results.h5") as f:
        assert f.attrs["status"] == "failed" and "no stiffness" in f.attrs["message"]
