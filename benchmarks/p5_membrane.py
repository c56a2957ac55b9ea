#!/usr/bin/env python3
"""Paper-scale membrane benchmark (issue 5, item 5): a membrane of 300 mm diameter and
600 mm height, 2.5 mm particles (about 2e5 particles, 6e5 parallel bonds, Table 1
stiffnesses) at 50 kPa confining pressure around a rigid inner cylinder (a solid core
wall), ends fixed; prints bond-steps/s, particle-steps/s and the time step, and in the
same run the P1 sphere throughput, so that a membrane step compares with a step of as
many packed free spheres.

Usage::

    python benchmarks/p5_membrane.py [--radius 0.15] [--height 0.6] [--steps 300]
        [--p1-n 32000] [--p1-steps 3000] [--threads 1]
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
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--p1-n", type=int, default=32000, choices=(8000, 32000))
    ap.add_argument("--p1-steps", type=int, default=3000)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)

    from dem_core import SceneBuilder, Simulation
    from dem_core.config import set_threads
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
    h = mb.setup(sim, p, particles=range(0, len(blk["position"])))
    sim.prepare()
    sim.step(1)
    t_setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    sim.step(args.steps)
    secs = time.perf_counter() - t1
    n = sim.state.n_particles
    m = sum(len(bs.pairs) for bs in sim._bonds)
    print(f"membrane: {n} particles, {m} bonds, dt={sim.dt:.4g} s (critical {sim.dt_critical:.4g} s), "
          f"{args.steps} steps, threads={args.threads}, setup+compile {t_setup:.1f} s, "
          f"unbalanced ratio {sim.unbalanced_force_ratio:.3g}, "
          f"mid-height radius {h.mid_height_radius():.5f} m")
    print(f"bond_steps_per_s={m * args.steps / secs:.6g}")
    rate = n * args.steps / secs
    print(f"membrane_particle_steps_per_s={rate:.6g}")

    import subprocess
    import tempfile

    import p1_gravity_packing as p1

    nx, ny, nz, _ = p1.GRIDS[args.p1_n]
    out = Path(tempfile.mkdtemp(prefix="p5_p1_"))
    prefix = out / f"p1_N{args.p1_n}"
    subprocess.run([sys.executable, str(p1.SHARED / "benchmarks" / "gen_init.py"), str(nx),
                    str(ny), str(nz), str(prefix)], check=True, capture_output=True)
    pos, box, r = p1.read_init(Path(str(prefix) + ".txt"))
    s1 = p1.build(pos, box, r, args.threads, None)
    s1.prepare()
    s1.step(1)
    t2 = time.perf_counter()
    s1.step(args.p1_steps)
    sph = args.p1_n * args.p1_steps / (time.perf_counter() - t2)
    print(f"sphere_steps_per_s={sph:.6g} (P1 N={args.p1_n})")
    print(f"cost_ratio={sph / rate:.3f}  (a membrane particle-step costs this many sphere-steps)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
