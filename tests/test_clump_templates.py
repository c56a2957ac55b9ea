"""Clump templates from clast meshes (paper Sect. 3.1, Eq. 7): bubble packing, the volume of
a union of spheres, mass properties in the principal frame, HDF5 files, the Fig. 7 sweep.

Analytic references wherever there is one (sphere and lens volumes, box inertia, box and
ellipsoid interiors); the kernels are checked against naive NumPy versions.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from dem_core.shapes import clump
from dem_core.shapes.clump import (
    ClumpTemplate,
    bubble_pack,
    filling_rate,
    load_template,
    plot_sweep,
    save_template,
    sweep,
    union_volume,
    write_sweep_csv,
)

STONES = Path(__file__).resolve().parent / "data" / "stones"  # copies of ../shared/data/stones (MIT, see its README)
#: file -> scale to metres (its README: low_res_E34.ply is in millimetres)
STONE_FILES = {"low_res_AAA.ply": 1.0, "low_res_E22.ply": 1.0, "low_res_E34.ply": 1e-3}

BOX_EXTENTS = (0.10, 0.06, 0.04)  # m
ELLIPSOID_AXES = (0.06, 0.035, 0.025)  # semi-axes [m]


# ------------------------------------------------------------------------------ helpers
def sphere_volume(r: float) -> float:
    return 4.0 / 3.0 * math.pi * r**3


def lens_volume(r1: float, r2: float, d: float) -> float:
    """Volume of the intersection of two spheres at centre distance d (0 if apart)."""
    if d >= r1 + r2:
        return 0.0
    if d <= abs(r1 - r2):
        return sphere_volume(min(r1, r2))
    return (math.pi * (r1 + r2 - d) ** 2
            * (d * d + 2 * d * (r1 + r2) - 3 * (r1 - r2) ** 2) / (12.0 * d))


def winding_numpy(points: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray:
    """Naive generalised winding number (sum of solid angles / 4 pi), vectorised."""
    tri = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
    out = np.empty(len(points))
    for k, p in enumerate(points):
        a, b, c = tri[:, 0] - p, tri[:, 1] - p, tri[:, 2] - p
        la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
        det = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc
               + np.einsum("ij,ij->i", a, c) * lb + np.einsum("ij,ij->i", b, c) * la)
        out[k] = 2.0 * np.arctan2(det, den).sum() / (4.0 * math.pi)
    return out


def to_mesh_frame(t: ClumpTemplate) -> np.ndarray:
    return t.position @ t.rotation.T + t.centroid


def box_mesh() -> trimesh.Trimesh:
    return trimesh.creation.box(extents=BOX_EXTENTS)


def ellipsoid_mesh() -> trimesh.Trimesh:
    m = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    m.apply_scale(ELLIPSOID_AXES)
    return m


def load_stone(name: str) -> trimesh.Trimesh:
    m = trimesh.load(STONES / name)
    m.apply_scale(STONE_FILES[name])
    return m


def pairwise_angles(t: ClumpTemplate) -> np.ndarray:
    """Intersection angles [deg] of every overlapping pebble pair (module docstring)."""
    p, r = t.position, t.radius
    i, j = np.triu_indices(len(r), 1)
    d = np.linalg.norm(p[i] - p[j], axis=1)
    overlap = d < r[i] + r[j]
    cos_t = (d**2 - r[i] ** 2 - r[j] ** 2) / (2 * r[i] * r[j])
    return np.degrees(np.arccos(np.clip(cos_t[overlap], -1.0, 1.0)))


@pytest.fixture(scope="module")
def box_templates():
    m = box_mesh()
    return {(d, r): bubble_pack(m, d, r) for d, r in
            [(80, 0.2), (100, 0.2), (120, 0.2), (160, 0.2), (120, 0.1), (120, 0.3),
             (120, 0.5)]}


@pytest.fixture(scope="module")
def ellipsoid_templates():
    m = ellipsoid_mesh()
    return {(d, r): bubble_pack(m, d, r) for d, r in
            [(80, 0.2), (120, 0.2), (160, 0.2), (120, 0.1), (120, 0.3), (120, 0.5)]}


@pytest.fixture(scope="module")
def stone_templates():
    return {name: (load_stone(name), bubble_pack(load_stone(name), 100.0, 0.2, source=name))
            for name in STONE_FILES}


# ------------------------------------------------------------------------ union volume
@pytest.mark.parametrize("r", [1e-3, 0.7, 12.0])
def test_union_volume_single_sphere(r):
    """One sphere: 4/3 pi r^3 within 0.2 % (the documented bias is +0.06 %)."""
    v = union_volume([[0.3 * r, -1.1 * r, 2.0 * r]], [r])
    assert v == pytest.approx(sphere_volume(r), rel=2e-3)


@pytest.mark.parametrize("r1, r2, d", [
    (1.0, 1.0, 1.0), (1.0, 0.6, 1.1), (1.0, 0.3, 0.9), (0.5, 1.0, 0.2),  # lenses
    (1.0, 0.4, 0.5),  # the small one inside the big one
    (1.0, 1.0, 0.0),  # coincident
])
def test_union_volume_two_spheres_vs_lens(r1, r2, d):
    """V1 + V2 - lens (analytic) within 0.5 % (in practice < 0.1 %)."""
    exact = sphere_volume(r1) + sphere_volume(r2) - lens_volume(r1, r2, d)
    v = union_volume([[0.0, 0.0, 0.0], [d / math.sqrt(3)] * 3], [r1, r2])
    assert v == pytest.approx(exact, rel=5e-3)
    assert abs(v / exact - 1) < 1e-3


def test_union_volume_disjoint_and_chain():
    """Disjoint spheres add up; a chain of three (1-2 and 2-3 overlap, 1-3 apart) is
    V1 + V2 + V3 - lens12 - lens23; both within 0.5 %."""
    r = np.array([1.0, 0.5, 0.25])
    p = np.array([[0.0, 0, 0], [3.0, 0, 0], [0, 4.0, 0]])
    assert union_volume(p, r) == pytest.approx(sum(map(sphere_volume, r)), rel=5e-3)
    p = np.array([[0.0, 0, 0], [1.2, 0, 0], [1.9, 0, 0]])
    r = np.array([1.0, 0.6, 0.5])
    exact = (sum(map(sphere_volume, r)) - lens_volume(1.0, 0.6, 1.2)
             - lens_volume(0.6, 0.5, 0.7))
    assert lens_volume(1.0, 0.5, 1.9) == 0.0
    assert union_volume(p, r) == pytest.approx(exact, rel=5e-3)


def test_union_volume_rejects_bad_input():
    with pytest.raises(ValueError, match="radius"):
        union_volume([[0, 0, 0]], [-1.0])
    with pytest.raises(ValueError, match="rows"):
        union_volume([[0, 0, 0], [1, 1, 1]], [1.0])
    assert union_volume(np.zeros((0, 3)), np.zeros(0)) == 0.0


# ----------------------------------------------------------------------------- kernels
def test_distance_and_winding_kernels_vs_references():
    """Point-to-mesh distance vs the analytic box distance (inside and outside, all
    Voronoi regions of the triangles) and the winding number vs the NumPy version."""
    box = box_mesh()
    v = np.asarray(box.vertices, dtype=np.float64)
    f = np.asarray(box.faces, dtype=np.int64)
    half = np.array(BOX_EXTENTS) / 2
    rng = np.random.default_rng(7)
    points = rng.uniform(-1.5, 1.5, size=(400, 3)) * half
    for p in points:
        q = np.abs(p) - half
        exact = np.linalg.norm(np.maximum(q, 0)) if np.any(q > 0) else -q.max()
        assert clump._distance_to_mesh(p, v, f) == pytest.approx(exact, rel=1e-12, abs=1e-15)
    w = np.array([clump._winding_number(p, v, f) for p in points])
    np.testing.assert_allclose(w, winding_numpy(points, box), atol=1e-10)
    inside = np.all(np.abs(points) < half, axis=1)
    np.testing.assert_allclose(w, inside.astype(float), atol=1e-9)


def _ellipsoid_samples():
    m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    m.apply_scale(ELLIPSOID_AXES)
    tri = np.asarray(m.vertices)[np.asarray(m.faces)]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return (np.ascontiguousarray(tri.mean(axis=1)),
            np.ascontiguousarray(-normal / np.linalg.norm(normal, axis=1)[:, None]))


def test_medial_balls_vs_brute_force():
    """The k-d tree search equals the brute-force minimum of r(q) = |q-p|^2 / (2 n.(q-p))
    over all samples (to round-off), and the separation filter equals its definition."""
    samples, inward = _ellipsoid_samples()
    centre, radius, separated = clump._medial_balls(samples, inward)
    shell = clump._TOUCH_SHELL
    cos_limit = math.cos(math.radians(clump._MIN_SEPARATION))
    for i in range(len(samples)):
        e = samples - samples[i]
        dn = e @ inward[i]
        ok = dn > 0
        ok[i] = False
        r_ref = ((e[ok] ** 2).sum(axis=1) / (2 * dn[ok])).min()
        assert radius[i] == pytest.approx(r_ref, rel=1e-13)
        c = samples[i] + radius[i] * inward[i]
        assert np.allclose(centre[i], c, rtol=0, atol=1e-15)
        a = samples[i] - c
        b = samples - c
        d = np.linalg.norm(b, axis=1)
        near = (d <= radius[i] * (1 + shell)) & (d > 0)
        cos = (b[near] @ a) / (np.linalg.norm(a) * d[near])
        assert separated[i] == bool(np.any(cos <= cos_limit))
    assert 0 < separated.sum() < len(samples)


# ------------------------------------------------------------------------- the sphere
def test_sphere_gives_one_pebble_of_its_radius():
    """A sphere mesh (icosphere, radius 5 cm, off the origin): one pebble (or a few) of
    the sphere's radius (within 1 %) at its centre; R_f = 1 within 2 %."""
    R = 0.05
    m = trimesh.creation.icosphere(subdivisions=4, radius=R)
    m.apply_translation([1.0, -2.0, 3.0])
    t = bubble_pack(m, 100.0, 0.2, resolution=24)
    assert 1 <= t.n_pebbles <= 3
    assert t.radius.max() == pytest.approx(R, rel=1e-2)
    big = np.argmax(t.radius)
    assert np.linalg.norm(t.position[big]) < 0.01 * R
    assert t.filling_rate == pytest.approx(1.0, abs=0.02)
    np.testing.assert_allclose(t.centroid, [1.0, -2.0, 3.0], atol=1e-9)


