"""Protocol ``suspension``: the paper's membrane suspension test (section 4.2): a strip
clamped horizontally over ``clamp_rows`` rows at one end (the paper: 20 mm) hangs under
gravity (the scenario's) and is relaxed until the unbalanced-force ratio is below
``unbalanced_ratio`` (1e-10); the vertical displacement is read at ``points`` measuring
points evenly spaced along the free length (the rows nearest to them, averaged over the
width).

Results: ``position`` [m] (distance of each point from the innermost clamped row, along
the undeformed strip), ``displacement`` [m] (vertical, negative downwards),
``free_length`` [m], ``converged`` (1 when the ratio reached ``unbalanced_ratio``),
``unbalanced_force_ratio`` [-] at the end, and ``message`` when it did not converge.

Stall: when the unbalanced-force ratio has not fallen by 10 % over ``stall_steps`` steps
the strip cannot relax further (round-off of stiff bonds, or too little damping); the
criterion then ends the stage with ``converged`` 0 and a message saying so, instead of
running the stage's remaining steps at the stalled ratio.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    points: int = Field(10, ge=1)
    unbalanced_ratio: float = Field(1e-10, gt=0)
    check_every: int = Field(200, gt=0)
    min_steps: int = Field(1000, ge=0, description="steps before the criterion is checked")
    stall_steps: int = Field(200_000, gt=0, description="steps without the unbalanced-force "
                                                       "ratio falling by 10 % that end the "
                                                       "test as stalled")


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

        self.best = float("inf")  # lowest unbalanced-force ratio seen, and when
        self.best_step = sim.step_count
        self.stalled = False
        self.ratio = float("inf")

    def criterion(self, sim) -> bool:
        r = sim.unbalanced_force_ratio
        self.ratio = r
        if r < 0.9 * self.best:
            self.best, self.best_step = r, sim.step_count
        if sim.step_count - self.start < self.params.min_steps:
            return False
        if r < self.params.unbalanced_ratio:
            return True
        if sim.step_count - self.best_step >= self.params.stall_steps:
            self.stalled = True
            return True
        return False

    def displacement(self, sim) -> np.ndarray:
        s = self.strip
        z = sim.state.position[s.first:s.first + s.lattice.n_particles, 2]
        z0 = s.lattice.position[:, 2]
        return np.array([(z - z0)[s.lattice.ring == k].mean() for k in self.rows])

    def results(self, sim) -> dict:
        r = sim.unbalanced_force_ratio
        converged = bool(r < self.params.unbalanced_ratio)
        out = {"position": (self.position, "m"), "displacement": (self.displacement(sim), "m"),
               "free_length": (self.free_length, "m"), "converged": (int(converged), "1"),
               "unbalanced_force_ratio": (r, "1")}
        if not converged and self.stalled:
            out["message"] = (f"not converged: stalled, the unbalanced-force ratio stayed near "
                              f"{self.best:.3g} for {self.params.stall_steps} steps, above "
                              f"unbalanced_ratio {self.params.unbalanced_ratio:g}; that is as far "
                              "as this strip relaxes (round-off of its bonds): give an "
                              "unbalanced_ratio above it", "")
        elif not converged:
            out["message"] = (f"not converged: the stage ended at an unbalanced-force ratio of "
                              f"{r:.3g}, above unbalanced_ratio {self.params.unbalanced_ratio:g}; "
                              "the displacements are not those of the strip at rest: give the "
                              "stage more steps (or raise local_damping)", "")
        return out

    def state(self) -> dict:
        return {"start": self.start, "best": self.best, "best_step": self.best_step,
                "stalled": self.stalled}

    def restore(self, d: dict) -> None:
        self.start = int(d["start"])
        self.best, self.best_step = float(d.get("best", "inf")), int(d.get("best_step", self.start))
        self.stalled = bool(d.get("stalled", False))


def result_shapes(params: Params) -> dict[str, int]:
    """Lengths of the array results: one position and displacement per measuring point."""
    return {"position": params.points, "displacement": params.points}


def check_scene(params: Params, scene) -> list[tuple[str, str]]:
    """The strip hangs from its near end, and has a free row for every measuring point."""
    strips = [b for kind, b in scene.boundaries if kind == "membrane_strip"]
    if not strips:
        return [("", "suspension needs a 'membrane_strip' boundary (clamp: near)")]
    strip = strips[0]
    if strip.clamp != "near":
        return [("", f"suspension hangs a strip clamped at one end (clamp: near); the "
                     f"membrane_strip has clamp: {strip.clamp}")]
    free = strip.rows() - strip.clamp_rows
    if params.points > free:
        return [("points", f"{params.points} measuring points on {free} free rows: at most one "
                           "per row")]
    return []


def attach(sim, params: Params, boundaries=()) -> Handle:
    return Handle(sim, params, boundaries)


class Suspension:
    """Plugin object registered as ``suspension`` (group ``dem_core.protocols``)."""

    name = "suspension"
    example = "dem_core.examples:suspension.yaml"  # the contract test's tiny scene
    check_scene = staticmethod(check_scene)
    result_shapes = staticmethod(result_shapes)
    Params = Params
    attach = staticmethod(attach)
    #: the results it writes to /results (name: units), checked by calibrations
    results_units = {"position": "m", "displacement": "m", "free_length": "m", "converged": "1",
                     "unbalanced_force_ratio": "1", "message": ""}
    #: the results among them that are arrays (a curve, or one value per wall)
    results_curves = frozenset(("position", "displacement"))
