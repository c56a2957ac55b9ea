#!/usr/bin/env python3
"""Cost per step and per neighbour-list build against N (issue 2, item 3).

Usage: python benchmarks/broad_phase_scaling.py [--threads T] [--sizes 1000 10000 100000]

Two families of packings, each a jittered lattice at rest with contacts (linear_elastic,
no gravity, small random velocities):

* monodisperse: spheres of radius 5 mm;
* radius ratio 20, the triaxial geometry in miniature: pebbles of 25 mm in a cylinder
  wrapped in a shell of 1.25 mm beads (where the membrane goes), a third pebbles by count.

Prints, per N: the time of one step and of one neighbour-list build, both per particle
[ns], the pairs per particle, and the rebuild interval the skin gives; a flat ns/particle
column is linear scaling.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def monodisperse(n, r=0.005, rng=None):
    k = int(round(n ** (1 / 3)))
    s = 2.0 * r * 0.999
    g = (np.arange(k) + 0.5) * s
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pos += rng.uniform(-0.02 * r, 0.02 * r, pos.shape)
    return pos, np.full(len(pos), r)


def bidisperse(n, R=0.025, ratio=20.0, rng=None):
    """The triaxial geometry in miniature: pebbles of radius R on a jittered lattice in a
    cylinder, wrapped in a touching shell of beads of radius R/ratio (where the membrane
    goes), about a third of the particles pebbles and two thirds beads."""
    r = R / ratio
    n_big = max(8, n // 3)
    n_beads = n - n_big
    # cylinder of height H = 2 Rc holding n_big pebbles at spacing 2R
    s = 2.0 * R * 0.999
    rc = (n_big * s**3 / (2.0 * np.pi)) ** (1 / 3)
    k = int(np.ceil(2 * rc / s)) + 2
    g = (np.arange(k) - k / 2 + 0.5) * s
    lat = np.stack(np.meshgrid(g, g, (np.arange(k) + 0.5) * s, indexing="ij"), -1).reshape(-1, 3)
    big = lat[np.hypot(lat[:, 0], lat[:, 1]) < rc][:n_big]
    height = big[:, 2].max() + R
    # shell radius and the bead lattice on it (spacing 2r along the arc and the axis)
    rs = np.hypot(big[:, 0], big[:, 1]).max() + R + r
    n_theta = int(2 * np.pi * rs / (2 * r))
    n_z = max(1, n_beads // n_theta)
    th = np.arange(n_theta) * 2 * np.pi / n_theta
    zz = (np.arange(n_z) + 0.5) * height / n_z
    T, Z = np.meshgrid(th, zz, indexing="ij")
    beads = np.c_[rs * np.cos(T.ravel()), rs * np.sin(T.ravel()), Z.ravel()]
    pos = np.concatenate([big, beads])
    pos += rng.uniform(-0.02 * r, 0.02 * r, pos.shape)
    rad = np.r_[np.full(len(big), R), np.full(len(beads), r)]
    return pos, rad


def measure(pos, rad, threads, steps=50):
    from dem_core import SceneBuilder, Simulation

    rng = np.random.default_rng(0)
    b = SceneBuilder()
    b.add_spheres(pos, rad, density=2700.0, velocity=rng.normal(0, 1e-3, pos.shape))
    sim = Simulation(b.build(), threads=threads, safety_factor=0.2)
    sim.add_contact_model("linear_elastic", dict(normal_stiffness=1e5, shear_stiffness=1e5 / 1.167,
                                                 friction_coefficient=0.5))
    sim.prepare()
    sim.step(5)
    t = time.perf_counter()
    r0 = sim.n_rebuilds
    sim.step(steps)
    t_step = (time.perf_counter() - t) / steps
    reb = sim.n_rebuilds - r0
    t = time.perf_counter()
    for _ in range(3):
        sim.rebuild_neighbours()
    t_build = (time.perf_counter() - t) / 3
    return t_step, t_build, sim.n_pairs / len(rad), reb


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 3000, 10000, 30000, 100000])
    args = ap.parse_args(argv)
    rng = np.random.default_rng(1)
    print(f"{'packing':12s} {'N':>8s} {'big':>5s} {'step ns/p':>10s} {'build ns/p':>11s} "
          f"{'pairs/p':>8s} {'rebuilds/50':>11s}")
    for family, gen in (("mono", monodisperse), ("ratio20", bidisperse)):
        for n in args.sizes:
            pos, rad = gen(n, rng=rng)
            t_step, t_build, ppp, reb = measure(pos, rad, args.threads)
            nb = int((rad > 5 * rad.min()).sum())
            print(f"{family:12s} {len(rad):8d} {nb:5d} {1e9 * t_step / len(rad):10.1f} "
                  f"{1e9 * t_build / len(rad):11.1f} {ppp:8.2f} {reb:11d}", flush=True)


if __name__ == "__main__":
    main()
