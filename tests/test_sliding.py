"""The inclined-plane sliding test (issue 6, items 1 and 4): Coulomb's tan(alpha) = mu for a
block that cannot roll and for a flat-faced clast, the paper's 20-angle procedure as a
scenario sweep with mean and spread, the going-back to finer friction steps surviving a
checkpoint, the resting face of a clump, and clear errors for bad set-ups."""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from dem_core.cli import main
from dem_core.scenario import ScenarioError, check_file
from dem_core.scenario.run import STOP, StopRequested, apply_changes_until, build, run_stages

ROOT = Path(__file__).resolve().parents[1]
BLOCK = ROOT / "scenarios" / "sliding" / "block_wall.yaml"
CLAST_WALL = ROOT / "scenarios" / "sliding" / "clast_wall.yaml"
MEMBRANE_WALL = ROOT / "scenarios" / "sliding.yaml"


def _slip_angle(mu: float) -> float:
    return math.degrees(math.atan(mu))


def test_block_that_cannot_roll_slips_at_tan_alpha_over_a_sweep(tmp_path):
    """Three slope angles as the scenario's sweep (two worker processes): each friction
    coefficient at slip is within one friction step below tan(alpha) (the level on which
    it slips lies below the threshold, the one before above it), so the slope it implies
    is within 1 degree; the summary has one value per angle, mean and spread."""
    out = tmp_path / "block"
    assert main([str(BLOCK), "--no-progress", "--out", str(out), "--workers", "2"]) == 0
    with h5py.File(out / "results.h5") as f:
        assert f.attrs["status"] == "completed"
        alpha = f["sweep/values"][()]
        mu = f["results/friction_coefficient"][()]
        step = f["results/friction_step"][()]
        assert np.all(f["results/slipped"][()] == 1)
        assert f["results/friction_coefficient_mean"][()] == pytest.approx(mu.mean())
        assert f["results/friction_coefficient_std"][()] == pytest.approx(mu.std(ddof=1))
        assert np.all(f["results/restores"][()] >= 1)  # it went back to finer steps
    tan = np.tan(np.radians(alpha))
    assert np.all(mu < tan) and np.all(mu >= tan - step - 1e-9), (mu, tan)
    for a, m in zip(alpha, mu):
        assert abs(_slip_angle(m) - a) < 1.0


@pytest.mark.slow  # 10 s; the block and membrane-piece tests cover the threshold
def test_flat_faced_clast_on_a_plate_slips_at_tan_alpha(tmp_path):
    """A clump of a scanned stone laid on its flattest face (free to turn) slides as a
    block: the friction at slip is within one step below tan(alpha), within 1 degree."""
    out = tmp_path / "clast"
    assert main([str(CLAST_WALL), "--no-progress", "--out", str(out), "--set", "sweep=null"]) == 0
    with h5py.File(out / "results.h5") as f:
        mu = float(f["results/friction_coefficient"][()])
        a = float(f["results/slope_angle"][()])
        assert f["results/slipped"][()] == 1
    assert math.tan(math.radians(a)) - 0.01 - 1e-9 <= mu < math.tan(math.radians(a))
    assert abs(_slip_angle(mu) - a) < 1.0


def test_membrane_piece_on_a_plate_slips_at_tan_alpha(tmp_path):
    """The shipped membrane-wall test, one angle, a 15 x 15 mm piece: the bonded sheet on
    a flat plate slides as a block (within one friction step, 1 degree), and its energy
    account closes: gravity's work went to friction and damping (measured balance 2e-12)."""
    out = tmp_path / "mw"
    small = ["--set", "boundaries.0.params.length=0.015", "--set", "boundaries.0.params.width=0.015",
             "--set", "outputs.energy=true"]
    assert main([str(MEMBRANE_WALL), "--no-progress", "--out", str(out), "--set", "sweep=null"]
                + small) == 0
    with h5py.File(out / "results.h5") as f:
        mu = float(f["results/friction_coefficient"][()])
        a = float(f["results/slope_angle"][()])
        assert f["results/energy_account_complete"][()] == 1.0
        assert f["results/energy_balance_error"][()] < 1e-3
        ts = f["time_series"]
        assert ts["energy_dissipated_friction"][-1] > 0.5 * ts["energy_work_gravity"][-1] > 0.0
    assert math.tan(math.radians(a)) - 0.01 - 1e-9 <= mu < math.tan(math.radians(a))


def test_going_back_survives_a_checkpoint_bit_for_bit(tmp_path):
    """Stopped after it has gone back once (its snapshots travel in the checkpoint) and
    continued, the run ends with the same results and state as an uninterrupted one."""
    from dem_core.io import checkpoint as ckpt

    over = ["sweep=null", "protocol.params.slope_angle=25.0"]
    sc, params = check_file(BLOCK, over)
    whole = build(sc, params, str(BLOCK))
    run_stages(whole, progress=False)

    sc, params = check_file(BLOCK, over)
    first = build(sc, params, str(BLOCK))
    crit = first.protocol.criterion

    def stop_after_going_back(sim):
        done = crit(sim)
        if first.protocol.restores == 1 and first.protocol.levels >= 2:
            STOP["requested"] = "test stop"
        return done

    first.protocol.criterion = stop_after_going_back
    text = yaml.safe_dump(sc.model_dump(mode="json"), sort_keys=False)
    path = tmp_path / "checkpoint.h5"
    try:
        with pytest.raises(StopRequested) as stop:
            run_stages(first, progress=False)
    finally:
        STOP["requested"] = None
    assert first.protocol.snaps  # what has to travel
    ckpt.save(path, first, stop.value.stage_index, stop.value.stage_done, text, str(BLOCK))

    sc, params = check_file(BLOCK, over)
    second = build(sc, params, str(BLOCK))
    apply_changes_until(second, stop.value.stage_index)
    ckpt.restore(path, second)
    run_stages(second, progress=False, resume=(stop.value.stage_index, stop.value.stage_done))
    a, b = whole.results(), second.results()
    for name in ("friction_coefficient", "levels", "restores"):
        assert a[name][0] == b[name][0], name
    assert whole.sim.step_count == second.sim.step_count
    assert np.array_equal(whole.sim.state.position, second.sim.state.position)


