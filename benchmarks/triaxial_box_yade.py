#!/usr/bin/env python3
"""The rigid-wall box triaxial (scenarios/triaxial_box.yaml) against YADE's
TriaxialStressController on the same particles, in one run.

Usage::

    python benchmarks/triaxial_box_yade.py [--out DIR] [--strain 0.15] [--yade yade]

Builds our scenario, writes its 1,000 initial spheres to ``DIR/spheres.txt``, runs ours
(``demrun``'s run API, one thread) and YADE (``yade -j1 -n -x``, a script written into
DIR) from them with the same material: linear springs (YADE's FrictPhys: kn = 2 E r1 r2 /
(r1 + r2), so E_yade = pi E_c / 2 gives our kn = pi E_c rmin^2 / (r1 + r2) for equal
radii; ks / kn = 1 / 1.167; a wall contact is as stiff as a sphere pair in both: the
scenario gives its walls half the modulus), friction 0.1 while consolidating and 0.5 in the shear between spheres and none
on the walls, Cundall local damping 0.3,
the same time step, isotropic consolidation to 50 kPa (six servo walls; YADE's servo is
its own), then a shear at a true strain rate of 0.1 1/s to ``--strain`` with the side
walls held at 50 kPa.  Prints, for each code: steps and wall time of each phase, the peak
q/p and eps_1 there, eps_v at the end, the largest deviation of sigma_3 (the mean of the
side walls) from 50 kPa during the shear; then the ratios.  Writes ``DIR/curves.json``
(q/p and eps_v against eps_1 of both).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SCENARIO = HERE.parent / "scenarios" / "triaxial_box.yaml"
TARGET = 5.0e4  # [Pa]
RATE = 0.1  # [1/s]

YADE_SCRIPT = r'''
import json, math, os, time
import numpy as np
from yade import *
from yade.utils import aabbWalls, sphere, unbalancedForce, setContactFriction

cfg = json.load(open(os.environ["BOX_CFG"]))
data = np.loadtxt(cfg["spheres"], ndmin=2)
young = math.pi * cfg["effective_modulus"] / 2.0
spheres = O.materials.append(FrictMat(young=young, poisson=1.0 / cfg["stiffness_ratio"],
                                      frictionAngle=math.atan(cfg["mu_consolidation"]),
                                      density=cfg["density"], label="spheres"))
walls_mat = O.materials.append(FrictMat(young=young, poisson=1.0 / cfg["stiffness_ratio"],
                                        frictionAngle=0.0, density=0.0, label="walls"))
lo, hi = cfg["box_min"], cfg["box_max"]
walls = aabbWalls([lo, hi], thickness=0.0, oversizeFactor=1.5, material="walls")
O.bodies.append(walls)
O.bodies.append([sphere(tuple(p[:3]), p[3], material="spheres") for p in data])
triax = TriaxialStressController(thickness=0.0, stressMask=7, internalCompaction=False,
                                 goal1=-cfg["target"], goal2=-cfg["target"],
                                 goal3=-cfg["target"], max_vel=cfg["max_speed"])
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()],
                    [Ip2_FrictMat_FrictMat_FrictPhys()], [Law2_ScGeom_FrictPhys_CundallStrack()]),
    triax,
    NewtonIntegrator(damping=cfg["damping"]),
]
O.dt = cfg["dt"]

def stresses():
    s = [abs(triax.stress(getattr(triax, "wall_" + w + "_id"))[k]) for w, k in
         (("left", 0), ("right", 0), ("bottom", 1), ("top", 1), ("back", 2), ("front", 2))]
    return s

t0 = time.perf_counter()
steps = 0
while True:
    O.run(200, True)
    steps += 200
    s = stresses()
    if unbalancedForce() < 1e-3 and max(abs(x / cfg["target"] - 1) for x in s) < 2e-3:
        break
    if steps > 600000:
        raise SystemExit("yade: no consolidation in 600000 steps")
t_cons, n_cons = time.perf_counter() - t0, steps
setContactFriction(math.atan(cfg["mu_shear"]))
O.materials[spheres].frictionAngle = math.atan(cfg["mu_shear"])
# the shear: z (YADE's front/back walls) strain-controlled, x and y stress-controlled
triax.stressMask = 3
triax.goal3 = -cfg["rate"]
h0, v0 = triax.depth, triax.width * triax.height * triax.depth
solid = sum(4.0 / 3.0 * math.pi * b.shape.radius ** 3 for b in O.bodies if isinstance(b.shape, Sphere))
porosity = 1.0 - solid / v0
curve = []
t0 = time.perf_counter()
steps = 0
while True:
    O.run(cfg["check_every"], True)
    steps += cfg["check_every"]
    lx, ly, h = triax.width, triax.height, triax.depth
    s = stresses()
    s3 = 0.25 * (s[0] + s[1] + s[2] + s[3])
    s1 = 0.5 * (s[4] + s[5])
    p, q = (s1 + 2 * s3) / 3.0, s1 - s3
    eps1, epsv = (h0 - h) / h0, (v0 - lx * ly * h) / v0
    curve.append([eps1, q / p, epsv, s3])
    if eps1 >= cfg["strain"]:
        break
print("YADE_RESULT " + json.dumps({"consolidation_steps": n_cons, "consolidation_s": t_cons,
                                   "shear_steps": steps, "shear_s": time.perf_counter() - t0,
                                   "porosity": porosity, "curve": curve}))
'''


def ours(out: Path, strain: float):
    """Our run of the scenario (one thread), and its initial spheres."""
    from dem_core.runner import run_scenario
    from dem_core.scenario import check_file
    from dem_core.scenario.run import build

    over = [f"protocol.params.axial_strain={strain}", "threads=1"]
    sc, params = check_file(SCENARIO, over)
    run = build(sc, params, str(SCENARIO))
    st = run.sim.state
    np.savetxt(out / "spheres.txt", np.c_[st.position, st.radius], header="x y z r [m]")
    cfg = dict(sc=sc, dt=run.sim.dt, contact=params[("contacts", 0)],
               wall_contact=params[("contacts", 1)])
    t0 = time.perf_counter()
    res = run_scenario(SCENARIO, out / "ours", overrides=over, progress=False, overwrite=True)
    wall = time.perf_counter() - t0
    import h5py

    with h5py.File(res.path) as f:
        ts = {k: f["time_series"][k][()] for k in ("step", "axial_strain", "stress_ratio",
                                                   "volumetric_strain", "sigma_2", "sigma_3",
                                                   "specimen_volume")}
        r = {k: f["results"][k][()] for k in f["results"]}
    shear = ts["step"] > r["steps_to_consolidate"]
    s_lat = 0.5 * (ts["sigma_2"] + ts["sigma_3"])
    curve = np.c_[ts["axial_strain"][shear], ts["stress_ratio"][shear],
                  ts["volumetric_strain"][shear], s_lat[shear]]
    stages = [s for s in res.stages]
    solid = float(np.sum(4.0 / 3.0 * np.pi * st.radius**3))
    v0 = float(ts["specimen_volume"][np.flatnonzero(shear)[0] - 1])  # the consolidated box
    return cfg, dict(porosity=1.0 - solid / v0, consolidation_steps=int(r["steps_to_consolidate"]),
                     consolidation_s=float(stages[0]["wall_s"]), shear_steps=int(stages[1]["steps"]),
                     shear_s=float(stages[1]["wall_s"]), total_s=wall, curve=curve.tolist())


def summary(name: str, d: dict) -> dict:
    c = np.asarray(d["curve"])
    k = int(np.argmax(c[:, 1]))
    return {"code": name, "porosity": d["porosity"], "consolidation_steps": d["consolidation_steps"],
            "consolidation_s": d["consolidation_s"], "shear_steps": d["shear_steps"],
            "shear_s": d["shear_s"],
            "us_per_step": 1e6 * (d["consolidation_s"] + d["shear_s"])
            / (d["consolidation_steps"] + d["shear_steps"]),
            "peak_q_over_p": float(c[k, 1]), "eps1_at_peak": float(c[k, 0]),
            "final_eps_v": float(c[-1, 2]),
            "max_sigma3_error": float(np.max(np.abs(c[:, 3] / TARGET - 1.0)))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--strain", type=float, default=0.15)
    ap.add_argument("--yade", default="yade")
    a = ap.parse_args()
    out = a.out or Path(tempfile.mkdtemp(prefix="triaxial_box_"))
    out.mkdir(parents=True, exist_ok=True)
    cfg, mine = ours(out, a.strain)
    sc = cfg["sc"]
    fill = sc.particles[0]
    contact = cfg["contact"]
    wall = cfg["wall_contact"]  # the scenario halves it: as stiff as a pair, as in YADE
    assert abs(wall.effective_modulus - contact.effective_modulus / 2) < 1e-6 * contact.effective_modulus
    yc = {"spheres": str(out / "spheres.txt"), "effective_modulus": contact.effective_modulus,
          "stiffness_ratio": contact.stiffness_ratio, "mu_consolidation": 0.1,
          "mu_shear": 0.5, "density": fill.density, "box_min": [0.0, 0.0, 0.0],
          "box_max": [0.12, 0.12, 0.18], "target": TARGET, "max_speed": 0.05,
          "damping": sc.local_damping, "dt": cfg["dt"], "rate": RATE, "strain": a.strain,
          "check_every": 500}
    (out / "box.json").write_text(json.dumps(yc))
    (out / "yade_box.py").write_text(YADE_SCRIPT)
    env = {**os.environ, "BOX_CFG": str(out / "box.json"), "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    p = subprocess.run([a.yade, "-j1", "-n", "-x", str(out / "yade_box.py")], env=env,
                       capture_output=True, text=True)
    yade_wall = time.perf_counter() - t0
    line = next((x for x in p.stdout.splitlines() if x.startswith("YADE_RESULT ")), None)
    if p.returncode != 0 or line is None:
        print(p.stdout[-2000:], p.stderr[-3000:], file=sys.stderr)
        return 1
    theirs = json.loads(line[len("YADE_RESULT "):])
    rows = [summary("ours", mine), summary("yade", theirs)]
    for r in rows:
        print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items()))
    o, y = rows
    print(f"yade process wall time {yade_wall:.1f} s (start-up included); ours {mine['total_s']:.1f} s")
    print(f"time per step ours/yade = {o['us_per_step'] / y['us_per_step']:.3f}")
    print(f"peak q/p ours/yade = {o['peak_q_over_p'] / y['peak_q_over_p']:.3f}; "
          f"final eps_v ours {o['final_eps_v']:.4f}, yade {y['final_eps_v']:.4f}")
    (out / "curves.json").write_text(json.dumps({"ours": mine["curve"], "yade": theirs["curve"]}))
    print(f"curves: {out / 'curves.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
