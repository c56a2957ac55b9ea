"""Plugin discovery through entry points (issue 2, item 7)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dem_core import registry

HERE = Path(__file__).resolve().parent
PLUGIN_SRC = HERE / "data" / "thirdparty_plugin"


def test_builtin_plugins_are_listed_with_their_distribution():
    names = {(p.category, p.name): p for p in registry.list_plugins()}
    for key in [("contact_model", "linear_elastic"), ("boundary", "rigid_wall"),
                ("protocol", "servo_compression")]:
        assert key in names
        assert names[key].distribution == "dem-geomech"


@pytest.mark.parametrize("category", sorted(registry.GROUPS))
def test_every_registered_builtin_satisfies_its_interface(category):
    for info in registry.list_plugins(category):
        if info.distribution == "dem-geomech":
            registry.load(category, info.name)  # raises PluginError if not


def test_unknown_plugin_names_the_known_ones():
    with pytest.raises(registry.PluginError, match="known: .*linear_elastic"):
        registry.load("contact_model", "linear_elastik")


def _run(code: str, env=None) -> str:
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True, timeout=600)
    return res.stdout


def test_listing_imports_nothing_and_a_scene_imports_only_what_it_names():
    code = """
import sys, json
from dem_core import registry
registry.list_plugins()
listed = [m for m in sys.modules if m.startswith('dem_plugins')]
from dem_core import SceneBuilder, Simulation
b = SceneBuilder(); b.add_spheres([[0, 0, 0], [0.05, 0, 0]], 0.01, density=1000.0)
sim = Simulation(b.build(), dt=1e-5)
sim.add_contact_model('linear_elastic', dict(normal_stiffness=1e3, shear_stiffness=1e3,
                                             friction_coefficient=0.5))
sim.step(2)
print(json.dumps({'listed': listed, 'after': sorted(m for m in sys.modules if m.startswith('dem_plugins'))}))
"""
    out = json.loads(_run(code).strip().splitlines()[-1])
    assert out["listed"] == []
    assert "dem_plugins.contact.linear_elastic" in out["after"]
    assert not any("rigid_wall" in m or "protocol" in m for m in out["after"])


def test_thirdparty_plugin_is_discovered_loaded_and_runs(installed_thirdparty):
    code = """
import json
import numpy as np
from dem_core import registry, SceneBuilder, Simulation
info = {p.name: p.distribution for p in registry.list_plugins('contact_model')}
b = SceneBuilder()
b.add_spheres([[0, 0, 0], [0.0199, 0, 0]], 0.01, density=1000.0)
sim = Simulation(b.build(), dt=1e-5, record_body_forces=True)
sim.add_contact_model('demo_hertz_free', dict(stiffness=100.0))
sim.step(1)
print(json.dumps({'info': info, 'fx': float(sim.state.body_force[1, 0])}))
"""
    out = json.loads(_run(code, installed_thirdparty).strip().splitlines()[-1])
    assert out["info"]["demo_hertz_free"] == "demo-dem-plugin"
    assert out["fx"] == pytest.approx(100.0 * 1e-4, rel=1e-9)  # k * overlap, pushing j away


def test_thirdparty_plugin_missing_interface_is_named(installed_thirdparty):
    code = """
from dem_core import registry
try:
    registry.load('contact_model', 'demo_broken')
except registry.PluginError as e:
    print(e)
"""
    msg = _run(code, installed_thirdparty)
    assert "demo_broken" in msg
    for attr in ("history_width", "pack", "stiffness", "pair_kernel"):
        assert f"missing '{attr}'" in msg