# ----------------------------------------------------------------------- box, ellipsoid
def test_box_pebbles_inside(box_templates):
    """Every pebble of every box template: centre inside, sphere not beyond the faces by
    more than 2 % of the equivalent diameter (in fact not at all, to round-off)."""
    half = np.array(BOX_EXTENTS) / 2
    for t in box_templates.values():
        x = to_mesh_frame(t)
        assert np.all(np.abs(x) < half)
        excess = (np.abs(x) + t.radius[:, None] - half).max()
        assert excess < 0.02 * t.equivalent_diameter
        assert excess < 1e-9


def test_ellipsoid_pebbles_inside(ellipsoid_templates):
    """Centre inside the analytic ellipsoid; the distance from the centre to the ellipsoid
    surface (dense parametric samples) is at least radius - 2 % of the equivalent
    diameter.  The mesh is inscribed in the ellipsoid, so in fact no pebble crosses it."""
    a = np.array(ELLIPSOID_AXES)
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 721), np.linspace(0, np.pi, 361))
    surf = np.stack([a[0] * np.cos(u) * np.sin(v), a[1] * np.sin(u) * np.sin(v),
                     a[2] * np.cos(v)], axis=-1).reshape(-1, 3)
    tree = cKDTree(surf)
    for t in ellipsoid_templates.values():
        x = to_mesh_frame(t)
        assert np.all(((x / a) ** 2).sum(axis=1) < 1.0)
        gap, _ = tree.query(x)
        assert np.all(gap >= t.radius - 0.02 * t.equivalent_diameter)
        assert np.all(gap >= t.radius - 1e-4 * t.equivalent_diameter)


