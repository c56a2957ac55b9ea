"""Shape indices (paper Eq. 1-6) and mesh loading against analytic answers.

Every expected value is computed from the geometry the test builds (box sides, ellipsoid
axes, fillet radius, imposed bump pattern); tolerances are stated where they are used.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation
from scipy.special import sph_harm_y

from dem_core.shapes.indices import (
    elongation_flatness,
    inscribed_sphere,
    minkowski_tensor,
    roughness,
    roundness,
    shape_indices,
)
from dem_core.shapes.mesh import ClastMesh, MeshError, load_mesh, mass_properties

STONES = str(Path(__file__).resolve().parent / "data" / "stones")  # copies of ../shared/data/stones (MIT, see its README)


def _rigid(mesh: trimesh.Trimesh, seed: int, shift=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    out = mesh.copy()
    transform = np.eye(4)
    transform[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    transform[:3, 3] = shift
    out.apply_transform(transform)
    return out


def _ellipsoid(axes, subdivisions: int, seed: int) -> trimesh.Trimesh:
    """Semi-axes `axes`; the icosphere is turned first so the tessellation shares none of
    the ellipsoid's symmetry planes, then the ellipsoid is turned again."""
    sphere = _rigid(trimesh.creation.icosphere(subdivisions), seed + 100)
    return _rigid(trimesh.Trimesh(sphere.vertices * np.asarray(axes), sphere.faces), seed)


