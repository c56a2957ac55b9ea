"""Protocol ``suspension``: the paper's membrane suspension test (section 4.2): a strip
clamped horizontally over ``clamp_rows`` rows at one end (the paper: 20 mm) hangs under
gravity (the scenario's) and is relaxed until the unbalanced-force ratio is below
``unbalanced_ratio`` (1e-10); the vertical displacement is read at ``points`` measuring
points evenly spaced along the free length (the rows nearest to them, averaged over the
width).

Results: ``position`` [m] (distance of each point from the innermost clamped row, along
the undeformed strip), ``displacement`` [m] (vertical, negative downwards),
``free_length`` [m].
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid")

    points: int = Field(10, ge=1)
    unbalanced_ratio: float = Field(1e-10, gt=0)
    check_every: int = Field(200, gt=0)
    min_steps: int = Field(1000, ge=0, description="steps before the criterion is checked")


class Handle:
    def __init__(self, sim, params: Params, boundaries):
        strips = [b for b in boundaries if hasattr(b, "set_pull_velocity")]
        if not strips:
            raise ValueError("suspension needs a 'membrane_strip' boundary (clamp: near)")
        self.strip, self.params = strips[0], params
        self.check_every = params.check_every
        self.start = sim.step_count
        lat = self.strip.lattice
        x0 = lat.position[:, 0]
        rows = lat.ring
        c = self.strip.params.clamp_rows
        self.x_clamp = float(x0[rows == c - 1].mean())
        self.free_length = float(x0[rows == rows.max()].mean() - self.x_clamp)
        self.position = self.free_length * np.arange(1, params.points + 1) / params.points
        row_x = np.array([x0[rows == k].mean() for k in range(rows.max() + 1)])
        self.rows = [int(np.argmin(np.abs(row_x - (self.x_clamp + p)))) for p in self.position]
        self.position = row_x[self.rows] - self.x_clamp  # the rows actually read

    def criterion(self, sim) -> bool:
        return (sim.step_count - self.start >= self.params.min_steps
                and sim.unbalanced_force_ratio < self.params.unbalanced_ratio)

    def displacement(self, sim) -> np.ndarray:
        s = self.strip
        z = sim.state.position[s.first:s.first + s.lattice.n_particles, 2]
        z0 = s.lattice.position[:, 2]
        return np.array([(z - z0)[s.lattice.ring == k].mean() for k in self.rows])

    def results(self, sim) -> dict:
        return {"position": (self.position, "m"), "displacement": (self.displacement(sim), "m"),
                "free_length": (self.free_length, "m")}

    def state(self) -> dict:
        return {"start": self.start}

    def restore(self, d: dict) -> None:
        self.start = int(d["start"])


def attach(sim, params: Params, boundaries=()) -> Handle:
    return Handle(sim, params, boundaries)


class Suspension:
    """Plugin object registered as ``suspension`` (group ``dem_core.protocols``)."""

    name = "suspension"
    Params = Params
    attach = staticmethod(attach)
