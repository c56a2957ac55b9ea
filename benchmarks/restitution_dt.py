#!/usr/bin/env python3
"""Restitution of the linear spring-dashpot against the time step, both dashpot modes.

Usage: python benchmarks/restitution_dt.py [--phases 8]

A sphere (r = 10 mm, 2500 kg/m^3) hits a rigid plane at 0.3 m/s with ``linear_elastic``
(k_n = 1e5 N/m, no friction).  For each requested e and time step dt = f x 2/omega
(omega = sqrt(k_n/m)), the impact is run from ``--phases`` start positions spread over
one step (the first touch falls anywhere between two steps), and the rebound speed over
the approach speed is compared with e.  Prints the relative error in per cent: the mean
over the phases and their standard deviation.  The table in the docstring of
``dem_plugins/contact/linear_elastic.py`` is this script's output.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from dem_core import SceneBuilder, Simulation

R, RHO, KN, V0 = 0.01, 2500.0, 1e5, 0.3
FRACTIONS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
RESTITUTIONS = (0.05, 0.1, 0.3, 0.5, 0.8, 0.95)


def rebound(e: float, mode: str, dt: float, shift: float) -> float:
    """Rebound over approach speed [-] of one impact starting ``shift`` [m] higher."""
    b = SceneBuilder()
    b.add_spheres([[0.0, 0.0, R + 1e-7 + shift]], R, density=RHO, velocity=[[0.0, 0.0, -V0]])
    sim = Simulation(b.build(), dt=dt, force_time_step=True)
    sim.add_contact_model("linear_elastic", dict(
        normal_stiffness=KN, shear_stiffness=KN / 1.167, friction_coefficient=0.0,
        restitution_coefficient=e, dashpot=mode))
    sim.add_wall("plane", (0, 0, 0), (0, 0, 1))
    seen = False
    for _ in range(1_000_000):
        sim.step()
        if sim.n_contacts > 0:
            seen = True
        elif seen:
            break
    return float(sim.state.body_velocity[0, 2]) / V0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--phases", type=int, default=8)
    args = ap.parse_args()
    omega = math.sqrt(KN / (RHO * 4.0 / 3.0 * math.pi * R**3))
    print("relative error of e [%]: mean over start phases (std); dt = f x 2/omega")
    print("mode        e     " + "".join(f"f={f:<13g}" for f in FRACTIONS))
    for mode in ("no_tension", "full"):
        for e in RESTITUTIONS:
            cells = []
            for f in FRACTIONS:
                dt = f * 2.0 / omega
                err = np.array([rebound(e, mode, dt, ph * V0 * dt) for ph in
                                np.linspace(0.0, 1.0, args.phases, endpoint=False)]) / e - 1.0
                cells.append(f"{100 * err.mean():+7.2f} ({100 * err.std():5.2f})")
            print(f"{mode:<11s} {e:<5g} " + " ".join(cells), flush=True)


if __name__ == "__main__":
    main()
