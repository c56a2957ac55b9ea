#!/usr/bin/env python3
"""Per-step cost of small scenes, where the step is bound by the calls, not the work.

Usage::

    python benchmarks/small_scenes.py [--steps 5000] [SCENARIO ...]

For each scenario (default: the sliding scenes of ``scenarios/sliding/`` and the
membrane piece of ``scenarios/sliding.yaml``), after 2000 warm-up steps, the wall time per
step of 5000 steps on one thread through:

* ``dispatch``: the step-by-step loop calling each kernel through numba's type dispatch
  (``DEM_CHECKED_DISPATCH=1``: numba types every argument on every call, ~14 us for a
  kernel that takes the views);
* ``bound``: the loop with the kernels bound to their compiled functions (the default);
* ``fused``: many steps per call (``fuse_steps: true``, :mod:`dem_core.fused`), where the
  scene allows it (no hooks), and whether it ended bit for bit where the loop did.

Prints one line per scene and path, and ``speedup_fused_vs_dispatch=<float>`` per scene.
Measured (2026-12-25, one thread of the 2-core machine), dispatch / bound / fused
us/step: block on a wall (1 particle) 12.6 / 8.9 / 2.5, clast on a wall (75 pebbles)
21.2 / 15.9 / 3.7, two clasts (150) 15.9 / 12.9 / 4.5, the 340-particle membrane piece
62 / 57 / 46 (its bond kernel's own work dominates), membrane on membrane (724) 119 /
108 / 100, clast on membrane (1362) 193 / 157 / 178; every fused run ends bit for bit
where the loop does.  From 256 particles on, one thread runs numba's parallel
compilation of the kernels (``dem_core.config.ONE_THREAD_VARIANT``): the membrane piece
took 99 / 92 / 78 on the serial one.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _one(path: str, fuse: bool, steps: int) -> dict:
    """Run in this process: us/step and a fingerprint of the final state."""
    import hashlib

    from dem_core.fused import eligible
    from dem_core.scenario import check_file
    from dem_core.scenario.run import build

    sc, params = check_file(path, ["sweep=null", f"fuse_steps={'true' if fuse else 'false'}"])
    sim = build(sc, params, path).sim
    sim.step(2000)
    t0 = time.perf_counter()
    sim.step(steps)
    us = (time.perf_counter() - t0) / steps * 1e6
    h = hashlib.sha256(sim.state.position.tobytes() + sim.state.velocity.tobytes()).hexdigest()
    return {"us": us, "eligible": eligible(sim), "hash": h, "particles": sim.state.n_particles}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", nargs="*")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(_one(a.child[0], a.child[1] == "fused", a.steps)))
        return 0
    paths = a.scenarios or sorted(str(p) for p in (ROOT / "scenarios" / "sliding").glob("*.yaml")) + [
        str(ROOT / "scenarios" / "sliding.yaml")]
    for path in paths:
        rows = {}
        for label, mode, env in (("dispatch", "loop", {"DEM_CHECKED_DISPATCH": "1"}),
                                 ("bound", "loop", {}), ("fused", "fused", {})):
            out = subprocess.run([sys.executable, __file__, "--steps", str(a.steps), "--child", path, mode],
                                 capture_output=True, text=True, env={**os.environ, **env}, check=True)
            rows[label] = json.loads(out.stdout.strip().splitlines()[-1])
        name = Path(path).name
        same = rows["fused"]["hash"] == rows["bound"]["hash"] == rows["dispatch"]["hash"]
        for label, r in rows.items():
            note = "" if label != "fused" else (" (not eligible: the loop)" if not r["eligible"] else
                                                f" (bit for bit: {same})")
            print(f"{name:28s} {r['particles']:6d} particles  {label:8s} {r['us']:8.2f} us/step{note}")
        print(f"speedup_fused_vs_dispatch[{name}]={rows['dispatch']['us'] / rows['fused']['us']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
