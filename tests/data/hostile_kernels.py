"""Every kernel family on hostile inputs (run in a subprocess by tests/test_kernel_safety.py).

Hostile: NaN, infinite and 1e300 m positions, coincident particles, zero-length wall
axes, degenerate triangles, empty lists, one particle.  A kernel may give NaN for NaN
input, and a Python-level check may raise; what it must never do is read or write
outside its arrays (sentinel entries past every output's used part are checked) or
crash the interpreter.  Prints ``ok <cases>`` and exits 0 when every case held.

Work is split into one and two chunks everywhere.  By default every kernel runs its
one-thread variant (dem_core.config.ThreadedKernel: the same source, compiled without
``parallel``); ``DEM_HOSTILE_PARALLEL=1`` also steps scenes on two threads, compiling
the parallel variants too (the slow bounds-checked run does).
"""

from __future__ import annotations

import os
import sys

import numpy as np

#: numba thread counts the scenes are stepped with
THREADS = (1, 2) if os.environ.get("DEM_HOSTILE_PARALLEL") == "1" else (1,)

CASES = 0


def case(fn):
    global CASES
    try:
        fn()
    except (ValueError, ArithmeticError, RuntimeError) as exc:  # refused: fine
        if "IndexError" in type(exc).__name__:
            raise
    CASES += 1


HOSTILE = [np.nan, np.inf, -np.inf, 1e300, -1e300, 1e-300]


def hostile_positions(n=40, seed=0):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, 0.05, (n, 3))
    for k, v in enumerate(HOSTILE):
        pos[k, k % 3] = v
    pos[10] = pos[11]  # coincident
    return pos