def _rounded_cube(side: float, fillet: float, subdivisions: int = 4) -> trimesh.Trimesh:
    """Cube of side `side` whose edges and corners are rounded to radius `fillet`: the
    Minkowski sum of a cube of side side - 2 fillet and a ball, as the convex hull of eight
    sphere meshes at the inner cube's corners."""
    ball = trimesh.creation.icosphere(subdivisions, radius=fillet).vertices
    corners = (0.5 * side - fillet) * np.array(
        [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float
    )
    return trimesh.convex.convex_hull((corners[:, None, :] + ball[None]).reshape(-1, 3))


def _bumpy_sphere(degree: int, order: int, amplitude: float, subdivisions: int = 5):
    """Sphere r = R (1 + amplitude f), f = Re Y_degree^order scaled to max |f| = 1, and the
    imposed mean absolute deviation over the equivalent radius, evaluated on the mesh the
    way Eq. 6 weights it (face areas, pattern at the face-centroid directions)."""
    sphere = trimesh.creation.icosphere(subdivisions)

    def pattern(points):
        unit = points / np.linalg.norm(points, axis=1)[:, None]
        return sph_harm_y(degree, order, np.arccos(unit[:, 2]), np.arctan2(unit[:, 1], unit[:, 0])).real

    peak = np.abs(pattern(sphere.vertices)).max()
    radius = 1.0 + amplitude * pattern(sphere.vertices) / peak
    bumpy = trimesh.Trimesh(sphere.vertices * radius[:, None], sphere.faces, process=False)
    deviation = amplitude * np.abs(pattern(bumpy.triangles_center)) / peak  # R = 1
    mean_deviation = np.sum(deviation * bumpy.area_faces) / bumpy.area
    equivalent_radius = (3.0 * bumpy.volume / (4.0 * math.pi)) ** (1.0 / 3.0)
    return bumpy, mean_deviation / equivalent_radius


# ----------------------------------------------------------------------------- Eq. 1-4
def test_minkowski_tensor_is_symmetric_with_trace_one_and_box_face_fractions():
    box = trimesh.creation.box((3.0, 2.0, 1.0))
    omega = minkowski_tensor(box)
    assert np.allclose(omega, omega.T, atol=1e-15)
    assert np.trace(omega) == pytest.approx(1.0, abs=1e-14)
    # faces normal to x have area 2 * (2 * 1) of the total 2 * (6 + 3 + 2) = 22
    assert np.allclose(np.diag(omega), [4 / 22, 6 / 22, 12 / 22], atol=1e-14)


@pytest.mark.parametrize("sides", [(1, 1, 1), (2, 1, 1), (3, 2, 2), (3, 2, 1), (1, 1.5, 4)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_box_elongation_flatness_exact_in_any_orientation(sides, seed):
    """Tolerance 1e-6: a box's extents along its own axes are exact; degenerate eigenvalues
    (1x1x1, 2x1x1, 3x2x2) go through the documented fallbacks."""
    box = _rigid(trimesh.creation.box(sides), seed, shift=(5.0, -3.0, 2.0))
    longest, middle, shortest = sorted(sides, reverse=True)
    result = elongation_flatness(box)
    assert result["EI"] == pytest.approx(middle / longest, abs=1e-6)
    assert result["FI"] == pytest.approx(shortest / longest, abs=1e-6)
    assert result["L"] == pytest.approx(longest, rel=1e-6)
    assert result["S"] == pytest.approx(shortest, rel=1e-6)


@pytest.mark.parametrize("axes", [(3.0, 2.0, 1.0), (2.0, 1.0, 1.0), (1.5, 1.5, 1.0), (2.5, 1.2, 0.8)])
def test_ellipsoid_elongation_flatness(axes):
    """Tolerance 1e-2: the mesh's vertices lie on the ellipsoid but its facets cut inside
    it, and no vertex need sit exactly at an axis tip (a tessellation of 20k faces turned
    against the ellipsoid), so extents come out short by up to about one sagitta (~1e-3
    relative); the Minkowski axes of the polyhedron also tilt slightly."""
    longest, middle, shortest = sorted(axes, reverse=True)
    result = elongation_flatness(_ellipsoid(axes, 5, seed=3))
    assert result["EI"] == pytest.approx(middle / longest, abs=1e-2)
    assert result["FI"] == pytest.approx(shortest / longest, abs=1e-2)


def test_sphere_indices():
    """Icosphere of 5120 faces: EI = FI = 1 within 1e-2, Rd = 1 (no corners), Rg < 0.005."""
    result = shape_indices(_rigid(trimesh.creation.icosphere(4, radius=0.05), 4))
    assert result["EI"] == pytest.approx(1.0, abs=1e-2)
    assert result["FI"] == pytest.approx(1.0, abs=1e-2)
    assert result["Rd"] == 1.0 and result["n_corners"] == 0
    assert 0.0 <= result["Rg"] < 0.005
    # the facets of the icosphere sit inside the circumscribed radius by under 0.2 %
    assert result["R_insc"] == pytest.approx(0.05, rel=2e-3)


# ----------------------------------------------------------------------------- Eq. 5
def test_inscribed_sphere_of_boxes_and_rounded_cube():
    """The sub-voxel refinement makes R_insc exact to the optimiser tolerance (1e-6 d_eq)."""
    radius, centre = inscribed_sphere(_rigid(trimesh.creation.box((3.0, 2.0, 1.2)), 5, (1.0, 2.0, 3.0)))
    assert radius == pytest.approx(0.6, rel=1e-5)
    radius, centre = inscribed_sphere(_rounded_cube(1.0, 0.2).apply_translation((0.3, 0.0, 0.0)))
    assert radius == pytest.approx(0.5, rel=1e-5)
    assert np.allclose(centre, (0.3, 0.0, 0.0), atol=1e-4)


@pytest.mark.parametrize("ratio", [0.1, 0.2, 0.3])
def test_rounded_cube_roundness(ratio):
    """Rd = fillet / R_insc = 2 fillet / side within 10 % (R_insc = side / 2)."""
    side = 0.08
    result = roundness(_rounded_cube(side, ratio * side))
    assert result["R_insc"] == pytest.approx(0.5 * side, rel=1e-4)
    assert result["n_corners"] >= 1
    assert result["Rd"] == pytest.approx(2.0 * ratio, rel=0.10)


def _gaussian_bump(curvature_rise: float, width: float = 0.15) -> trimesh.Trimesh:
    """Unit sphere with one radial Gaussian bump of angular width `width` [rad] and
    amplitude curvature_rise * width^2, so that its crest is curved by about
    1 + curvature_rise (radius ~ 1 / (1 + curvature_rise), R_insc ~ 1)."""
    sphere = trimesh.creation.icosphere(5)
    unit = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1)[:, None]
    top = np.array([0.3, 0.5, 0.81]) / np.linalg.norm([0.3, 0.5, 0.81])
    angle = np.arccos(np.clip(unit @ top, -1.0, 1.0))
    radius = 1.0 + curvature_rise * width**2 * np.exp(-(angle**2) / (2.0 * width**2))
    return trimesh.Trimesh(unit * radius[:, None], sphere.faces, process=False)


def test_corners_must_cover_a_window_footprint():
    """A corner must cover at least pi h^2 (the disc each local radius is fitted over). A
    faint bump (crest radius ~0.93 R_insc) is sharper than 0.95 R_insc over only ~0.6 pi h^2:
    no corner, Rd = 1. A stronger one (crest radius ~0.77) is one corner, larger than the
    footprint, with r_i below R_insc."""
    faint = roundness(_gaussian_bump(0.07))
    assert faint["n_corners"] == 0 and faint["Rd"] == 1.0
    strong = roundness(_gaussian_bump(0.3))
    assert strong["n_corners"] == 1
    assert strong["corner_areas"][0] >= math.pi * strong["window"] ** 2
    assert 0.7 < strong["Rd"] < 0.95


# ----------------------------------------------------------------------------- Eq. 6
@pytest.mark.parametrize("degree, order", [(12, 5), (14, 7), (16, 3)])
def test_bumpy_sphere_roughness(degree, order):
    """Bumps of degree 12-16 lie between the benchmark degree (5) and the high degree (20):
    Rg = imposed mean |deviation| / R_eq within 10 %."""
    bumpy, expected = _bumpy_sphere(degree, order, amplitude=0.03)
    result = roughness(bumpy)
    assert result["star_shaped"]
    assert result["Rg"] == pytest.approx(expected, rel=0.10)


# ----------------------------------------------------------------------------- invariance
def _assert_invariant(reference: dict, other: dict, what: str):
    for key in ("EI", "FI", "Rd", "Rg"):
        assert other[key] == pytest.approx(reference[key], rel=0.01), f"{key} under {what}"
    for key in ("L", "I", "S", "R_insc", "equivalent_diameter"):
        assert other[key] == pytest.approx(reference[key], rel=0.01), f"{key} under {what}"


def test_invariance_of_a_scanned_stone():
    """Every index within 1 % under rotation + translation, scaling x0.001 and x10 (lengths
    scaled back), and subdivision of every face into four (the same surface, remeshed)."""
    stone = load_mesh(os.path.join(STONES, "low_res_AAA.ply")).mesh
    reference = shape_indices(stone)
    _assert_invariant(reference, shape_indices(_rigid(stone, 7, shift=(10.0, -4.0, 2.5))), "rotation")
    for factor in (1e-3, 10.0):
        scaled = shape_indices(stone.copy().apply_scale(factor))
        lengths = {k: scaled[k] / factor for k in ("L", "I", "S", "R_insc", "equivalent_diameter")}
        _assert_invariant(reference, {**scaled, **lengths}, f"scale x{factor}")
    _assert_invariant(reference, shape_indices(stone.subdivide()), "subdivision")


def test_invariance_under_retessellation_of_an_ellipsoid():
    """An ellipsoid 3:2:1.5 meshed by two different tessellations (5120 faces turned
    against the axes, 20480 faces aligned): every index within 1 %."""
    coarse = shape_indices(_ellipsoid((3.0, 2.0, 1.5), 4, seed=11))
    fine_sphere = trimesh.creation.icosphere(5)
    fine = shape_indices(trimesh.Trimesh(fine_sphere.vertices * [3.0, 2.0, 1.5], fine_sphere.faces))
    _assert_invariant(coarse, fine, "retessellation")


# ----------------------------------------------------------------------------- real stones
@pytest.mark.parametrize(
    "name, units, volume",
    [("low_res_AAA.ply", "m", 1.116e-3), ("low_res_E22.ply", "m", 1.099e-3),
     ("low_res_E34.ply", "mm", 3.649e-3)],
)
def test_scanned_stones_load_and_give_sensible_indices(name, units, volume):
    """Volumes from the data README (trimesh, file units) to 1e-3; auto units must guess
    E34 as millimetres and the others as metres."""
    stone = load_mesh(os.path.join(STONES, name))
    assert isinstance(stone, ClastMesh)
    assert stone.units == units and stone.units_guessed
    assert stone.volume == pytest.approx(volume, rel=1e-3)
    assert stone.mesh.is_watertight and stone.mesh.is_winding_consistent
    assert stone.equivalent_diameter == pytest.approx((6.0 * stone.volume / math.pi) ** (1 / 3))
    result = shape_indices(stone)
    assert 0.0 < result["FI"] <= result["EI"] <= 1.0
    assert 0.0 < result["Rd"] <= 1.0
    assert 0.0 < result["Rg"] < 0.3
    assert 0.0 < result["R_insc"] < 0.5 * result["S"]
    assert result["volume"] == pytest.approx(stone.volume, rel=1e-9)


def test_mass_properties_of_a_box():
    """Solid box a x b x c of density rho: I = m (b^2 + c^2) / 12 etc., axes a proper rotation."""
    sides, density = np.array([0.2, 0.1, 0.05]), 2650.0
    box = _rigid(trimesh.creation.box(sides), 9, shift=(300.0, -100.0, 50.0))
    props = mass_properties(box, density)
    mass = density * sides.prod()
    expected = mass / 12.0 * np.array([sides[1] ** 2 + sides[2] ** 2, sides[0] ** 2 + sides[2] ** 2,
                                       sides[0] ** 2 + sides[1] ** 2])
    assert props["mass"] == pytest.approx(mass, rel=1e-9)
    assert np.allclose(props["principal_moments"], np.sort(expected), rtol=1e-9)
    assert np.allclose(props["centroid"], (300.0, -100.0, 50.0), atol=1e-9)
    axes = props["principal_axes"]
    assert np.linalg.det(axes) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(axes @ np.diag(props["principal_moments"]) @ axes.T, props["inertia"],
                       atol=1e-12 * expected.max())


# ----------------------------------------------------------------------------- loading errors
def test_units_given_and_guessed(tmp_path):
    path = tmp_path / "clast_mm.stl"
    trimesh.creation.box((120.0, 80.0, 60.0)).export(path)
    guessed = load_mesh(path)
    assert guessed.units == "mm" and guessed.units_guessed
    assert guessed.volume == pytest.approx(0.12 * 0.08 * 0.06, rel=1e-9)
    with pytest.raises(MeshError, match="120 m across in m.*--units"):
        load_mesh(path, units="m")  # a 120 m 'clast': the units given are wrong
    metre = tmp_path / "boulder.stl"
    trimesh.creation.box((1.25, 0.75, 0.5)).export(metre)  # exact in the float32 of STL
    given = load_mesh(metre, units="m")
    assert given.units == "m" and not given.units_guessed
    assert given.volume == pytest.approx(1.25 * 0.75 * 0.5, rel=1e-9)
    tiny = tmp_path / "dust.stl"
    trimesh.creation.box((1e-5, 1e-5, 1e-5)).export(tiny)
    with pytest.raises(MeshError, match="outside 0.1 mm"):
        load_mesh(tiny)


def test_repairs_are_reported(tmp_path):
    """A missing triangle is filled, flipped faces and inward normals are fixed."""
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    trimesh.Trimesh(box.vertices, box.faces[1:]).export(tmp_path / "small_hole.obj")
    repaired = load_mesh(tmp_path / "small_hole.obj")
    assert repaired.volume == pytest.approx(1e-3, rel=1e-9)
    assert any("hole" in line for line in repaired.repairs)
    sphere = trimesh.creation.icosphere(2, radius=0.05)
    faces = sphere.faces.copy()
    faces[::7] = faces[::7, ::-1]
    trimesh.Trimesh(sphere.vertices, faces, process=False).export(tmp_path / "miswound.ply")
    fixed = load_mesh(tmp_path / "miswound.ply")
    assert fixed.volume == pytest.approx(sphere.volume, rel=1e-6)  # PLY stores float32
    assert any("winding" in line for line in fixed.repairs)


def _write_large_hole(path):
    sphere = trimesh.creation.icosphere(3, radius=0.05)
    trimesh.Trimesh(sphere.vertices, sphere.faces[sphere.triangles_center[:, 2] < 0.035]).export(path)


def _write_two_bodies(path):
    a = trimesh.creation.box((0.1, 0.1, 0.1))
    b = trimesh.creation.box((0.1, 0.1, 0.1)).apply_translation((0.3, 0.0, 0.0))
    trimesh.util.concatenate([a, b]).export(path)


def _write_garbage(path):
    path.write_bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8).tobytes())


@pytest.mark.parametrize(
    "name, write, message",
    [
        ("missing.stl", None, "no such file"),
        ("large_hole.stl", _write_large_hole, "not closed"),
        ("two_bodies.stl", _write_two_bodies, "2 disconnected bodies"),
        ("garbage.stl", _write_garbage, "cannot be read"),
        ("garbage.ply", _write_garbage, "cannot be read"),
        ("clast.txt", lambda p: p.write_text("1 2 3\n"), "unsupported format"),
    ],
)
def test_mesh_errors_name_the_file(tmp_path, name, write, message):
    path = tmp_path / name
    if write is not None:
        write(path)
    with pytest.raises(MeshError) as error:
        load_mesh(path)
    assert str(path) in str(error.value)
    assert message in str(error.value)
