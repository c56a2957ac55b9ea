#!/usr/bin/env python3
"""Clump deposition benchmark (issue 4, item 9): N clumps of about 60 pebbles fall under
gravity into a box; prints pebble-steps per second, and in the same run the P1 sphere
throughput (``p1_gravity_packing.py``'s scene) so the two compare on one machine.

Usage::

    python benchmarks/p4_clump_deposition.py [--clumps 1000] [--steps 4000]
        [--p1-n 32000] [--p1-steps 3000] [--threads 1] [--template FILE.clump.h5]

The template is a clump template file (``demrun clump``); without one a deterministic
60-pebble template of a 1 : 0.75 : 0.6 ellipsoid of equivalent diameter 20 mm is built
(pebble radii 1.6-5.1 mm, overlapping; the pebble sizes of P1's 5 mm spheres).  Contact
law as P1 (``linear_elastic``, k_n = 1e5 N/m, k_t = k_n/1.167, mu = 0.5, restitution
0.3); clumps start on a lattice with seeded random orientations and velocities.
Prints ``pebble_steps_per_s``, ``sphere_steps_per_s`` (P1) and their ratio
``cost_ratio = sphere rate / pebble rate`` (bar: at most 1.5).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

KN = 1.0e5
MU = 0.5
E_REST = 0.3
RHO = 2710.0


def ellipsoid_template(n_target: int = 60, d_eq: float = 0.02, axes=(1.0, 0.75, 0.6)):
    """Pebbles centred on a grid inside an ellipsoid, each as large as fits (its distance
    to the surface, approximately), the grid refined until about ``n_target`` pebbles.
    Returns (offset (n,3) [m], radius (n,) [m], volume [m^3], principal inertia per
    density [m^5]) in the principal frame."""
    s = d_eq / 2.0 / np.cbrt(np.prod(axes))
    a = np.asarray(axes) * s  # semi-axes [m]
    best = None
    for k in np.linspace(2.0, 8.0, 61):
        g = [np.linspace(-ai * 0.8, ai * 0.8, max(1, int(round(k * ai / a[0])))) for ai in a]
        p = np.stack(np.meshgrid(*g, indexing="ij"), -1).reshape(-1, 3)
        f = np.sqrt(((p / a) ** 2).sum(1))
        p = p[f < 0.8]
        if len(p) == 0:
            continue
        # distance to the surface ~ (1 - f) * local semi-axis (min over axes)
        f = np.sqrt(((p / a) ** 2).sum(1))
        r = np.maximum((1.0 - f) * a.min(), 0.3 * a.min())
        if best is None or abs(len(p) - n_target) < abs(len(best[0]) - n_target):
            best = (p, r)
    p, r = best
    vol = 4.0 / 3.0 * math.pi * a.prod()
    inertia = vol / 5.0 * np.array([a[1]**2 + a[2]**2, a[0]**2 + a[2]**2, a[0]**2 + a[1]**2])
    return p, r, vol, inertia


def build_clumps(n_clumps: int, template, threads: int, seed: int = 7):
    from dem_core import SceneBuilder, Simulation

    off, rad, vol, inertia = template
    reach = float(np.max(np.linalg.norm(off, axis=1) + rad))
    spacing = 2.05 * reach
    nx = int(math.ceil(n_clumps ** (1 / 3)))
    idx = np.stack(np.meshgrid(np.arange(nx), np.arange(nx), np.arange(nx), indexing="ij"),
                   -1).reshape(-1, 3)[:n_clumps]
    pos = (idx + 0.5) * spacing + np.array([0.0, 0.0, 0.0])
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n_clumps, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    vel = rng.uniform(-0.05, 0.05, (n_clumps, 3))
    b = SceneBuilder()
    b.add_bodies(pos, q, off, rad, mass=RHO * vol, principal_inertia=RHO * inertia,
                 velocity=vel, volume=vol)
    box = nx * spacing
    sim = Simulation(b.build(), gravity=(0.0, 0.0, -9.81), threads=threads, safety_factor=0.2)
    for point, axis in (((0, 0, 0), (1, 0, 0)), ((box, 0, 0), (-1, 0, 0)),
                        ((0, 0, 0), (0, 1, 0)), ((0, box, 0), (0, -1, 0)),
                        ((0, 0, 0), (0, 0, 1))):
        sim.add_wall("plane", point, axis, group=1)
    sim.add_contact_model("linear_elastic", dict(normal_stiffness=KN, shear_stiffness=KN / 1.167,
                                                 friction_coefficient=MU,
                                                 restitution_coefficient=E_REST))
    return sim


def timed(sim, steps: int) -> tuple[float, float]:
    sim.prepare()
    sim.step(1)  # compile or load from the cache
    t = time.perf_counter()
    sim.step(steps - 1)
    return time.perf_counter() - t, steps - 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clumps", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--settle", type=int, default=0,
                    help="untimed steps first, so the timed ones run in a dense packing")
    ap.add_argument("--p1-n", type=int, default=32000, choices=(8000, 32000))
    ap.add_argument("--p1-steps", type=int, default=3000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--template", type=Path, default=None)
    ap.add_argument("--size", type=float, default=None,
                    help="scale the template to this equivalent diameter [m]")
    args = ap.parse_args(argv)

    from dem_core.config import set_threads

    set_threads(args.threads)
    if args.template:
        from dem_core.shapes.clump import load_template

        t = load_template(args.template)
        s = args.size / t.equivalent_diameter if args.size else 1.0
        template = (t.position * s, t.radius * s, t.volume * s**3,
                    np.asarray(t.principal_inertia_per_density) * s**5)
    else:
        template = ellipsoid_template()
    off, rad = template[0], template[1]
    sim = build_clumps(args.clumps, template, args.threads)
    if args.settle:
        sim.step(args.settle)
    secs, steps = timed(sim, args.steps)
    n_peb = sim.state.n_particles
    peb_rate = n_peb * steps / secs
    print(f"clumps={args.clumps} pebbles_per_clump={len(rad)} pebbles={n_peb} "
          f"radius={rad.min():.4g}..{rad.max():.4g} m dt={sim.dt:.4g} s steps={steps} "
          f"threads={args.threads} rebuilds={sim.n_rebuilds} pairs={sim.n_pairs} "
          f"contacts={sim.n_contacts}")
    mem = sim.memory_bytes()
    print("bytes_per_pebble=%.0f" % (sum(mem.values()) / n_peb))
    print(f"pebble_steps_per_s={peb_rate:.6g}")

    import p1_gravity_packing as p1
    import subprocess
    import tempfile

    nx, ny, nz, _ = p1.GRIDS[args.p1_n]
    out = Path(tempfile.mkdtemp(prefix="p4_p1_"))
    prefix = out / f"p1_N{args.p1_n}"
    subprocess.run([sys.executable, str(p1.SHARED / "benchmarks" / "gen_init.py"), str(nx),
                    str(ny), str(nz), str(prefix)], check=True, capture_output=True)
    pos, box, r = p1.read_init(Path(str(prefix) + ".txt"))
    s1 = p1.build(pos, box, r, args.threads, None)
    secs1, steps1 = timed(s1, args.p1_steps)
    sph_rate = args.p1_n * steps1 / secs1
    print(f"sphere_steps_per_s={sph_rate:.6g} (P1 N={args.p1_n}, {steps1} steps)")
    print(f"cost_ratio={sph_rate / peb_rate:.3f}  (a pebble-step costs this many sphere-steps)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
