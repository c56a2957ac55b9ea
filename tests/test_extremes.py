"""Stability at the extremes, through ``demrun``: a run either completes with finite
results, its particles where they can be and no energy made from nothing, or the
monitor stops it (exit status 3) with a message naming the step, the body and the
quantity; either way ``results.h5`` holds only finite numbers and says which it was.

The scenes: a 64-sphere packing settling under gravity in a box at 1.0x, 1.5x and 3x its
critical time step (``force_time_step``), at safety factors 0.1 and 0.9 with local damping
0.1 and 0.7; rock next to rubber (a stiffness contrast of
1e4 in one scene); a size ratio of 50; an impact at 100 m/s."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest
import yaml

from dem_core.cli import main
from dem_core.errors import EXIT_BLEW_UP, EXIT_OK
from dem_core.scenario.models import check_file
from dem_core.scenario.run import build

BOX = 0.06  # [m]


def _walls(top=None):
    w = [{"type": "rigid_wall", "params": {"shape": "plane", "point": [0, 0, 0], "normal": n,
                                           "group": "walls"}}
         for n in ([0, 0, 1], [1, 0, 0], [0, 1, 0])]
    w += [{"type": "rigid_wall", "params": {"shape": "plane", "point": p, "normal": n,
                                            "group": "walls"}}
          for p, n in (([BOX, 0, 0], [-1, 0, 0]), ([0, BOX, 0], [0, -1, 0]))]
    if top is not None:
        w.append({"type": "rigid_wall", "params": {"shape": "plane", "point": [0, 0, top],
                                                   "normal": [0, 0, -1], "group": "walls"}})
    return w


def _packing(**over) -> dict:
    d = {"name": "extreme", "groups": ["spheres", "walls"], "gravity": [0.0, 0.0, -9.81],
         "time_step": "auto", "local_damping": 0.1,
         "particles": [{"kind": "lattice", "group": "spheres", "counts": [4, 4, 4],
                        "spacing": 0.0125, "origin": [0.01, 0.01, 0.01], "radius": 0.005,
                        "jitter": 0.0005, "seed": 2, "density": 2650.0}],
         "boundaries": _walls(top=0.1),
         "contacts": [{"type": "linear_elastic", "between": "all",
                       "params": {"normal_stiffness": 1e5, "shear_stiffness": 8.5e4,
                                  "friction_coefficient": 0.5, "restitution_coefficient": 0.5}}],
         "stages": [{"name": "run", "steps": 4000}],
         "outputs": {"record_every": 100, "checkpoint_every": 0}}
    d.update(over)
    return d


def _run(tmp_path, d, capsys):
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    rc = main([str(f), "--no-progress", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    with h5py.File(tmp_path / "out" / "results.h5") as h:
        status = str(h.attrs["status"])
        series = {k: v[()] for k, v in h["time_series"].items()}
        results = {k: v[()] for k, v in h["results"].items()} if "results" in h else {}
    for name, v in {**series, **results}.items():
        v = np.asarray(v)
        if v.dtype.kind in "fi":
            if name.endswith("unbalanced_force_ratio"):  # inf in free flight, by definition
                v = v[~np.isposinf(v)]
            if v.size and np.isnan(v).all():  # a quantity undefined throughout (a plane's area)
                continue
            assert np.isfinite(v).all(), (name, status)  # never a non-finite number kept
    if rc == EXIT_OK:
        assert status == "completed"
    else:
        assert rc == EXIT_BLEW_UP and status == "blew_up", (rc, status, err[-2000:])
        # the message names where and what
        assert "step " in err and "body " in err, err[-2000:]
        assert any(q in err for q in ("overlap", "speed", "position", "velocity", "energy",
                                      "non-finite")), err[-2000:]
    return rc, series, err


def _final(tmp_path) -> tuple[np.ndarray, float]:
    """The last snapshot's particle positions [m] and total mass [kg]."""
    last = sorted((tmp_path / "out" / "snapshots").glob("snapshot_*.h5"))[-1]
    with h5py.File(last) as h:
        return h["position"][()], float(h["body_mass"][()].sum())


def _assert_stable(tmp_path, ts, drop=0.05, top=0.1):
    """A completed run stayed physical: every particle inside the box, and the kinetic
    energy never above the potential energy of the whole packing falling ``drop`` [m]
    (nothing made energy from nothing)."""
    x, mass = _final(tmp_path)
    assert np.isfinite(x).all()
    assert (x[:, :2] > -1e-3).all() and (x[:, :2] < BOX + 1e-3).all() and (x[:, 2] > -1e-3).all()
    assert (x[:, 2] < top).all()
    assert np.asarray(ts["kinetic_energy"]).max() <= mass * 9.81 * drop


def _critical(tmp_path, d) -> float:
    f = tmp_path / "probe.yaml"
    f.write_text(yaml.safe_dump(d))
    sc, params = check_file(f, [])
    run = build(sc, params, str(f))
    return run.sim.critical_time_step()


@pytest.mark.parametrize("ratio", [1.0, 1.5, 3.0])
@pytest.mark.parametrize("damping", [0.0, 0.3])
def test_time_step_at_and_beyond_critical(tmp_path, capsys, ratio, damping):
    """At 1.0x, 1.5x and 3x the critical step, with and without local damping (which
    holds some of the growth back): the run stays physical or the monitor stops it;
    undamped at 3x it must stop, and the message says what to do."""
    d = _packing(local_damping=damping)
    crit = _critical(tmp_path, d)
    d.update(time_step=ratio * crit, force_time_step=True)
    rc, ts, err = _run(tmp_path, d, capsys)
    if rc == EXIT_OK:
        _assert_stable(tmp_path, ts)
    else:
        assert "critical" in err  # says what to do about it
    if ratio == 3.0 and damping == 0.0:
        assert rc == EXIT_BLEW_UP