# ---------------------------------------------------------------- neighbour lists
def neighbours():
    from dem_core.config import set_threads
    from dem_core.kernels import neighbors as kn
    from dem_core.kernels.integrate import even_chunks

    for threads in (1, 2):  # chunks; numba threads as THREADS says
        set_threads(2 if threads == 2 and 2 in THREADS else 1)
        pos = hostile_positions()
        n = len(pos)
        rad = np.full(n, 0.004)
        rad[::3] = 0.009
        level, rmax = kn.assign_levels(rad)
        cell = 2.0 * rmax + 0.001
        chunks = even_chunks(n, threads)
        start, item, offset, grid = kn.build_hash(pos, level, cell, len(rmax), chunks)
        assert start[-1] == n and sorted(item.tolist()) == list(range(n))
        body = np.arange(n, dtype=np.int32)
        bond_start = np.zeros(n + 1, dtype=np.int64)
        bond_partner = np.zeros(1, dtype=np.int32)
        for width in (1, 16):
            scratch = np.zeros((n, width), dtype=np.int32)
            count = np.zeros(n, dtype=np.int64)
            touch = np.zeros(n, dtype=np.int64)
            longest = kn.fill_rows(pos, rad, level, body, cell, offset, grid, start, item,
                                   bond_start, bond_partner, 0.001, chunks, scratch, count, touch)
            assert longest >= 0 and np.all(count >= 0)
            assert np.all((scratch >= 0) & (scratch < n))
        # wall lists: every particle against walls of every kind, some with NaN geometry
        kind = np.array([0, 1, 2, 2, 0], dtype=np.int32)
        point = np.array([[0, 0, 0], [0, 0, 0.02], [0, 0, 0], [np.nan, 0, 0], [0, 0, np.inf]], float)
        axis = np.array([[0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 0, 0]], float)
        wrad = np.array([0.0, 0.0, 0.05, -0.01, 0.0])
        ext = np.array([np.inf, 0.03, np.inf, np.nan, np.inf])
        counts = np.zeros(threads, dtype=np.int64)
        kn.count_wall_candidates(pos, rad, kind, point, axis, wrad, ext, 0.001, chunks, counts)
        offsets = np.zeros(threads + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        c = int(offsets[-1])
        extra = 32
        out_w = np.full(c + extra, -7, dtype=np.int32)
        out_p = np.full(c + extra, -7, dtype=np.int32)
        hist = np.full((c + extra, 3), -7.0)
        kn.fill_wall_list(pos, rad, kind, point, axis, wrad, ext, 0.001, chunks, offsets, out_w,
                          out_p, hist, np.zeros(0, np.int32), np.zeros(0, np.int32), 0,
                          np.zeros((0, 3)))
        assert np.all(out_w[c:] == -7) and np.all(out_p[c:] == -7) and np.all(hist[c:] == -7.0)
        assert np.all((out_p[:c] >= 0) & (out_p[:c] < n))


# ---------------------------------------------------------------- whole steps
def scene(positions, velocities=None, threads=1, walls=(), clumps=False):
    from dem_core import SceneBuilder, Simulation

    b = SceneBuilder()
    if clumps:
        off = np.array([[-0.003, 0, 0], [0.003, 0, 0]])
        b.add_bodies(positions, np.tile([1.0, 0, 0, 0], (len(positions), 1)), off,
                     np.array([0.004, 0.004]), mass=1e-3, principal_inertia=(1e-8, 2e-8, 2e-8))
    else:
        b.add_spheres(positions, 0.004, density=2500.0, velocity=velocities)
    sim = Simulation(b.build(), threads=threads)
    for w in walls:
        sim.add_wall(*w)
    sim.add_contact_model("linear_elastic", dict(normal_stiffness=1e4, shear_stiffness=8e3,
                                                 friction_coefficient=0.5))
    sim.prepare()
    return sim


def poison_and_step(sim, what):
    from dem_core import NumericalBlowUp

    st = sim.state
    if what == "position":
        st.body_position[0] = np.nan
        st.refresh_particles()
    elif what == "velocity":
        st.body_velocity[1] = np.inf
        st.refresh_particles()
    elif what == "far":
        st.body_position[2] = 1e300
        st.refresh_particles()
    elif what == "coincident":
        st.body_position[3] = st.body_position[4]
        st.refresh_particles()
    elif what == "wall":
        sim.wall_point[0] = np.nan
        sim.wall_axis[0] = 0.0
    elif what == "orientation":
        st.body_orientation[0] = 0.0
        st.refresh_particles()
    try:
        for _ in range(3):
            sim.needs_rebuild = True
            sim.step(5)
    except NumericalBlowUp:
        pass


def steps():
    rng = np.random.default_rng(1)
    pos = rng.uniform(0.0, 0.04, (30, 3)) + np.arange(30)[:, None] * [0.0, 0.0, 0.009]
    walls = [("plane", (0, 0, -0.01), (0, 0, 1)), ("cylinder", (0, 0, 0), (0, 0, 1), 0.3),
             ("disk", (0, 0, 0.5), (0, 0, -1), 0.0, 0.2)]
    for threads in THREADS:
        for what in ("position", "velocity", "far", "coincident", "wall"):
            case(lambda: poison_and_step(scene(pos, threads=threads, walls=walls), what))
        for what in ("position", "orientation", "coincident", "far"):
            case(lambda: poison_and_step(scene(pos, threads=threads, walls=walls, clumps=True), what))
    case(lambda: scene(pos[:1]).step(10))  # one particle, no pairs
    case(lambda: scene(pos[:2], walls=walls).step(10))


# ---------------------------------------------------------------- bonds and membranes
def bonds():
    from dem_core import NumericalBlowUp
    from dem_plugins.boundary import membrane_lattice as ml

    sim = scene(np.array([[0, 0, 0], [0.0079, 0, 0], [0.0158, 0, 0.0]]))
    sim.add_bonds("parallel_bond", dict(normal_stiffness=1e8, shear_stiffness=1e8),
                  [[0, 1], [1, 2]])
    sim.state.body_position[1] = sim.state.body_position[0]  # a zero-length bond
    sim.state.refresh_particles()
    try:
        sim.step(5)
    except NumericalBlowUp:
        pass
    lat = ml.lattice(0.02, 0.02, 0.0025)
    p = lat.position.copy()
    p[0] = np.nan
    p[5] = p[6]  # a degenerate triangle
    out = np.zeros((lat.n_particles + 4, 3))
    out[-4:] = -7.0
    ml.pressure_forces(p, lat.triangles, 1e4, out[: lat.n_particles])
    assert np.all(out[-4:] == -7.0)
    normals = np.zeros((lat.n_particles, 3))
    ml.vertex_normals(p, lat.triangles, normals)


# ---------------------------------------------------------------- fills, gaps, shapes
def fills_and_shapes():
    from dem_core.kernels.packing import random_fill
    from dem_core.kernels.walls import pair_gaps

    for lo, hi in (((0, 0, 0), (1e-2, 1e-2, 1e-2)), ((0, 0, 0), (100.0, 100.0, 100.0))):
        pts, n = random_fill(np.full(50, 0.001), np.array(lo, float), np.array(hi, float), False,
                             0.0, 0.0, 0.0, 3, 50)
        assert 0 <= n <= 50 and np.all(np.isfinite(pts))
    pts, n = random_fill(np.array([0.01]), np.zeros(3), np.full(3, 0.02), True, 0.01, 0.01,
                         0.01, 1, 10)
    pos = hostile_positions()
    kind = np.array([0, 1, 2], dtype=np.int32)
    g = pair_gaps(np.array([0, 1, 2] * 10, np.int32), np.arange(30, dtype=np.int32), 30, kind,
                  np.zeros((3, 3)), np.array([[0, 0, 1.0]] * 3), np.array([0, 0, 0.05]),
                  np.array([np.inf, 0.02, np.inf]), pos, np.full(len(pos), 0.004))
    assert g.shape == (30,)
    import trimesh

    from dem_core.shapes.clump import bubble_pack
    from dem_core.shapes.indices import shape_indices
    from dem_core.shapes.mesh import MeshError, load_mesh

    flat = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]],
                           faces=[[0, 1, 2], [1, 3, 2]], process=False)
    for mesh in (flat, trimesh.creation.box(extents=(1e-6, 1.0, 1.0))):
        case(lambda: bubble_pack(mesh, 100.0, 0.2, resolution=8))
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "flat.stl"
        flat.export(f)
        try:
            shape_indices(load_mesh(f))
        except MeshError:
            pass


if __name__ == "__main__":
    for family in (neighbours, steps, bonds, fills_and_shapes):
        family()
        CASES += 1
    print(f"ok {CASES}")
    sys.stdout.flush()