@pytest.mark.parametrize("fixture", ["box_templates", "ellipsoid_templates"])
def test_trends_with_distance_and_ratio(fixture, request):
    """As in the paper's Fig. 7: N_p and R_f rise with 'distance', N_p falls with 'ratio'
    (never the other way; strictly from end to end, except that the smooth ellipsoid
    keeps the same few pebbles for every ratio); min/max radius >= ratio; R_f < 1 since
    the pebbles are inscribed."""
    ts = request.getfixturevalue(fixture)
    by_distance = [ts[(d, 0.2)] for d in (80, 120, 160)]
    n_p = [t.n_pebbles for t in by_distance]
    r_f = [t.filling_rate for t in by_distance]
    assert n_p[0] <= n_p[1] <= n_p[2] and n_p[0] < n_p[2]
    assert r_f[0] < r_f[1] < r_f[2]
    by_ratio = [ts[(120, r)] for r in (0.1, 0.3, 0.5)]
    n_p = [t.n_pebbles for t in by_ratio]
    assert n_p[0] >= n_p[1] >= n_p[2]
    if fixture == "box_templates":
        assert n_p[0] > n_p[1] > n_p[2]
        assert by_ratio[0].filling_rate > by_ratio[1].filling_rate > by_ratio[2].filling_rate
    for (_, ratio), t in ts.items():
        assert t.radius.min() / t.radius.max() >= ratio
        assert 0.8 < t.filling_rate < 1.0


