"""Protocols run from scenarios: a protocol's own criterion ends a stage, its headline
results land in /results and its columns in the time series, its state survives a
checkpoint; snapshots carry contact forces (issue 3, items 1 and 3)."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from dem_core.cli import main

ROOT = Path(__file__).resolve().parents[1]
SERVO = ROOT / "scenarios" / "servo_compression.yaml"
R_CYL = 0.045  # the scenario's cylinder and plate radius [m]
TARGET = 2.0e4  # its target stress [Pa]
FAST = ["--set", "boundaries.2.params.servo.tolerance=0.01",
        "--set", "protocol.params.unbalanced_ratio=0.01"]


@pytest.fixture(scope="module")
def servo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("servo") / "run"
    assert main([str(SERVO), "--no-progress", "--out", str(out),
                 "--set", "outputs.contact_forces=true"] + FAST) == 0
    return out


def test_protocol_criterion_ends_the_stage_and_writes_results(servo_run):
    with h5py.File(servo_run / "results.h5") as f:
        assert f["stages/stopped_by"][0].decode() == "protocol"
        steps = int(f["stages/steps"][0])
        assert 0 < steps < 60000
        r = f["results"]
        assert r["converged"][()] == 1 and r["steps_to_converge"][()] == steps
        assert r["stress"].attrs["units"] == "Pa"
        assert r["stress"][0] == pytest.approx(TARGET, rel=0.01)
        assert r["unbalanced_force_ratio"][()] < 0.01
        # the plate's stress measured independently: its normal force over its area
        top = f["time_series/wall_force"][-1, 2]
        assert top[2] / (math.pi * R_CYL**2) == pytest.approx(TARGET, rel=0.01)  # pushed up
        # the protocol's own column, one row per record
        ts = f["time_series"]
        assert ts["servo_stress"].attrs["units"] == "Pa"
        assert ts["servo_stress"].shape == (len(ts["step"]), 1)
        assert ts["servo_stress"][-1, 0] == r["stress"][0]


def test_snapshot_contact_forces_balance_each_particle(servo_run):
    snap = sorted((servo_run / "snapshots").glob("*.h5"))[-1]
    with h5py.File(snap) as s, h5py.File(servo_run / "results.h5") as f:
        n = len(s["position"])
        ij, fc = s["contact_pairs"][()], s["contact_force"][()]
        nrm, pt = s["contact_normal"][()], s["contact_point"][()]
        wp, fw = s["wall_contact_pairs"][()], s["wall_contact_force"][()]
        pos, rad = s["position"][()], s["radius"][()]
        assert s["contact_force"].attrs["units"] == "N"
        # repulsive: the force on i points away from j
        assert np.all(np.einsum("ij,ij->i", fc, nrm) < 0.0)
        # the contact point lies on the segment between the centres
        for end in (0, 1):
            d = np.linalg.norm(pt - pos[ij[:, end]], axis=1)
            assert np.all(d <= rad[ij[:, end]] * (1 + 1e-12))
        net = np.zeros((n, 3))
        np.add.at(net, ij[:, 0], fc)
        np.add.at(net, ij[:, 1], -fc)
        np.add.at(net, wp[:, 1], fw)
        # no gravity, at equilibrium (the run stopped at an unbalanced ratio < 0.01)
        touching = np.unique(np.r_[ij.ravel(), wp[:, 1]])
        mean_f = np.mean(np.linalg.norm(np.r_[fc, fw], axis=1))
        assert np.mean(np.linalg.norm(net[touching], axis=1)) < 0.01 * mean_f
        # per wall, the stored contacts add up to the force the wall received
        wall_force = f["time_series/wall_force"][-1]
        for w in range(3):
            on_w = -fw[wp[:, 0] == w].sum(axis=0)
            assert np.linalg.norm(on_w - wall_force[w]) < 1e-3 * np.linalg.norm(wall_force[w])


def test_protocol_state_survives_a_kill_and_restart(tmp_path):
    """Killed after a checkpoint and restarted, the protocol stops the stage at the same
    step with the same results as an uninterrupted run (its check counter is kept)."""
    a, b = tmp_path / "a", tmp_path / "b"
    every = ["--set", "outputs.checkpoint_every=4000"]
    assert main([str(SERVO), "--no-progress", "--out", str(a)] + FAST + every) == 0
    cmd = [sys.executable, "-m", "dem_core.cli", str(SERVO), "--no-progress", "--out", str(b)] \
        + FAST + every
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (b / "checkpoint.h5").exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.kill()
    proc.wait(timeout=30)
    with h5py.File(b / "checkpoint.h5") as f:
        at = int(f.attrs["step_count"])
    with h5py.File(a / "results.h5") as fa:
        if at >= int(fa["stages/steps"][0]):
            pytest.skip("the run finished before it could be killed")
    assert main(["--restart", str(b / "checkpoint.h5"), "--no-progress"]) == 0
    with h5py.File(a / "results.h5") as fa, h5py.File(b / "results.h5") as fb:
        assert fb["stages/stopped_by"][0].decode() == "protocol"
        for name in ("stress", "steps_to_converge", "unbalanced_force_ratio"):
            assert np.array_equal(fa["results"][name][()], fb["results"][name][()]), name
        assert np.array_equal(fa["time_series/servo_stress"][()][-5:],
                              fb["time_series/servo_stress"][()][-5:])