@pytest.mark.parametrize("safety", [0.1, 0.9])
@pytest.mark.parametrize("damping", [0.1, 0.7])
def test_safety_factor_and_local_damping_at_their_extremes(tmp_path, capsys, safety, damping):
    """The automatic step at 0.1x and 0.9x critical, local damping 0.1 and 0.7: the
    packing settles and stays physical (0.9x is below the single-contact bound, and the
    dashpot's reduction of it is in the estimate)."""
    rc, ts, _ = _run(tmp_path, _packing(safety_factor=safety, local_damping=damping), capsys)
    assert rc == EXIT_OK
    _assert_stable(tmp_path, ts)


@pytest.mark.parametrize("stiff", ["sphere", "wall"])
def test_rock_next_to_rubber_stiffness_contrast_1e4(tmp_path, capsys, stiff):
    """Half the spheres rock (E = 1e10 Pa), half rubber (E = 1e6 Pa), or rock spheres on
    a rubber-lined base: the automatic step follows the stiffest contact and the
    packing settles (no escape, no energy from nothing)."""
    d = _packing()
    d["groups"] = ["rock", "rubber", "walls"]
    d["particles"][0]["group"] = "rock"
    soft = dict(d["particles"][0], group="rubber", origin=[0.016, 0.016, 0.06], counts=[3, 3, 2],
                seed=3)
    d["particles"].append(soft)
    e_rock, e_rubber = 1e10, 1e6
    law = {"stiffness_ratio": 1.167, "friction_coefficient": 0.5, "restitution_coefficient": 0.5}
    d["contacts"] = [
        {"type": "linear_elastic", "between": [["rock", "rock"]],
         "params": {"effective_modulus": e_rock, **law}},
        {"type": "linear_elastic", "between": [["rock", "rubber"], ["rubber", "rubber"]],
         "params": {"effective_modulus": e_rubber, **law}},
        {"type": "linear_elastic", "between": [["rock", "walls"], ["rubber", "walls"]],
         "params": {"effective_modulus": e_rock if stiff == "wall" else e_rubber, **law}}]
    d["particles"][0].update(spacing=0.01001, origin=[0.01, 0.01, 0.005], jitter=0.0)  # touching
    d["particles"][1].update(origin=[0.016, 0.016, 0.045], spacing=0.01001, jitter=0.0)
    d["stages"] = [{"name": "run", "steps": 6000}]
    rc, ts, _ = _run(tmp_path, d, capsys)
    assert rc == EXIT_OK
    assert ts["contacts"][-1] > 16  # loaded from the first steps (the base layer alone: 16)
    _assert_stable(tmp_path, ts, drop=0.001)


def test_size_ratio_50(tmp_path, capsys):
    """A 25 mm sphere among 0.5 mm ones (ratio 50) settling on a base: the broad phase
    and the time step handle it, the run completes and nothing escapes the box."""
    d = _packing()
    d["particles"] = [
        {"kind": "explicit", "group": "spheres", "positions": [[0.03, 0.03, 0.02499]],
         "radius": 0.025, "density": 2650.0},
        {"kind": "lattice", "group": "spheres", "counts": [20, 20, 3], "spacing": 0.0028,
         "origin": [0.002, 0.002, 0.053], "radius": 0.0005, "jitter": 0.0001, "seed": 4,
         "density": 2650.0}]
    d["boundaries"] = _walls(top=0.09)
    d["stages"] = [{"name": "run", "steps": 3000}]
    rc, ts, _ = _run(tmp_path, d, capsys)
    assert rc == EXIT_OK
    assert ts["contacts"][-1] > 0  # the big sphere on its base
    _assert_stable(tmp_path, ts, drop=0.01, top=0.09)


def test_impact_at_100_m_per_s(tmp_path, capsys):
    """A 5 mm sphere at 100 m/s onto a plate (E = 1e8 Pa): the automatic step keeps its
    travel per step a small fraction of the radius, and the impact either completes (a
    rebound, the overlap below the monitor's limit) or is stopped naming the overlap."""
    d = _packing(gravity=[0.0, 0.0, 0.0], local_damping=0.0)
    d["particles"] = [{"kind": "explicit", "group": "spheres", "positions": [[0.03, 0.03, 0.0101]],
                       "radius": 0.005, "density": 2650.0, "velocities": [[0.0, 0.0, -100.0]]}]
    d["contacts"] = [{"type": "linear_elastic", "between": "all",
                      "params": {"effective_modulus": 1e8, "stiffness_ratio": 1.167,
                                 "friction_coefficient": 0.5, "restitution_coefficient": 0.5}}]
    d["boundaries"] = _walls()
    d["stages"] = [{"name": "run", "steps": 3000}]
    d["outputs"]["record_every"] = 5
    rc, ts, err = _run(tmp_path, d, capsys)
    ke = np.asarray(ts["kinetic_energy"])
    ke0 = 0.5 * 2650.0 * 4.0 / 3.0 * math.pi * 0.005**3 * 100.0**2  # [J]
    if rc == EXIT_OK:
        x = _final(tmp_path)[0]
        assert x[0, 2] > 0.0  # it did not pass through the plate
        # about 11 steps per contact: e within 10 % (benchmarks/restitution_dt.py)
        assert math.sqrt(ke[-1] / ke0) == pytest.approx(0.5, rel=0.1)
    else:
        assert "overlap" in err
    assert ke.max() <= ke0 * (1 + 1e-9)
