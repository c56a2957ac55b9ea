"""The micro analysis (dem_core.analysis) against packings and loads with known answers,
the snapshots it reads, ``demrun analyze`` and ``demrun export``."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from conftest import linear

from dem_core import Simulation
from dem_core.analysis import micro, read_snapshot
from dem_core.analysis.snapshot import Snapshot
from dem_core.cli import main
from dem_core.io.results import atomic_h5, write_snapshot
from dem_core.state import SceneBuilder

ROOT = Path(__file__).resolve().parents[1]
R = 0.01  # sphere radius [m]
RHO = 2650.0


def _snap(sim, path: Path, scene=None) -> Snapshot:
    """One snapshot of ``sim`` written to ``path`` as the runner writes it, read back."""
    atomic_h5(path, lambda f: write_snapshot(f, sim, True, scene))
    return read_snapshot(path)


def _lattice_sim(points: np.ndarray, squeeze: float = 1e-4) -> Simulation:
    """Touching spheres at ``points`` (spacing 2R), pressed by ``squeeze`` x 2R so each
    neighbour pair carries force."""
    b = SceneBuilder()
    b.add_spheres(points * (1.0 - squeeze), R, RHO)
    sim = Simulation(b.build(), threads=1)
    sim.add_contact_model("linear_elastic", linear(1e5))
    sim.step(1)
    return sim


def _interior(pos: np.ndarray, depth: float) -> np.ndarray:
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    return np.all((pos > lo + depth) & (pos < hi - depth), axis=1)


def test_coordination_of_face_centred_and_simple_cubic_packings(tmp_path):
    n = 4
    g = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3).astype(float)
    a = 2.0 * R * np.sqrt(2.0)  # fcc cube edge for touching spheres
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    fcc = ((g[:, None, :] + basis[None]) * a).reshape(-1, 3)
    for pts, expected, name in ((fcc, 12, "fcc"), (g * 2.0 * R, 6, "sc")):
        sim = _lattice_sim(pts)
        snap = _snap(sim, tmp_path / f"{name}.h5")
        sel = np.ones(snap.n_bodies, dtype=bool)
        co = micro.coordination(snap, sel)
        inner = _interior(snap.body_position, 1.5 * R)
        assert inner.sum() >= 8
        assert np.all(co["connectivity"][inner] == expected), name
        # every pair of touching spheres is one contact: 2 N_c / N from the lattice's bonds
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
        n_pairs = int(np.sum(np.triu(np.abs(d - 2 * R) < 1e-9 * R, 1)))
        assert co["clast_contacts"] == n_pairs
        assert co["coordination_number"] == pytest.approx(2.0 * n_pairs / len(pts), rel=1e-12)
        assert co["p_c4"] == pytest.approx(np.mean(co["connectivity"] >= 4), rel=1e-12)


def test_two_clumps_touching_through_several_pebble_pairs_count_once(tmp_path):
    off = np.array([[0.0, -R, 0.0], [0.0, R, 0.0]])  # a dumbbell along y
    b = SceneBuilder()
    for x in (0.0, 2.0 * R * (1 - 1e-4)):  # two dumbbells side by side along x: 2 pebble pairs
        b.add_bodies([[x, 0, 0]], [[1, 0, 0, 0]], off, [R, R], mass=0.01,
                     principal_inertia=[1e-6, 1e-6, 1e-6])
    b.add_spheres([[0.0, R, -2.0 * R * (1 - 1e-4)]], R, RHO)  # a sphere under the first
    sim = Simulation(b.build(), threads=1)
    sim.add_contact_model("linear_elastic", linear(1e5))
    sim.step(1)
    snap = _snap(sim, tmp_path / "s.h5")
    sel = np.ones(3, dtype=bool)
    pts = micro.clast_contact_points(snap, sel)
    pairs = micro.clast_pairs(snap, sel, pts)
    assert len(pts["i"]) == 3  # 2 between the dumbbells, 1 between the first and the sphere
    assert sorted(zip(pairs["a"], pairs["b"], pairs["points"], strict=True)) == [(0, 1, 2), (0, 2, 1)]
    co = micro.coordination(snap, sel, pairs)
    assert list(co["connectivity"]) == [2, 1, 1]
    assert co["coordination_number"] == pytest.approx(4.0 / 3.0)
    # rattlers (C <= 1): the two clasts touching only the first; Thornton's CN_m is then 0
    assert co["rattlers"] == 2
    assert co["coordination_number_no_rattlers"] == pytest.approx((4.0 - 2.0) / (3 - 0 - 2))


def test_particle_stress_of_a_sphere_squeezed_between_two_plates(tmp_path):
    """Two equal and opposite point forces f at the contact points, a distance c from the
    centre: Eq. 27 sums both, sigma_xx = 2 f c / V (compression positive), zero elsewhere."""
    delta = 1e-5
    b = SceneBuilder()
    b.add_spheres([[0.0, 0.0, 0.0]], R, RHO)
    sim = Simulation(b.build(), threads=1)
    sim.add_contact_model("linear_elastic", linear(1e5))
    sim.add_wall("plane", (-(R - delta), 0, 0), (1, 0, 0))
    sim.add_wall("plane", (R - delta, 0, 0), (-1, 0, 0))
    sim.step(1)
    snap = _snap(sim, tmp_path / "s.h5")
    f = np.linalg.norm(snap.contacts["wall_contact_force"], axis=1)
    # the two overlaps carry the round-off of (R - delta) - R, eps R / delta ~ 2e-13
    assert len(f) == 2 and f[0] == pytest.approx(f[1], rel=1e-9) and f[0] > 0
    c = R - 0.5 * delta  # the contact point sits mid-way into the overlap
    v = 4.0 / 3.0 * np.pi * R**3
    s = micro.particle_stress(snap)[0]
    assert s[0, 0] == pytest.approx(2.0 * f[0] * c / v, rel=1e-9)
    off = s.copy()
    off[0, 0] = 0.0
    assert np.abs(off).max() <= 1e-12 * s[0, 0]


def _block_on_incline(tmp_path, angle_deg: float, mu: float, steps: int) -> float:
    """S_P of a four-pebble block on a plane under gravity tilted by ``angle_deg``."""
    a = np.radians(angle_deg)
    g = 9.81 * np.array([np.sin(a), 0.0, -np.cos(a)])
    off = np.array([[x, y, 0.0] for x in (-R, R) for y in (-R, R)])
    b = SceneBuilder()
    b.add_bodies([[0, 0, R * (1 - 1e-3)]], [[1, 0, 0, 0]], off, [R] * 4, mass=0.05,
                 principal_inertia=[2e-5, 2e-5, 4e-5])
    sim = Simulation(b.build(), gravity=g, threads=1, local_damping=0.0)
    sim.add_contact_model("linear_elastic", linear(2e4, mu=mu, e=0.3))
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    sim.step(steps)
    snap = _snap(sim, tmp_path / f"block_{angle_deg}.h5")
    c = snap.contacts
    pts = {"force": c["wall_contact_force"], "normal": c["wall_contact_normal"],
           "friction": c["wall_contact_friction"]}
    assert len(pts["force"]) == 4 and np.all(pts["friction"] == mu)
    return micro.sliding_percent(pts), float(np.linalg.norm(snap.body_position[0, :2]))


def test_sliding_contacts_of_a_block_sliding_and_at_rest(tmp_path):
    mu = 0.4  # tan(21.8 deg)
    s, moved = _block_on_incline(tmp_path, 35.0, mu, 2000)
    assert moved > 2 * R  # it slides
    assert s == 100.0
    s, moved = _block_on_incline(tmp_path, 15.0, mu, 2000)
    assert moved < 0.01 * R  # it stays
    assert s == 0.0


def _synthetic(q: np.ndarray, axes_rows=None) -> Snapshot:
    n = len(q)
    axes = np.tile(np.eye(3), (n, 1, 1)) if axes_rows is None else axes_rows
    z = np.zeros((n, 3))
    return Snapshot(None, 0, 0.0, ["clasts"], z, z, np.full(n, R), np.zeros(n, np.int32),
                    np.arange(n), z, q, np.ones(n), np.full(n, 1e-6),
                    np.tile([1.0, 2.0, 2.0], (n, 1)), axes, np.ones(n, np.int64))


def test_the_rose_of_clasts_aligned_with_x_is_all_in_the_x_bin():
    rng = np.random.default_rng(3)
    n = 200
    # body axis 0 (the smallest moment: the major axis) along +x or -x in the world
    axes = np.zeros((n, 3, 3))
    sign = rng.choice([-1.0, 1.0], n)
    axes[:, 0] = sign[:, None] * np.array([1.0, 0.0, 0.0])
    axes[:, 1] = [0.0, 1.0, 0.0]
    axes[:, 2] = np.cross(axes[:, 0], axes[:, 1])
    snap = _synthetic(np.tile([1.0, 0, 0, 0], (n, 1)), axes)
    major = micro.major_axes(snap, np.ones(n, dtype=bool))
    for plane in ("xy", "xz"):
        h = micro.rose(major, plane, bins=18)
        assert h[0] == pytest.approx(1.0, rel=1e-12) and h.sum() == pytest.approx(1.0)
    assert np.all(micro.rose(major, "yz") == 0.0)  # nothing projects on the y-z plane
    # axes along z: the x-z rose's mass is in the bin of 90 degrees
    h = micro.rose(np.tile([0.0, 0.0, 1.0], (n, 1)), "xz", bins=18)
    assert h[9] == pytest.approx(1.0)


def _quat_about(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.r_[np.cos(angle / 2), np.sin(angle / 2) * axis]


def _qmul(a, b):
    w1, v1 = a[..., 0], a[..., 1:]
    w2, v2 = b[..., 0], b[..., 1:]
    w = w1 * w2 - np.sum(v1 * v2, axis=-1)
    v = w1[..., None] * v2 + w2[..., None] * v1 + np.cross(v1, v2)
    return np.concatenate([w[..., None], v], axis=-1)


def test_a_rigid_rotation_by_0_3_rad_is_a_step_at_0_3():
    rng = np.random.default_rng(5)
    q0 = rng.normal(size=(300, 4))
    q0 /= np.linalg.norm(q0, axis=1)[:, None]
    turn = _quat_about(rng.normal(size=3), 0.3)
    q1 = _qmul(np.tile(turn, (300, 1)), q0)
    ang = micro.rotation_angles(q0, q1)
    assert np.allclose(ang, 0.3, rtol=0, atol=1e-12)
    vol = rng.uniform(1e-6, 5e-6, 300)
    omega = np.array([0.0, 0.1, 0.2999, 0.3001, 0.5, 1.0])
    frac = micro.rotation_distribution(ang, vol, omega)
    assert list(frac) == [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    assert np.allclose(micro.rotation_angles(q0, -q0), 0.0, atol=1e-12)  # q and -q: no turn


def test_fabric_anisotropy_is_zero_for_isotropic_normals_and_one_along_a_line():
    rng = np.random.default_rng(7)
    n = rng.normal(size=(200000, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    assert micro.fabric(n)["anisotropy"] < 0.01  # sampling noise ~ 1/sqrt(N)
    assert micro.fabric(np.tile([0.0, 0.0, 1.0], (10, 1)))["anisotropy"] == pytest.approx(1.0)


# ---------------------------------------------------------------- runs, CLI and export
@pytest.fixture(scope="module")
def deposition(tmp_path_factory):
    """A short clump deposition with snapshots and contact forces (a real run folder)."""
    tmp = tmp_path_factory.mktemp("dep")
    d = yaml.safe_load((ROOT / "scenarios" / "clump_deposition.yaml").read_text())
    d["particles"][0]["solid_volume"] = 2.0e-4
    d["stages"][0].update(time=0.3, snapshot_every=10000)
    d["stages"][0].pop("unbalanced_force_ratio", None)
    d["outputs"] = {"record_every": 500, "contact_forces": True, "checkpoint_every": 0}
    for k, t in enumerate(d["particles"][0]["templates"]):
        d["particles"][0]["templates"][k] = str(ROOT / "scenarios" / t)
    f = tmp / "dep.yaml"
    f.write_text(yaml.safe_dump(d))
    assert main([str(f), "--no-progress", "--out", str(tmp / "out")]) == 0
    return tmp / "out"


def test_analyze_writes_one_row_per_snapshot_and_the_figures(deposition, capsys):
    assert main(["analyze", str(deposition)]) == 0
    snaps = sorted((deposition / "snapshots").glob("snapshot_*.h5"))
    assert len(snaps) >= 4
    with h5py.File(deposition / "analysis.h5") as f:
        s = f["series"]
        assert list(s["step"][()]) == [int(p.stem.split("_")[1]) for p in snaps]  # every one
        assert s["coordination_number"].attrs["units"] == "1"
        assert s["sliding_percent"].attrs["units"] == "%"
        assert np.all(s["rotation_fraction"][0][1:] == 0.0)  # the reference turned by nothing
        assert s["rose_xz"].shape == (len(snaps), 18)
        assert np.allclose(s["rose_xz"][()].sum(axis=1), 1.0)
        assert np.isfinite(s["coordination_number"][-1]) and s["clast_contacts"][-1] > 0
        assert json.loads(f.attrs["groups"]) is None  # no protocol: every body (no membrane)
    for name in ("fig21_force_network_psr", "fig24_coordination", "fig25_orientations",
                 "fig26_connectivity_sliding", "fig27_shear_band"):
        png = deposition / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "coordination_number" in capsys.readouterr().out


def test_snapshots_hold_every_clast(deposition):
    last = sorted((deposition / "snapshots").glob("snapshot_*.h5"))[-1]
    snap = read_snapshot(last)
    assert snap.group_names == ["clasts", "steel"]
    assert np.array_equal(np.repeat(np.arange(snap.n_bodies), snap.body_pebbles), snap.body)
    assert np.allclose(snap.body_mass / snap.body_volume, 2710.0, rtol=1e-12)
    # principal axes: orthonormal rows, the orientation's rotation
    eye = np.einsum("nij,nkj->nik", snap.body_axes, snap.body_axes)
    assert np.allclose(eye, np.eye(3), atol=1e-12)
    assert list(snap.walls["kind"]) == [0, 2]
    assert np.all(snap.contacts["contact_friction"] == 0.5)


def test_export_reads_back_equal(deposition, tmp_path):
    meshio = pytest.importorskip("meshio")
    assert main(["export", str(deposition), "--out", str(tmp_path / "vtu")]) == 0
    snaps = sorted((deposition / "snapshots").glob("snapshot_*.h5"))
    snap = read_snapshot(snaps[-1])
    m = meshio.read(tmp_path / "vtu" / f"pebbles_{snap.step:010d}.vtu")
    assert np.array_equal(m.points, snap.position)
    assert np.array_equal(m.point_data["radius"], snap.radius)
    assert np.array_equal(m.point_data["body"], snap.body)
    c = meshio.read(tmp_path / "vtu" / f"contacts_{snap.step:010d}.vtu")
    assert np.array_equal(c.cell_data["force"][0], snap.contacts["contact_force"])
    k = meshio.read(tmp_path / "vtu" / f"clasts_{snap.step:010d}.vtu")
    assert np.array_equal(k.point_data["volume"], snap.body_volume)
    pvd = (tmp_path / "vtu" / "pebbles.pvd").read_text()
    assert pvd.count("<DataSet") == len(snaps)  # every snapshot in the collection
    assert main(["export", str(deposition), "--format", "xdmf", "--out", str(tmp_path / "x")]) == 0
    x = meshio.read(tmp_path / "x" / f"pebbles_{snap.step:010d}.xdmf")
    assert np.array_equal(x.points, snap.position)
    assert np.array_equal(x.point_data["body"], snap.body)


def test_a_membrane_snapshot_holds_its_triangles_and_exports_them(tmp_path):
    meshio = pytest.importorskip("meshio")
    from dem_core.scenario import check_file
    from dem_core.scenario.run import build

    f = ROOT / "scenarios" / "membrane_consolidation.yaml"
    sc, params = check_file(f)
    run = build(sc, params, str(f))
    run.sim.prepare()
    scene = run.describe()
    (name, tri), = scene["surfaces"].items()
    mem = next(h for h in run.boundaries if hasattr(h, "surface_triangles"))
    assert tri.min() == mem.first and tri.max() == mem.first + mem.n - 1
    snap = _snap(run.sim, tmp_path / "m.h5", scene)
    assert np.array_equal(snap.surfaces[name], tri)
    from dem_core.analysis.export import surface

    m = surface(snap, name)
    out = tmp_path / "m.vtu"
    meshio.write(out, m)
    back = meshio.read(out)
    assert np.array_equal(back.point_data["particle"][back.cells_dict["triangle"]], tri)
    # the membrane is not a clast by default
    assert not snap.bodies_of(None)[snap.body[tri.ravel()]].any()


def test_bad_analysis_input_is_refused_with_the_fix(tmp_path, deposition, capsys):
    assert main(["analyze", str(tmp_path)]) == 2
    assert "neither it nor its sub-folders hold snapshots" in capsys.readouterr().err
    assert main(["analyze", str(tmp_path / "nowhere")]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert main(["analyze", str(deposition), "--groups", "rocks", "--no-figures"]) == 2
    assert "no group 'rocks'" in capsys.readouterr().err
    assert main(["analyze", str(deposition), "--zone", "0.7", "--no-figures"]) == 2
    assert "(0, 0.5]" in capsys.readouterr().err
    assert main(["analyze", str(deposition), "--rotation-threshold", "-1", "--no-figures"]) == 2
    assert "[0, pi]" in capsys.readouterr().err
    assert main(["analyze", str(deposition), "--sliding-tolerance", "nan", "--no-figures"]) == 2
    assert "[0, 1)" in capsys.readouterr().err
    # a snapshot without contact forces, one cut short, one from an older version
    run = tmp_path / "r"
    (run / "snapshots").mkdir(parents=True)
    src = sorted((deposition / "snapshots").glob("snapshot_*.h5"))[-1]
    with h5py.File(src) as f, h5py.File(run / "snapshots" / "snapshot_0000000001.h5", "w") as g:
        for k in f:
            if not k.startswith(("contact_", "wall_contact", "bond_")):
                f.copy(k, g)
        g.attrs.update(f.attrs)
    assert main(["analyze", str(run), "--no-figures"]) == 2
    assert "contact_forces: true" in capsys.readouterr().err
    (run / "snapshots" / "snapshot_0000000002.h5").write_bytes(src.read_bytes()[:5000])
    assert main(["export", str(run)]) == 2
    assert "cannot be read as a snapshot" in capsys.readouterr().err
    with h5py.File(run / "snapshots" / "snapshot_0000000002.h5", "w") as g:
        g["position"] = np.zeros((1, 3))
    assert main(["export", str(run)]) == 2
    assert "written before snapshots held bodies" in capsys.readouterr().err
