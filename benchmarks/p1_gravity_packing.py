#!/usr/bin/env python3
"""P1 reference problem (../shared/benchmarks/P1.md): gravity packing of N spheres.

Usage::

    python benchmarks/p1_gravity_packing.py --n 8000|32000 [--steps S] [--threads T]
        [--out DIR] [--init FILE] [--skin M]

Reads the initial state written by ``gen_init.py`` (generated into DIR when ``--init`` is
not given), builds the scene through the plugin registry as a user's scene would
(``linear_elastic`` with k_n = 1e5 N/m, k_t = k_n/1.167, mu = 0.5, restitution 0.3; six
plane walls; gravity 9.81 m/s^2), steps it with dt = 0.2 sqrt(m/k_n), and writes the final
positions (``DIR/final_positions.txt``, ``x y z`` per line) for ``analyze.py``.  Prints the
set-up/compilation time apart from the timed stepping loop, and last
``particle_steps_per_s=<float>``.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SHARED = Path(os.environ.get("DEM_SHARED", HERE.parent.parent / "shared"))
GRIDS = {8000: (20, 20, 20, 20000), 32000: (40, 40, 20, 5000)}

R = 0.005
RHO = 2710.0
KN = 1.0e5
MU = 0.5
E_REST = 0.3


def read_init(path: Path):
    with open(path) as f:
        lx, ly, lz, r = (float(v) for v in f.readline().split()[1:5])
    return np.loadtxt(path), (lx, ly, lz), r


def build(pos, box, r, threads, skin):
    from dem_core import SceneBuilder, Simulation

    b = SceneBuilder()
    b.add_spheres(pos, r, density=RHO)
    st = b.build()
    m = RHO * 4.0 / 3.0 * math.pi * r**3
    dt = 0.2 * math.sqrt(m / KN)
    sim = Simulation(st, dt=dt, gravity=(0.0, 0.0, -9.81), threads=threads, skin=skin)
    # P1 reads positions only, and LAMMPS's and LIGGGHTS's spheres carry no orientation
    sim.sphere_orientation = False
    lx, ly, lz = box
    for point, axis in (((0, 0, 0), (1, 0, 0)), ((lx, 0, 0), (-1, 0, 0)),
                        ((0, 0, 0), (0, 1, 0)), ((0, ly, 0), (0, -1, 0)),
                        ((0, 0, 0), (0, 0, 1)), ((0, 0, lz), (0, 0, -1))):
        sim.add_wall("plane", point, axis, group=1)
    sim.add_contact_model("linear_elastic", dict(normal_stiffness=KN, shear_stiffness=KN / 1.167,
                                                 friction_coefficient=MU,
                                                 restitution_coefficient=E_REST, dashpot="full"))
    return sim


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, choices=sorted(GRIDS), default=8000)
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--init", type=Path, default=None, help="gen_init.py PREFIX.txt to read")
    ap.add_argument("--skin", type=float, default=None, help="Verlet skin [m] (default: core's)")
    args = ap.parse_args(argv)
    nx, ny, nz, default_steps = GRIDS[args.n]
    steps = args.steps or default_steps
    out = args.out or Path(tempfile.mkdtemp(prefix="p1_dem_"))
    out.mkdir(parents=True, exist_ok=True)
    init = args.init
    if init is None:
        prefix = out / f"p1_N{args.n}"
        subprocess.run([sys.executable, str(SHARED / "benchmarks" / "gen_init.py"),
                        str(nx), str(ny), str(nz), str(prefix)], check=True, capture_output=True)
        init = Path(str(prefix) + ".txt")
    pos, box, r = read_init(init)

    import numba

    from dem_core.config import set_threads

    set_threads(args.threads)
    t0 = time.perf_counter()
    sim = build(pos, box, r, args.threads, args.skin)
    sim.prepare()
    sim.step(1)  # compiles (or loads from the numba cache) every kernel used
    t_setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    sim.step(steps - 1)
    t_loop = time.perf_counter() - t1
    rate = args.n * (steps - 1) / t_loop
    np.savetxt(out / "final_positions.txt", sim.state.position, fmt="%.10e")
    mem = sim.memory_bytes()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(f"N={args.n} steps={steps} threads={numba.get_num_threads()} dt={sim.dt:.6e} s "
          f"skin={sim.skin:.3g} m rebuilds={sim.n_rebuilds} pairs={sim.n_pairs}")
    print(f"setup_and_compile_s={t_setup:.3f} loop_s={t_loop:.3f}")
    held = sum(mem.values())
    print("bytes_per_sphere=%.0f (state %.0f, contacts %.0f, broad phase %.0f, forces %.0f)"
          % (held / args.n, mem["state"] / args.n, mem["contacts"] / args.n,
             mem["broad_phase"] / args.n, mem["forces"] / args.n))
    print(f"peak_rss_MiB={peak / 2**20:.1f}")
    print(f"final_positions={out / 'final_positions.txt'} init={init}")
    print(f"particle_steps_per_s={rate:.6g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
