#!/usr/bin/env python3
"""Cost per step and per neighbour-list build against N (issue 2, item 3).

Usage: python benchmarks/broad_phase_scaling.py [--threads T] [--sizes 1000 10000 100000]

Two families of packings, each a jittered lattice at rest with contacts (linear_elastic,
no gravity, small random velocities):

* monodisperse: spheres of radius 5 mm;
* bidisperse, radius ratio 20: pebbles of 25 mm and beads of 1.25 mm (the triaxial test
  puts membrane beads of that size beside clasts) filling the space between the pebbles.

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
    r = R / ratio
    # beads on a lattice filling a cube, pebbles on a coarse lattice, beads inside removed
    s = 2.0 * r * 0.999
    # choose the cube so that about n beads remain (pebbles take ~ 30 % of the volume)
    side = (n / 0.7) ** (1 / 3) * s
    g = (np.arange(int(side / s)) + 0.5) * s
    beads = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    gb = np.arange(R * 1.1, side - R, 2.6 * R)
    big = np.stack(np.meshgrid(gb, gb, gb, indexing="ij"), -1).reshape(-1, 3)
    if len(big):
        from scipy.spatial import cKDTree

        d, _ = cKDTree(big).query(beads)
        beads = beads[d > R + r * 0.999]
    beads += rng.uniform(-0.02 * r, 0.02 * r, beads.shape)
    pos = np.concatenate([big, beads])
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
        sim._rebuild()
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
