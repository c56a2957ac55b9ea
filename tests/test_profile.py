"""``demrun --profile`` (dem_core.profile): the table's rows, the same run with and without
it, hooks that a stage removes, and what it refuses."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import linear

from dem_core import Simulation
from dem_core.cli import main
from dem_core.profile import FIRST, REST, Profile
from dem_core.state import SceneBuilder

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenarios" / "two_sphere_impact.yaml"


def _series(out: Path) -> dict:
    with h5py.File(out / "results.h5") as f:
        return {k: v[()] for k, v in f["time_series"].items()}


def test_a_profiled_run_is_the_same_run_and_says_where_its_time_went(tmp_path, capsys):
    assert main([str(SCENE), "--no-progress", "--out", str(tmp_path / "plain")]) == 0
    assert main([str(SCENE), "--no-progress", "--profile", "--out", str(tmp_path / "prof")]) == 0
    err = capsys.readouterr().err
    a, b = _series(tmp_path / "plain"), _series(tmp_path / "prof")
    assert sorted(a) == sorted(b)
    for k in a:  # the same machine, one thread: bit for bit
        assert np.array_equal(a[k], b[k], equal_nan=True), k
    with h5py.File(tmp_path / "prof" / "results.h5") as f:
        g = f["profile"]
        rows = [r.decode() for r in g["row"][()]]
        seconds, calls = g["seconds"][()], g["calls"][()]
        steps, total = int(g.attrs["steps"]), float(g.attrs["step_seconds"])
    assert steps == int(a["step"][-1])  # every step of the run went through the profile
    for row in ("contacts: linear_elastic", "integration", "monitor", FIRST, REST):
        assert row in rows, row
    assert rows[-1] == REST
    assert np.all(seconds >= 0.0)
    assert seconds.sum() == pytest.approx(total, rel=1e-9)  # the rows add up to the loop
    # one integration per step; its first call is in FIRST, counted in its row's calls
    assert calls[rows.index("integration")] == steps
    assert f"profile: {steps} steps" in err and "us/step" in err
    with h5py.File(tmp_path / "plain" / "results.h5") as f:
        assert "profile" not in f


def test_hooks_removed_while_profiled_are_gone_and_the_rest_restored():
    b = SceneBuilder()
    b.add_spheres([[0, 0, 0], [0.0199, 0, 0]], 0.01, 2650.0)
    sim = Simulation(b.build(), threads=1)
    sim.add_contact_model("linear_elastic", linear(1e5))

    class Owner:
        def __init__(self):
            self.calls = 0

        def hook(self, sim):
            self.calls += 1

    a, keep = Owner(), Owner()
    sim.add_hook("post_force", a.hook)
    sim.add_hook("post_integrate", keep.hook)
    kernel = sim.interactions.bindings[0].model.pair_kernel
    p = Profile(sim)
    sim.step(3)
    sim.remove_hooks_of(a)  # a boundary taken out mid-run finds its wrapped hook
    sim.step(2)
    assert (a.calls, keep.calls) == (3, 5)
    assert p.calls["hook post_force: test_hooks_removed_while_profiled_are_gone_and_the_rest_"
                   "restored.<locals>.Owner.hook"] == 3
    p.close()
    assert sim.hooks["post_force"] == [] and sim.hooks["post_integrate"] == [keep.hook]
    assert sim.interactions.bindings[0].model.pair_kernel is kernel
    assert "step" not in vars(sim)
    p.refresh()  # wrapping twice over is harmless: one wrapper per kernel
    p.refresh()
    n = p.calls["integration"]
    sim.step(1)
    assert p.calls["integration"] == n + 1
    p.close()


def test_profile_of_a_sweep_is_refused_with_the_way_out(capsys):
    assert main([str(ROOT / "scenarios" / "sliding.yaml"), "--profile", "--no-progress"]) == 2
    assert "--set sweep=null" in capsys.readouterr().err
