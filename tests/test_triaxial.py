"""The triaxial protocol: layered preparation, consolidation and shear from one YAML, the
series of pressures from one specimen (sweep.from_stage), Eq. 22's deviator load, bad
input refused before anything runs, and scenes that lose and gain bodies."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from conftest import shared_across_workers

from dem_core.runner import run_scenario

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios" / "triaxial.yaml"


def _tiny(tmp_path: Path, edits: dict | None = None, name: str = "tiny.yaml") -> Path:
    """scenarios/triaxial.yaml made small: about 26 clasts of the coarse templates (6-15
    pebbles) in one layer in a 60 mm cylinder at e = 0.56, the rigid servo cylinder, 1 %
    of shear at 0.5 1/s."""
    d = yaml.safe_load(SCEN.read_text())
    d.pop("sweep")
    d["max_overlap_ratio"] = 0.9
    p = d["protocol"]["params"]
    p["boundary"] = "rigid"
    p["clasts"]["templates"] = [str(ROOT / "scenarios" / "templates" / f"coarse_{s}.clump.h5")
                                for s in ("AAA", "E22", "E34")]
    p["clasts"]["size"] = 0.02
    p["preparation"].update(radius=0.03, height=0.06, layers=1, rebound_tolerance=0.01,
                            void_ratio=0.56)
    p.update(strain_rate=0.5, axial_strain=0.01, unbalanced_ratio=1e-2, hold_checks=1,
             pressure_tolerance=5e-3)
    d["boundaries"][1]["params"]["radius"] = 0.03
    d["outputs"] = {"record_every": 100, "checkpoint_every": 0}
    for st in d["stages"]:  # the outputs here decide
        st.pop("snapshot_every", None)
    for key, value in (edits or {}).items():
        node = d
        *path, last = key.split(".")
        for k in path:
            node = node[int(k)] if isinstance(node, list) else node[k]
        node[last] = value
    f = tmp_path / name
    f.write_text(yaml.safe_dump(d))
    return f


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    def make(tmp):
        f = _tiny(tmp)
        return tmp, f, run_scenario(f, out=tmp / "run", progress=False, echo=None)
    return shared_across_workers(tmp_path_factory, "triaxial_tiny", make)


def test_the_tiny_triaxial_prepares_consolidates_and_shears(tiny_run):
    """The layer reaches its design void ratio (the loading plate on the highest clast, so
    within the rebound tolerance above it), the confining and axial stresses meet
    sigma_c within 0.5 % at the end of consolidation, the shear reaches its strain."""
    tmp, f, r = tiny_run
    assert r.status == "completed", r.message
    res = {k: v[0] for k, v in r.results.items()}
    assert res["layers_made"] == 1 and res["layer_attempts"] >= 1 and res["compactions"] >= 1
    h = 0.06
    e_design, tol = 0.56, 0.01
    # solid volume: pi R^2 h / (1 + e) of the design
    assert res["solid_volume"] == pytest.approx(np.pi * 0.03**2 * h / (1 + e_design), rel=1e-9)
    sc = res["confining_pressure"]
    assert abs(res["consolidated_confining_pressure"] / sc - 1) <= 5e-3
    assert abs(res["consolidated_axial_stress"] / sc - 1) <= 5e-3
    assert res["final_axial_strain"] >= 0.01
    # consolidation only compacts the specimen made at most a rebound above its design
    e_max = (1 + e_design) * (h + tol) / h - 1
    assert 0.35 < res["pre_shear_void_ratio"] <= e_max
    assert res["inertia_number"] > 1e-3  # 0.5 1/s: the run warns (checked by its value)
    assert res["peak_friction_angle"] == pytest.approx(
        np.degrees(np.arcsin(3 * res["peak_stress_ratio"] / (6 + res["peak_stress_ratio"]))))


def test_q_is_the_plates_deviator_load_over_the_mean_area(tiny_run):
    """Eq. 22 recomputed from the wall columns alone: q = h (F_top - sigma_c pi r^2) / V
    with V = pi r^2 h of the servo cylinder (round-off of the stress scale)."""
    tmp, f, r = tiny_run
    with h5py.File(r.path) as h:
        ts = h["time_series"]
        shear = np.isfinite(ts["axial_strain"][()])
        force, radius = ts["wall3_force"][()][shear], ts["wall1_radius"][()][shear]
        z_top, z_base = ts["wall3_position"][()][shear], ts["wall0_position"][()][shear]
        q = ts["q"][()][shear]
        sc = float(h["results/confining_pressure"][()])
    height = -z_top - z_base  # the top plate's normal points down: position along -z
    area = np.pi * radius**2
    q_indep = height * (force - sc * area) / (area * height)
    assert shear.sum() > 3
    np.testing.assert_allclose(q, q_indep, rtol=0, atol=1e-9 * (sc + np.abs(q).max()))


def test_pressures_share_one_specimen_and_match_a_straight_run(tiny_run, tmp_path):
    """sweep.from_stage: the preparation runs once (OUT/shared), each pressure starts from
    its checkpoint; a pressure's run equals the same scenario run straight through, bit
    for bit (same machine); the summary has the envelope and the figure."""
    from dem_core.scenario.sweep import run_sweep

    tmp, f, r = tiny_run
    g = _tiny(tmp_path, {"sweep": {"key": "protocol.params.confining_pressure",
                                   "values": [2.5e4, 5.0e4], "from_stage": "consolidate"}})
    code = run_sweep(str(g), "protocol.params.confining_pressure", [2.5e4, 5.0e4], [],
                     tmp_path / "series", executor="serial", progress=False)
    assert code == 0
    out = tmp_path / "series"
    assert (out / "shared" / "checkpoint.h5").exists() and (out / "triaxial.png").stat().st_size > 0
    with h5py.File(out / "01_protocol.params.confining_pressure=50000.0" / "results.h5") as b, \
            h5py.File(r.path) as a:
        for k in a["results"]:
            if k in ("steps_to_prepare", "compactions", "layers_made", "layer_attempts"):
                continue  # the straight run's preparation results; the fork starts after it
            np.testing.assert_array_equal(a["results"][k][()], b["results"][k][()], err_msg=k)
    with h5py.File(out / "shared" / "results.h5") as s:  # the specimen as made
        e = float(s["results/specimen_void_ratio"][()])
        assert 0.56 - 0.01 <= e <= (1 + 0.56) * (0.06 + 0.01) / 0.06 - 1
    with h5py.File(out / "results.h5") as s:
        assert s["results/peak_stress_ratio"].shape == (2,)
        assert np.isfinite(s["results/envelope_friction_angle"][()])
        # every run prepared nothing: the specimen came from the shared stages
        assert list(s["results/layers_made"][()]) == [1, 1]


@pytest.mark.parametrize("edit, key", [
    ({"protocol.params.preparation.void_ratio": 0.2}, "void_ratio"),
    ({"protocol.params.strain_rate": 0.0}, "strain_rate"),
    ({"protocol.params.confining_pressure": -1.0e4}, "confining_pressure"),
    ({"protocol.params.preparation.height": 0.8}, "compaction_plate"),
    ({"protocol.params.preparation.layers": 3}, "layers"),
    ({"protocol.params.membrane": {"group": "membrane"}}, "membrane"),
    ({"stages.1.gravity": None}, "gravity"),
])
def test_bad_triaxial_input_is_refused_before_anything_runs(tmp_path, edit, key):
    from dem_core.errors import InputError

    f = _tiny(tmp_path, edit)
    with pytest.raises(InputError) as err:
        run_scenario(f, out=tmp_path / "out", progress=False, echo=None)
    assert key in str(err.value)
    assert not (tmp_path / "out" / "results.h5").exists()


def test_a_sweep_value_that_changes_the_shared_stages_is_refused(tmp_path):
    from dem_core.errors import InputError
    from dem_core.scenario.sweep import sweep_jobs

    f = _tiny(tmp_path)
    with pytest.raises(InputError, match="shared stages"):
        sweep_jobs(f, "contacts.0.params.friction_coefficient", [0.3], [], tmp_path / "s",
                   from_stage="consolidate")


def test_dropping_the_last_bodies_keeps_the_others_contacts():
    """Simulation.add_state(keep_bodies=k): the kept bodies' contacts and history stay,
    no pair refers to a dropped particle, the new bodies come after."""
    from dem_core import Simulation
    from dem_core.state import SceneBuilder

    def column(z):
        b = SceneBuilder()
        b.add_spheres([[0.0, 0.0, zz] for zz in z], 0.005, density=2500.0)
        return b.build()

    sim = Simulation(column([0.0051, 0.0153, 0.0255, 0.0357]), gravity=(0, 0, -9.81),
                     local_damping=0.5)
    sim.add_contact_model("linear_elastic", dict(effective_modulus=1e7, stiffness_ratio=1.0,
                                                 friction_coefficient=0.5))
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    sim.prepare()
    sim.step(20000)
    i, j, hist = (a.copy() for a in sim.particle_pairs())
    kept = (i < 2) & (j < 2)
    assert kept.any() and (~kept).any()
    new = sim.add_state(column([0.06]), keep_bodies=2)
    assert list(new) == [2] and sim.state.n_bodies == 3
    i2, j2, h2 = sim.particle_pairs()
    assert np.all(i2 < 2) and np.all(j2 < 2)
    np.testing.assert_array_equal(h2, hist[kept])
    sim.step(20000)  # the new sphere lands on the kept two
    assert sim.state.position[2, 2] < 0.03


# ---------------------------------------------------------------------------- membrane
#: the laboratory curve of the membrane run (a made-up one: only the comparison is tested)
LAB = "axial_strain,stress_ratio,volumetric_strain,confining_pressure\n" + "".join(
    f"{e:.4f},{0.3 + 40 * e:.4f},{0.2 * e:.5f},5.0e4\n" for e in (0.0005, 0.004, 0.008, 0.012,
                                                                   0.05))


def _membrane_edits(**more) -> dict:
    """The tiny scene inside the membrane, shear to 1.5 %, a snapshot every 400 steps (a
    record and a criterion check every 100), a checkpoint every 400."""
    return {"protocol.params.boundary": "membrane", "protocol.params.axial_strain": 0.015,
            "protocol.params.check_every": 100, "protocol.params.lab_curves": ["lab.csv"],
            "outputs": {"record_every": 100, "snapshot_every": 400, "checkpoint_every": 400},
            **more}


@pytest.fixture(scope="module")
def membrane_run(tmp_path_factory):
    def make(tmp):
        (tmp / "lab.csv").write_text(LAB)
        f = _tiny(tmp, _membrane_edits())
        r = run_scenario(f, out=tmp / "run", progress=False, echo=None)
        assert r.status == "completed", r.message
        return tmp, f, r
    return shared_across_workers(tmp_path_factory, "triaxial_membrane", make)


def _snapshots(run_dir: Path) -> list[dict]:
    out = []
    for p in sorted((run_dir / "snapshots").glob("*.h5")):
        with h5py.File(p) as f:
            out.append({"step": int(f.attrs["step"]), **{k: f[k][()] for k in
                                                          ("position", "radius", "group")}})
    return out


def _lattice_of(snap: dict, params):
    """The membrane's lattice (its triangles) for the membrane particles of a snapshot:
    the particles of the membrane group and of its end rings (the plates' group), as
    many rings as the snapshot holds."""
    from dem_plugins.boundary import membrane_lattice as ml

    g = snap["group"]
    mem = np.flatnonzero(g >= 1)  # groups: clasts, membrane, steel (the end rings)
    t, radius = params["membrane"]["thickness"], params["preparation"]["radius"]
    z = snap["position"][mem, 2]
    guess = ml.lattice(radius, float(z.max() - z.min()), t)  # its rings: as many as there are
    rings = len(mem) // guess.per_ring
    lat = ml.lattice(radius, (rings - 1) * guess.spacing_axial, t)
    assert lat.n_particles == len(mem)
    return mem, lat


def test_membrane_volume_strain_is_the_void_volume_change(membrane_run):
    """eps_v (Eq. 21 on the Eq. 18 volume) against the change of the void volume computed
    independently at every snapshot of the shear: the membrane's closed centre surface by
    trimesh, less t/2 x its lateral area (plus the cylinder's t^2/4 pi H), less the clasts'
    solid volume (rigid: constant).  Within 1 % of the change; and the recorded void ratio
    tells the same change (V_s de)."""
    import trimesh

    from dem_plugins.boundary import membrane_lattice as ml

    tmp, f, r = membrane_run
    params = yaml.safe_load(f.read_text())["protocol"]["params"]
    with h5py.File(r.path) as h:
        ts = h["time_series"]
        step, ev, e = ts["step"][()], ts["volumetric_strain"][()], ts["void_ratio"][()]
        vs = float(h["results/solid_volume"][()])
        v0 = ts["specimen_volume"][()][np.isfinite(ev)][0]
    snaps = [s for s in _snapshots(r.path.parent) if s["step"] in set(step[np.isfinite(ev)])]
    assert len(snaps) >= 4
    mem, lat = _lattice_of(snaps[0], params)
    half = 0.5 * params["membrane"]["thickness"]

    def void(s):
        x = s["position"][mem]
        pts, tri = ml.closed_surface(x, lat)
        closed = trimesh.Trimesh(pts, tri, process=False)
        lateral = trimesh.Trimesh(x, lat.triangles, process=False).area
        h = float(x[:, 2].max() - x[:, 2].min())
        return closed.volume - half * lateral + half * half * np.pi * h - vs

    at = {int(k): i for i, k in enumerate(step)}
    void0, i0 = void(snaps[0]), at[snaps[0]["step"]]
    changes = 0
    for s in snaps[1:]:
        dv = void(s) - void0  # m^3, the void volume grows when the specimen dilates
        i = at[s["step"]]
        by_ev = (ev[i0] - ev[i]) * v0  # eps_v = (V_0 - V) / V_0
        assert abs(by_ev - dv) <= 0.01 * abs(dv) + 1e-9 * v0, (s["step"], by_ev, dv)
        assert abs(vs * (e[i] - e[i0]) - dv) <= 0.01 * abs(dv) + 1e-9 * v0
        changes += abs(dv) > 1e-4 * v0
    assert changes >= 2  # the comparison saw real changes, not round-off


def test_no_clast_leaves_and_no_hole_opens_in_the_membrane(membrane_run):
    """At every snapshot from the start of consolidation: every clast pebble's centre is
    inside the membrane (behind the nearest membrane node along its outward normal) and
    between the plates; no triangle of the stretched lattice opens a hole (its
    circumradius stays below t/2: the membrane's hole criterion), and no bond stretches
    beyond the expected_stretch the lattice was checked for."""
    from scipy.spatial import cKDTree

    from dem_plugins.boundary import membrane_lattice as ml

    tmp, f, r = membrane_run
    params = yaml.safe_load(f.read_text())["protocol"]["params"]
    snaps = [s for s in _snapshots(r.path.parent) if (s["group"] == 1).any()]
    assert len(snaps) >= 4
    mem, lat = _lattice_of(snaps[0], params)
    t = params["membrane"]["thickness"]
    rest = np.linalg.norm(np.diff(lat.position[lat.bonds], axis=1)[:, 0], axis=1)
    for s in snaps:
        x, g = s["position"], s["group"]
        clast = g == 0
        m = x[mem]
        normals = np.empty_like(m)
        ml.vertex_normals(m, lat.triangles, normals)
        _, k = cKDTree(m).query(x[clast])
        outward = np.einsum("ij,ij->i", x[clast] - m[k], normals[k])
        assert np.all(outward < 0.0), f"step {s['step']}: {np.sum(outward >= 0)} pebbles outside"
        z = x[clast, 2]
        assert z.min() > m[:, 2].min() - 0.5 * t and z.max() < m[:, 2].max() + 0.5 * t
        a, b, c = (m[lat.triangles[:, j]] for j in range(3))
        la, lb, lc = (np.linalg.norm(u, axis=1) for u in (b - c, c - a, a - b))
        area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
        circum = la * lb * lc / (2.0 * area2)
        hole = circum.max() - 0.5 * t  # > 0: an opening at a triangle's centre
        assert hole < 0.0, (s["step"], hole)
        stretch = np.linalg.norm(np.diff(m[lat.bonds], axis=1)[:, 0], axis=1) / rest - 1.0
        assert stretch.max() <= params["membrane"]["expected_stretch"], s["step"]


def test_the_run_is_compared_with_its_laboratory_curve(membrane_run):
    """lab_curves: the run's q/p and eps_v at the laboratory's axial strains (linear
    interpolation between checks, which here are the records) and their RMS deviation;
    NaN at the strain the run did not reach (5 % > 1.5 %)."""
    tmp, f, r = membrane_run
    with h5py.File(r.path) as h:
        ts, res = h["time_series"], h["results"]
        e1, ratio, ev = (ts[k][()] for k in ("axial_strain", "stress_ratio", "volumetric_strain"))
        x = res["lab_axial_strain"][()]
        run_ratio, run_ev = res["at_lab_stress_ratio"][()], res["at_lab_volumetric_strain"][()]
        lab_ratio = res["lab_stress_ratio"][()]
        rms = float(res["lab_rms_stress_ratio"][()])
    ok = np.isfinite(e1)
    np.testing.assert_allclose(x, [0.0005, 0.004, 0.008, 0.012, 0.05])
    assert np.isnan(run_ratio[-1]) and np.isnan(run_ev[-1])
    scale = np.abs(ratio[ok]).max()
    for y_run, y in ((run_ratio, ratio), (run_ev, ev)):
        np.testing.assert_allclose(y_run[:-1], np.interp(x[:-1], e1[ok], y[ok]), rtol=0,
                                   atol=1e-9 * max(scale, 1e-3))
    assert rms == pytest.approx(np.sqrt(np.mean((run_ratio[:-1] - lab_ratio[:-1]) ** 2)), rel=1e-12)


def test_a_killed_shear_restarts_from_its_checkpoint_bit_for_bit(membrane_run, tmp_path):
    """SIGKILL once a checkpoint of the shear stage is on disk, then --restart: every
    record, stage, result and snapshot equals the uninterrupted run's (same machine)."""
    import signal
    import subprocess
    import sys
    import time

    from test_no_lost_data import _assert_same, _everything

    from dem_core.cli import main

    tmp, f, r = membrane_run
    (tmp_path / "lab.csv").write_text(LAB)
    g = _tiny(tmp_path, _membrane_edits())
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "dem_core.cli", str(g), "--no-progress",
                             "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    deadline, stage = time.monotonic() + 240, -1
    while proc.poll() is None and time.monotonic() < deadline:
        try:
            with h5py.File(out / "checkpoint.h5", "r") as c:
                stage = int(c.attrs["stage_index"])
        except (OSError, KeyError):
            stage = -1
        if stage == 2:
            proc.send_signal(signal.SIGKILL)
            break
        time.sleep(0.005)
    proc.wait(timeout=60)
    assert stage == 2 and proc.returncode == -signal.SIGKILL, proc.stderr.read()
    with h5py.File(out / "results.h5") as h:
        assert h.attrs["status"] == "running"
    assert main(["--restart", str(out / "checkpoint.h5"), "--no-progress"]) == 0
    _assert_same(_everything(r.path.parent), _everything(out))


def test_a_void_ratio_these_clasts_cannot_reach_stops_the_plate_and_says_so(tmp_path, capsys):
    """Spheres of 20 mm in a 60 mm cylinder pressed towards a void ratio of 0.36 (a solid
    fraction no such packing reaches): the plate gives up its stroke when a sphere is
    pressed to half the monitor's overlap limit, not at a blow-up, and the run stops
    naming the void ratio, where the plate stopped and what to change."""
    from dem_core.cli import EXIT_OK, main

    spheres = [str(ROOT / "scenarios" / "templates" / f"sphere_{s}.clump.h5")
               for s in ("AAA", "E22", "E34")]
    f = _tiny(tmp_path, {"protocol.params.clasts.templates": spheres,
                         "protocol.params.preparation.void_ratio": 0.36,
                         "protocol.params.preparation.max_compactions": 1,
                         "protocol.params.preparation.max_regenerations": 0,
                         "outputs.checkpoint_every": 500})  # (the stopped stroke's state too)
    rc = main([str(f), "--no-progress", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc != EXIT_OK
    assert "could not be pressed to its void ratio 0.36" in err and "raise the void_ratio" in err
    assert "blow-up" not in err
    with h5py.File(tmp_path / "out" / "results.h5") as h:
        assert h.attrs["status"] == "failed"
    assert (tmp_path / "out" / "checkpoint.h5").exists()
