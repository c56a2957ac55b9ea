"""`demrun shapes`, `demrun clump` and `demrun synth` on real files (issue 4, items 3-4, 6)."""

from __future__ import annotations

import csv
import shutil
import warnings
from pathlib import Path

import h5py
import pytest
import trimesh

from dem_core.cli import main
from dem_core.shapes.clump import load_template
from dem_core.shapes.indices import shape_indices
from dem_core.shapes.mesh import load_mesh

STONES = Path(__file__).resolve().parent / "data" / "stones"


def test_shapes_of_a_folder_with_mixed_units(tmp_path, capsys):
    out = tmp_path / "shapes"
    assert main(["shapes", str(STONES), "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "low_res_E34.ply: units mm (guessed)" in printed
    assert "low_res_AAA.ply: units m (guessed)" in printed
    with open(out / "shape_indices.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["file"] for r in rows] == ["low_res_AAA.ply", "low_res_E22.ply", "low_res_E34.ply"]
    for r in rows:
        ei, fi = float(r["EI"]), float(r["FI"])
        assert 0 < fi <= ei <= 1 and 0 < float(r["Rd"]) <= 1 and 0 < float(r["Rg"]) < 0.3
    vol = {r["file"]: float(r["volume [m^3]"]) for r in rows}
    # the README's volumes, E34 converted from mm^3 (the file is in millimetres)
    assert vol["low_res_AAA.ply"] == pytest.approx(1.116e-3, rel=2e-3)
    assert vol["low_res_E34.ply"] == pytest.approx(3.649e-3, rel=2e-3)
    with h5py.File(out / "shape_indices.h5") as f:
        assert f["volume"].attrs["units"] == "m^3" and len(f["EI"]) == 3
    assert (out / "shape_histograms.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_shapes_names_a_broken_file_and_keeps_the_others(tmp_path, capsys):
    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(STONES / "low_res_AAA.ply", folder)
    (folder / "broken.stl").write_text("solid nothing\nendsolid nothing\n")
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.02)
    keep = ball.triangles_center[:, 2] < 0.01  # a cap cut off: a hole too large to fill
    trimesh.Trimesh(ball.vertices, ball.faces[keep]).export(folder / "open.stl")
    out = tmp_path / "out"
    assert main(["shapes", str(folder), "--out", str(out), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "broken.stl" in err and "open.stl" in err and "Traceback" not in err
    with open(out / "shape_indices.csv") as f:
        assert [r["file"] for r in csv.DictReader(f)] == ["low_res_AAA.ply"]


def test_clump_writes_templates_and_prints_np_and_rf(tmp_path, capsys):
    out = tmp_path / "tpl"
    assert main(["clump", str(STONES / "low_res_AAA.ply"), "--distance", "100", "--ratio",
                 "0.2", "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "N_p =" in printed and "R_f =" in printed
    t = load_template(out / "low_res_AAA.clump.h5")
    assert t.n_pebbles > 10 and 0.8 < t.filling_rate < 1.05
    assert t.volume == pytest.approx(1.116e-3, rel=2e-3)
    assert t.source == "low_res_AAA.ply"


def test_clump_sweep_writes_the_fig7_table_and_plot(tmp_path, capsys):
    out = tmp_path / "fig7"
    assert main(["clump", str(STONES / "low_res_AAA.ply"), "--distance", "80", "120",
                 "--ratio", "0.3", "--out", str(out), "--no-progress"]) == 0
    with open(out / "clump_sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["distance_deg"]) for r in rows] == [80.0, 120.0]
    n = [float(r["n_pebbles"]) for r in rows]
    rf = [float(r["filling_rate"]) for r in rows]
    assert n[1] > n[0] and rf[1] > rf[0]  # smoother with more pebbles, as in Fig. 7
    assert (out / "clump_sweep.png").read_bytes()[:4] == b"\x89PNG"


def test_clump_sphere_writes_the_sphere_of_equal_volume(tmp_path, capsys):
    """--sphere: one pebble of the mesh's volume at its centre of volume (N_p = 1, DT/DS =
    1), a sphere's inertia; the same volume and centroid as the bubble-packed template."""
    import numpy as np

    out = tmp_path / "tpl"
    assert main(["clump", str(STONES / "low_res_AAA.ply"), "--sphere", "--out", str(out),
                 "--no-progress"]) == 0
    assert "spheres of equal volume: N_p = 1.0" in capsys.readouterr().out
    t = load_template(out / "low_res_AAA.clump.h5")
    mesh = load_mesh(STONES / "low_res_AAA.ply").mesh
    packed = main(["clump", str(STONES / "low_res_AAA.ply"), "--out", str(tmp_path / "p"),
                   "--no-progress"]) == 0 and load_template(tmp_path / "p" / "low_res_AAA.clump.h5")
    assert t.n_pebbles == 1 and t.filling_rate == 1.0
    assert t.volume == pytest.approx(abs(mesh.volume), rel=1e-12)
    assert 4.0 / 3.0 * np.pi * t.radius[0] ** 3 == pytest.approx(t.volume, rel=1e-12)
    assert t.volume == pytest.approx(packed.volume, rel=1e-12)
    np.testing.assert_allclose(t.centroid, packed.centroid, rtol=0, atol=1e-9 * t.equivalent_diameter)
    np.testing.assert_allclose(t.principal_inertia_per_density, 0.4 * t.volume * t.radius[0] ** 2,
                               rtol=1e-12)
    assert main(["clump", str(STONES / "low_res_AAA.ply"), "--sphere", "--ratio", "0.2", "0.3",
                 "--out", str(tmp_path / "x")]) == 2
    assert "--sphere" in capsys.readouterr().err


@pytest.mark.parametrize("args, words", [
    (["--distance", "200"], "between 0 and 180"),
    (["--ratio", "0"], "(0, 1]"),
])
def test_clump_refuses_bad_parameters(args, words, tmp_path, capsys):
    assert main(["clump", str(STONES / "low_res_AAA.ply"), "--out", str(tmp_path)] + args) == 2
    assert words in capsys.readouterr().err


def test_synth_writes_meshes_that_load(tmp_path, capsys):
    out = tmp_path / "syn"
    # ranges inside the smooth texture's reach keep it quick (the reach itself is
    # tests/test_synthetic_clasts.py's); the targets are drawn inside them
    assert main(["synth", "--count", "2", "--seed", "4", "--Rd", "0.3", "0.4", "--Rg", "0.05",
                 "0.08", "--out", str(out), "--no-progress"]) == 0
    meshes = sorted(out.glob("*.stl"))
    assert len(meshes) == 2
    for m in meshes:
        mesh = trimesh.load(m, force="mesh")
        assert mesh.is_watertight
    with open(out / "targets.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and all(0.5 <= float(r["EI"]) <= 1.0 for r in rows)
    assert all(0.3 <= float(r["Rd"]) <= 0.4 and 0.05 <= float(r["Rg"]) <= 0.08 for r in rows)
    # the measured indices beside the targets, as `demrun shapes` measures the written file
    for r in rows:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            measured = shape_indices(load_mesh(out / r["file"]))
        for key in ("EI", "FI", "Rd", "Rg"):
            assert float(r[f"{key}_measured"]) == pytest.approx(measured[key], abs=2e-3)
        met = all(abs(float(r[f"{k}_measured"]) - float(r[k])) <= tol
                  for k, tol in (("EI", 0.01), ("FI", 0.01), ("Rd", 0.03), ("Rg", 0.01)))
        assert r["met"] == str(int(met))
    assert "within tolerance of their targets for" in capsys.readouterr().out