def test_trial_friction_too_low_is_reported(tmp_path):
    out = tmp_path / "low"
    assert main([str(BLOCK), "--no-progress", "--out", str(out), "--set", "sweep=null",
                 "--set", "protocol.params.trial_friction=0.1"]) == 0
    with h5py.File(out / "results.h5") as f:
        assert f["results/slipped"][()] == 0
        assert np.isnan(f["results/friction_coefficient"][()])
        assert "raise trial_friction" in f["results/message"][()].decode()


@pytest.mark.parametrize("change, words", [
    (["gravity=[0, 0, 0]"], ["protocol:", "needs gravity"]),
    (["protocol.params.upper_group=rocks"], ["protocol.params.upper_group", "rocks", "not declared"]),
    (["protocol.params.upper_group=plate"], ["protocol.params", "must differ"]),
    (["protocol.params.coarse_step=0.001"], ["protocol.params", "coarse_step"]),
    (["protocol.params.upper_group=plate", "protocol.params.lower_group=block"],
     ["protocol (sliding)", "no particle is in upper_group"]),
])
def test_bad_sliding_set_ups_are_named_before_any_run(change, words):
    over = ["sweep=null"] + change
    with pytest.raises(ScenarioError) as err:
        sc, params = check_file(BLOCK, over)
        build(sc, params, str(BLOCK))
    for w in words:
        assert w in str(err.value), (w, str(err.value))


def test_resting_face_of_a_square_of_spheres():
    """Four equal spheres (radius r) at (+-a, +-a, 0) and a fifth above them: the clump
    rests on the square face, the plane tangent to the four from below, at height
    h = r + z_com; it tips at atan(a / h)."""
    from dem_core.shapes.clump import ClumpTemplate, resting_face, rotation_onto

    r, a = 0.01, 0.02
    pos = np.array([[a, a, 0], [a, -a, 0], [-a, a, 0], [-a, -a, 0], [0, 0, 0.015]], float)
    com = pos.mean(axis=0)  # equal spheres, density on the pebbles here
    pos -= com
    t = ClumpTemplate(position=pos, radius=np.full(5, r), volume=5 * 4 / 3 * math.pi * r**3,
                      principal_inertia_per_density=np.ones(3), rotation=np.eye(3),
                      centroid=np.zeros(3), equivalent_diameter=0.05, union_volume=0.0,
                      template_equivalent_diameter=0.05, distance=100.0, ratio=1.0)
    rf = resting_face(t)
    h = r + com[2]
    assert rf.normal == pytest.approx([0, 0, -1], abs=1e-6)
    assert rf.height == pytest.approx(h, rel=1e-12)
    assert rf.n_support == 4
    assert rf.tipping_angle == pytest.approx(math.degrees(math.atan(a / h)), abs=1e-6)
    from dem_core.kernels.rotation import rotate_many

    for target in ([0, 0, 1], [0, 0, -1], [1, 0, 0]):  # incl. the half turn
        q = rotation_onto(rf.normal, target)
        assert rotate_many(q[None], rf.normal[None])[0] == pytest.approx(target, abs=1e-12)


def test_sweep_summary_keeps_each_run_and_names_failures(tmp_path):
    """A sweep whose runs all complete has status completed; each run is reachable through
    the summary's external links."""
    out = tmp_path / "s"
    assert main([str(BLOCK), "--no-progress", "--out", str(out), "--workers", "1",
                 "--set", "sweep.values=[20.0, 20.0]"]) == 0
    with h5py.File(out / "results.h5") as f:
        # two equal angles get two folders and equal results
        mu = f["results/friction_coefficient"][()]
        assert mu[0] == mu[1]
        assert f["results/friction_coefficient_std"][()] == 0.0
        assert f["runs/00/results/slope_angle"][()] == 20.0
        assert f["runs/01"].attrs["status"] == "completed"


def test_sweep_summary_names_runs_whose_protocol_found_no_answer(tmp_path):
    """A trial friction below tan(alpha): every run completes but finds no friction; the
    summary keeps NaN for them and says why in its message."""
    out = tmp_path / "s"
    assert main([str(BLOCK), "--no-progress", "--out", str(out), "--workers", "1",
                 "--set", "sweep.values=[20.0, 25.0]",
                 "--set", "protocol.params.trial_friction=0.1"]) == 0
    with h5py.File(out / "results.h5") as f:
        assert np.all(np.isnan(f["results/friction_coefficient"][()]))
        msg = f.attrs["message"]
        assert "run 0 (protocol.params.slope_angle=20.0)" in msg and "raise trial_friction" in msg
        assert "run 1 (protocol.params.slope_angle=25.0)" in msg
