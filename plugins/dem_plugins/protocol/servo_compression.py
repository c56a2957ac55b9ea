"""Protocol ``servo_compression``: bring a packing to a target stress with servo walls.

The criterion (ends a stage that says ``until_protocol: true``): every servo wall's
stress is within its tolerance of the target *and* the unbalanced-force ratio is below
``unbalanced_ratio``, both holding for ``hold_checks`` consecutive checks made every
``check_every`` steps.

Time series: ``servo_stress`` [Pa], one column per servo wall.
Results (``/results``): ``stress`` and ``target_stress`` [Pa] per servo wall,
``converged`` (1 or 0), ``steps_to_converge`` (steps from attachment to the first step at
which the criterion held, -1 if never) and ``unbalanced_force_ratio`` [-].
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from dem_core.contract import ServoBoundary, live
from dem_plugins.protocol.common import servo_walls_kept


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    check_every: int = Field(100, gt=0, description="steps between criterion checks")
    hold_checks: int = Field(3, gt=0, description="consecutive converged checks required")
    unbalanced_ratio: float = Field(1e-3, gt=0, description="stop below this ratio [-]")
    max_steps: int = Field(200_000, gt=0, description="limit of :func:`run` (programmatic use)")


NAME = "servo_compression"


class Handle:
    """What :func:`attach` returns (see ``dem_core.contract.HANDLE_MEMBERS``)."""

    def __init__(self, sim, params: Params, boundaries):
        self.params = params
        self.check_every = params.check_every
        self.boundaries = boundaries  # live: boundaries added by later stages count too
        if not self.servos:
            raise ValueError("servo_compression needs at least one rigid_wall with a 'servo' "
                             "block in 'boundaries'")
        self.had_servos = bool(self.servos)
        self.held = 0
        self.start_step = sim.step_count
        self.converged_at = -1

    @property
    def servos(self) -> list:
        return [w for w in live(self.boundaries, ServoBoundary) if w.servo is not None]

    def criterion(self, sim) -> bool:
        if self.had_servos and not self.servos:
            raise ValueError(f"{NAME}: a stage removed every servo wall, so nothing reaches "
                             "the target stress: keep a servo wall while the protocol's "
                             "criterion ends the stage")
        ok = (all(w.converged for w in self.servos)
              and sim.unbalanced_force_ratio < self.params.unbalanced_ratio)
        self.held = self.held + 1 if ok else 0
        done = self.held >= self.params.hold_checks
        if done and self.converged_at < 0:
            self.converged_at = sim.step_count - self.start_step
        return done

    def series(self, sim) -> dict:
        return {"servo_stress": (np.array([w.sigma for w in self.servos]), "Pa")}

    def results(self, sim) -> dict:
        return {
            "stress": (np.array([w.sigma for w in self.servos]), "Pa"),
            "target_stress": (np.array([w.servo.target_stress for w in self.servos]), "Pa"),
            "converged": (int(self.converged_at >= 0), "1"),
            "steps_to_converge": (self.converged_at, "1"),
            "unbalanced_force_ratio": (sim.unbalanced_force_ratio, "1"),
        }

    def state(self) -> dict:
        return {"held": self.held, "start_step": self.start_step,
                "converged_at": self.converged_at}

    def restore(self, d: dict) -> None:
        self.held, self.start_step, self.converged_at = (
            int(d["held"]), int(d["start_step"]), int(d["converged_at"]))


def check_scene(params: Params, scene) -> list:
    """A stage that ends with this protocol's criterion keeps a servo wall to control."""
    return servo_walls_kept(scene, NAME)


def attach(sim, params: Params, boundaries=()) -> Handle:
    """``boundaries``: the handles returned by boundary set-up (servo walls among them)."""
    return Handle(sim, params, boundaries)


def run(sim, params: Params, walls=()) -> dict:
    """Programmatic use: step until the criterion holds or ``max_steps`` pass; returns the
    results as plain values."""
    h = attach(sim, params, walls)
    steps = 0
    while steps < params.max_steps:
        sim.step(params.check_every)
        steps += params.check_every
        if h.criterion(sim):
            break
    out = {k: v for k, (v, _) in h.results(sim).items()}
    out["steps"] = steps
    out["converged"] = bool(out["converged"])
    return out


class ServoCompression:
    """Plugin object registered as ``servo_compression`` (group ``dem_core.protocols``)."""

    name = "servo_compression"
    example = "dem_core.examples:servo_compression.yaml"  # the contract test's tiny scene
    check_scene = staticmethod(check_scene)
    Params = Params
    attach = staticmethod(attach)
    #: the results it writes to /results (name: units), checked by calibrations
    results_units = {"stress": "Pa", "target_stress": "Pa", "converged": "1",
                     "steps_to_converge": "1", "unbalanced_force_ratio": "1"}
    #: the results among them that are arrays (a curve, or one value per wall)
    results_curves = frozenset(("stress", "target_stress"))
    run = staticmethod(run)