@pytest.mark.parametrize("fixture", ["box_templates", "ellipsoid_templates"])
def test_no_pebble_pair_overlaps_beyond_distance(fixture, request):
    """The 'distance' rule itself: every overlapping pair meets at an intersection angle
    of at most 'distance' (to 1e-9 deg)."""
    for (distance, _), t in request.getfixturevalue(fixture).items():
        angles = pairwise_angles(t)
        assert angles.size > 0 or t.n_pebbles == 1
        assert np.all(angles <= distance + 1e-9)


def test_max_pebbles_caps_the_count():
    t = bubble_pack(box_mesh(), 160.0, 0.1, max_pebbles=7)
    assert t.n_pebbles == 7


# --------------------------------------------------------------------- mass properties
def test_box_inertia_and_principal_frame():
    """A rotated, shifted box: volume abc, centroid at the shift, principal moments
    V (a^2 + b^2) / 12 ascending (rel 1e-12), proper rotation; in the body frame the
    mesh has its centroid at 0 and a diagonal inertia."""
    a, b, c = BOX_EXTENTS
    rot = Rotation.from_euler("zyx", [0.4, -0.7, 1.1]).as_matrix()
    shift = np.array([12.0, -3.0, 0.5])
    transform = np.eye(4)
    transform[:3, :3] = rot
    transform[:3, 3] = shift
    m = box_mesh()
    m.apply_transform(transform)
    t = bubble_pack(m, 100.0, 0.3)
    vol = a * b * c
    assert t.volume == pytest.approx(vol, rel=1e-12)
    assert t.equivalent_diameter == pytest.approx((6 * vol / math.pi) ** (1 / 3), rel=1e-12)
    expected = sorted([vol * (b * b + c * c) / 12, vol * (a * a + c * c) / 12,
                       vol * (a * a + b * b) / 12])
    np.testing.assert_allclose(t.principal_inertia_per_density, expected, rtol=1e-10)
    np.testing.assert_allclose(t.centroid, shift, atol=1e-12)
    np.testing.assert_allclose(t.rotation.T @ t.rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(t.rotation) == pytest.approx(1.0, abs=1e-12)
    body = trimesh.Trimesh((np.asarray(m.vertices) - t.centroid) @ t.rotation, m.faces)
    np.testing.assert_allclose(body.center_mass, 0.0, atol=1e-12)
    inertia = body.moment_inertia
    np.testing.assert_allclose(inertia, np.diag(t.principal_inertia_per_density),
                               atol=1e-10 * expected[-1])
    # the body-frame box is axis-aligned, long side along x (smallest moment)
    half = np.sort(np.abs(body.vertices), axis=0)[-1]
    np.testing.assert_allclose(half, [a / 2, b / 2, c / 2], rtol=1e-9)


def test_far_off_origin_stone_keeps_precision(stone_templates):
    """low_res_E22 sits ~500 m from the origin in 32-bit floats: volume and centroid match
    trimesh on the centred mesh, the body frame is principal (off-diagonal < 1e-9)."""
    mesh, t = stone_templates["low_res_E22.ply"]
    shift = mesh.bounds.mean(axis=0)
    centred = trimesh.Trimesh(mesh.vertices - shift, mesh.faces)
    assert t.volume == pytest.approx(centred.volume, rel=1e-9)
    np.testing.assert_allclose(t.centroid, centred.center_mass + shift, rtol=0, atol=1e-9)
    body = trimesh.Trimesh((np.asarray(mesh.vertices) - t.centroid) @ t.rotation,
                           mesh.faces)
    inertia = body.moment_inertia
    off = inertia - np.diag(np.diag(inertia))
    assert np.abs(off).max() < 1e-9 * np.abs(inertia).max()
    assert np.all(np.diff(t.principal_inertia_per_density) >= 0)


# --------------------------------------------------------------------- real stones
@pytest.mark.parametrize("name", list(STONE_FILES))
def test_real_stones(stone_templates, name):
    """The scanned stones at the paper's choice (distance 100, ratio 0.2): a sensible N_p
    (the paper reports 59.7 on average), R_f in (0.8, 1.05), every pebble inside the
    mesh (centre winding number ~1, no sample of the surface deeper inside a pebble
    than 2 % of the equivalent diameter)."""
    mesh, t = stone_templates[name]
    assert t.source == name
    assert 20 <= t.n_pebbles <= 300
    assert 0.8 < t.filling_rate < 1.05
    assert t.radius.min() / t.radius.max() >= 0.2
    x = to_mesh_frame(t)
    assert np.all(winding_numpy(x, mesh) > 0.99)
    surface, _ = trimesh.sample.sample_surface(mesh, 200_000, seed=3)
    gap, _ = cKDTree(surface).query(x)
    assert np.all(gap >= t.radius - 0.02 * t.equivalent_diameter)
    assert t.union_volume < t.volume


# ----------------------------------------------------------------- determinism and I/O
def test_deterministic():
    m = ellipsoid_mesh()
    t1 = bubble_pack(m, 120.0, 0.2)
    t2 = bubble_pack(m.copy(), 120.0, 0.2)
    np.testing.assert_array_equal(t1.position, t2.position)
    np.testing.assert_array_equal(t1.radius, t2.radius)
    assert t1.union_volume == t2.union_volume


def test_save_load_round_trip_exact(tmp_path, stone_templates):
    _, t = stone_templates["low_res_AAA.ply"]
    path = save_template(t, tmp_path / "aaa.clump.h5")
    back = load_template(path)
    for name in ("position", "radius", "principal_inertia_per_density", "rotation",
                 "centroid"):
        np.testing.assert_array_equal(getattr(back, name), getattr(t, name))
    for name in ("volume", "equivalent_diameter", "union_volume",
                 "template_equivalent_diameter", "distance", "ratio", "source",
                 "build_seconds"):
        assert getattr(back, name) == getattr(t, name)
    assert back.n_pebbles == t.n_pebbles and back.filling_rate == t.filling_rate
    import h5py

    with h5py.File(path) as f:
        assert f["position"].attrs["units"] == "m" and f["radius"].attrs["units"] == "m"
        assert f.attrs["volume_units"] == "m^3" and f.attrs["distance_units"] == "deg"
    empty = ClumpTemplate(np.zeros((0, 3)), np.zeros(0), 1.0, np.ones(3), np.eye(3),
                          np.zeros(3), 1.0, 0.0, 0.0, 100.0, 0.2)
    with pytest.raises(ValueError, match="no pebbles"):  # saved, but refused as a template
        load_template(save_template(empty, tmp_path / "empty.clump.h5"))


def test_load_template_rejects_other_files(tmp_path):
    import h5py

    text = tmp_path / "notes.clump.h5"
    text.write_text("not hdf5")
    with pytest.raises(ValueError, match="notes.clump.h5"):
        load_template(text)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["position"] = np.zeros((1, 3))
    with pytest.raises(ValueError, match="other.h5.*not a clump template"):
        load_template(other)


# ------------------------------------------------------------------- parameter checks
@pytest.mark.parametrize("kwargs, word", [
    (dict(distance=0.0), "distance"), (dict(distance=180.0), "distance"),
    (dict(distance=-10.0), "distance"), (dict(distance=float("nan")), "distance"),
    (dict(distance="wide"), "distance"),
    (dict(ratio=0.0), "ratio"), (dict(ratio=1.5), "ratio"), (dict(ratio=float("nan")), "ratio"),
    (dict(max_pebbles=0), "max_pebbles"), (dict(max_pebbles=2.5), "max_pebbles"),
    (dict(resolution=2), "resolution"),
])
def test_bad_parameters_name_themselves(kwargs, word):
    with pytest.raises(ValueError, match=word):
        bubble_pack(box_mesh(), **kwargs)


def test_open_mesh_is_refused():
    m = box_mesh()
    m.update_faces(np.arange(len(m.faces) - 1))
    with pytest.raises(ValueError, match="watertight"):
        bubble_pack(m)


# ------------------------------------------------------------------- Eq. 7 and sweep
def test_filling_rate_is_the_mean(box_templates):
    ts = list(box_templates.values())
    assert filling_rate(ts) == pytest.approx(np.mean([t.filling_rate for t in ts]), rel=1e-15)
    t = ts[0]
    assert t.filling_rate == pytest.approx((t.union_volume / t.volume) ** (1 / 3), rel=1e-12)
    with pytest.raises(ValueError):
        filling_rate([])


def test_sweep_table_csv_and_plot(tmp_path):
    """A small Fig. 7 sweep over two meshes: one row per (distance, ratio), distance-major;
    N_p rises with distance and falls with ratio; the CSV and the PNG are written."""
    meshes = [ellipsoid_mesh(), box_mesh()]
    table = sweep(meshes, distances=(80, 140), ratios=(0.2, 0.4), resolution=32)
    np.testing.assert_array_equal(table["distance"], [80, 80, 140, 140])
    np.testing.assert_array_equal(table["ratio"], [0.2, 0.4, 0.2, 0.4])
    assert int(table["n_meshes"]) == 2
    n_p, r_f = table["n_pebbles"], table["filling_rate"]
    assert n_p[2] > n_p[0] and n_p[3] > n_p[1]
    assert n_p[0] > n_p[1] and n_p[2] > n_p[3]
    assert r_f[2] > r_f[0] and r_f[3] > r_f[1]
    assert np.all(table["seconds"] > 0)
    single = [bubble_pack(m, 80, 0.2, resolution=32) for m in meshes]
    assert n_p[0] == np.mean([t.n_pebbles for t in single])
    assert r_f[0] == pytest.approx(filling_rate(single), rel=1e-12)
    csv = write_sweep_csv(table, tmp_path / "fig7.csv").read_text().splitlines()
    assert csv[0] == "distance_deg,ratio,n_pebbles,filling_rate,seconds_per_template"
    assert len(csv) == 5 and csv[1].startswith("80,0.2,")
    png = plot_sweep(table, tmp_path / "fig7.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
