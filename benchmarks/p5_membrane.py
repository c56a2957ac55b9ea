#!/usr/bin/env python3
"""Paper-scale membrane benchmark (issue 5, item 5): a membrane of 300 mm diameter and
600 mm height, 2.5 mm particles (about 2e5 particles, 6e5 parallel bonds, Table 1
stiffnesses) at 50 kPa confining pressure around a rigid inner cylinder (a solid core
wall), ends fixed; prints bond-steps/s, particle-steps/s and the time step, and in the
same run the P1 sphere throughput, so that a membrane step compares with a step of as
many packed free spheres.

Usage::

    python benchmarks/p5_membrane.py [--radius 0.15] [--height 0.6] [--steps 400]
        [--p1-steps 300] [--rounds 10] [--settle-steps 20000] [--threads 1]

The spheres: the P1 N=8000 bed, settled, tiled in x and y to the membrane's particle
count, so that the comparison is with as many *packed* free spheres, as the bar asks.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--radius", type=float, default=0.15)
    ap.add_argument("--height", type=float, default=0.6)
    ap.add_argument("--pressure", type=float, default=5.0e4)
    ap.add_argument("--steps", type=int, default=400, help="membrane steps timed, in all")
    ap.add_argument("--p1-steps", type=int, default=300,
                    help="steps timed on the packed bed, in all")
    ap.add_argument("--rounds", type=int, default=10,
                    help="the two timings alternate in this many rounds (each gets "
                         "steps/rounds), so that both see the same machine")
    ap.add_argument("--settle-steps", type=int, default=None,
                    help="steps to settle the P1 N=8000 bed (default: its 20000)")
    ap.add_argument("--resettle-steps", type=int, default=5000,
                    help="steps the tiled bed settles again before it is timed")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)

    import numpy as np

    from dem_core import SceneBuilder, Simulation
    from dem_core.config import set_threads
    from dem_core.contract import SetupContext
    from dem_plugins.boundary import membrane as mb

    set_threads(args.threads)
    t0 = time.perf_counter()
    p = mb.Params(radius=args.radius, height=args.height, confining_pressure=args.pressure)
    blk = mb.particles(p)
    b = SceneBuilder()
    b.add_spheres(blk["position"], blk["radius"], density=blk["density"])
    sim = Simulation(b.build(), local_damping=0.7, threads=args.threads)
    # the rigid inner cylinder: a solid core at the specimen radius (the inner face)
    sim.add_wall("cylinder", (0, 0, 0), (0, 0, 1), radius=args.radius, outside=True, group=1)
    sim.add_contact_model("linear_elastic", dict(effective_modulus=1.06e6, stiffness_ratio=1.46,
                                                 friction_coefficient=0.5))
    h = mb.setup(sim, p, SetupContext(range(0, len(blk["position"])), ()))
    sim.prepare()
    sim.step(1)
    sim.step(20)  # warm: the first steps after set-up are not timed
    t_setup = time.perf_counter() - t0
    n = sim.state.n_particles
    m = sum(len(bs.pairs) for bs in sim.interactions.bonds)

    import math
    import subprocess
    import tempfile

    import p1_gravity_packing as p1

    # as many *packed* free spheres: the P1 N=8000 bed settled (its 20000 steps), then
    # tiled side by side in x and y until it has the membrane's particle count (the tiles
    # touch at most, as each bed kept r off its box walls); a fresh P1 lattice would be
    # mostly in free fall and its step far cheaper than a packed one
    nx, ny, nz, settle = p1.GRIDS[8000]
    out = Path(tempfile.mkdtemp(prefix="p5_p1_"))
    prefix = out / "p1_N8000"
    subprocess.run([sys.executable, str(p1.SHARED / "benchmarks" / "gen_init.py"), str(nx),
                    str(ny), str(nz), str(prefix)], check=True, capture_output=True)
    pos, box, r = p1.read_init(Path(str(prefix) + ".txt"))
    bed = p1.build(pos, box, r, args.threads, None)
    bed.prepare()
    t3 = time.perf_counter()
    bed.step(args.settle_steps if args.settle_steps is not None else settle)
    t_settle = time.perf_counter() - t3
    settled = bed.state.position.copy()
    tiles = math.ceil(n / len(settled))
    tx = math.ceil(math.sqrt(tiles))
    ty = math.ceil(tiles / tx)
    lx, ly, lz = box
    packed = np.concatenate([settled + np.array([ix * lx, iy * ly, 0.0])
                             for ix in range(tx) for iy in range(ty)][:tiles])
    s1 = p1.build(packed, (tx * lx, ty * ly, lz), r, args.threads, None)
    s1.prepare()
    # the tiles start without their contacts' tangential history: let them settle again
    s1.step(args.resettle_steps)
    n_p = len(packed)
    # the two timings alternate, round by round, so that a change of the machine's speed
    # during the run (other work, frequency) shows in both
    R = max(1, args.rounds)
    ms_m, ms_p = [], []
    for _ in range(R):
        k = max(1, args.steps // R)
        t1 = time.perf_counter()
        sim.step(k)
        ms_m.append((time.perf_counter() - t1) / k * 1e3)
        k = max(1, args.p1_steps // R)
        t2 = time.perf_counter()
        s1.step(k)
        ms_p.append((time.perf_counter() - t2) / k * 1e3)
    # the mean over all timed steps: the bed's neighbour rebuilds fall in some rounds only
    # and are part of its cost; the rounds' spread shows the machine's noise
    mean_m = float(np.mean(ms_m))
    mean_p = float(np.mean(ms_p))
    print(f"membrane: {n} particles, {m} bonds, dt={sim.dt:.4g} s (critical {sim.dt_critical:.4g} s), "
          f"{args.steps} steps, threads={args.threads}, setup+compile {t_setup:.1f} s, "
          f"unbalanced ratio {sim.unbalanced_force_ratio:.3g}, "
          f"mid-height radius {h.mid_height_radius():.5f} m")
    print(f"bond_steps_per_s={m / (mean_m * 1e-3):.6g}")
    rate = n / (mean_m * 1e-3)
    print(f"membrane_particle_steps_per_s={rate:.6g}")
    sph = n_p / (mean_p * 1e-3)
    i_, j_, _ = s1.particle_pairs()
    dij = np.linalg.norm(s1.state.position[i_] - s1.state.position[j_], axis=1)
    cn = 2.0 * float(np.sum(dij < 2.0 * r)) / n_p  # sphere-sphere, as P1.md counts it
    print(f"packed spheres: {n_p} ({tiles} tiles of the P1 N=8000 bed settled in "
          f"{t_settle:.1f} s, then {args.resettle_steps} steps together), {args.p1_steps} steps, "
          f"coordination 2 c/N = {cn:.2f} (P1 N=8000 at its end: 4.26), "
          f"{mean_p:.2f} ms/step")
    print(f"membrane step {mean_m:.2f} ms for {n} particles")
    print("rounds (membrane ms/step, packed ms/step, cost ratio): "
          + ", ".join(f"({a:.1f}, {b:.1f}, {(a / n) / (b / n_p):.2f})" for a, b in zip(ms_m, ms_p)))
    print(f"sphere_steps_per_s={sph:.6g} (packed P1 bed, N={n_p})")
    ratios = [(a / n) / (b / n_p) for a, b in zip(ms_m, ms_p)]
    print(f"cost_ratio={sph / rate:.3f}  (all timed steps: a membrane particle-step "
          f"costs this many packed sphere-steps; bar: 1.5); per round: median "
          f"{np.median(ratios):.3f}, range {min(ratios):.2f}-{max(ratios):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
