"""Protocol ``consolidation``: isotropic consolidation in the membrane with the paper's
stopping criteria (section 3.4, consolidation step 3): the unbalanced-force ratio below
``unbalanced_ratio`` (1e-5 in the paper) and the measured confining pressure within
``pressure_tolerance`` (0.1 %) of the membrane's target, with every servo wall (the loading
plate) at its target too, all holding for ``hold_checks`` consecutive checks.

The measured confining pressure is the specimen's forces on the membrane particles
projected on the membrane's outward normals over the current inner area
(:meth:`dem_plugins.boundary.membrane.Membrane.measured_pressure`); it needs the contact
models' ``pair_forces`` kernels and is evaluated only at the checks.

Time series: ``measured_confining_pressure`` [Pa] and ``axial_stress`` [Pa] (the servo
walls'), one row per record.  Results: the same at the end, the target pressure,
``converged`` and ``steps_to_converge``, the specimen volume [m^3].
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from dem_core.contract import PressureBoundary, ServoBoundary, live
from dem_plugins.protocol.common import servo_walls_kept


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    check_every: int = Field(500, gt=0, description="steps between criterion checks")
    hold_checks: int = Field(2, gt=0, description="consecutive converged checks required")
    unbalanced_ratio: float = Field(1e-5, gt=0, description="stop below this ratio [-]")
    pressure_tolerance: float = Field(1e-3, gt=0, description="relative deviation of the "
                                                              "measured confining pressure")
    pressure_servo: bool = Field(True, description="correct the applied pressure at each "
                                                   "check so the measured one meets the target")
    pressure_gain: float = Field(0.5, gt=0, le=1, description="fraction of the pressure "
                                                             "error corrected per check")


NAME = "consolidation"


class Handle:
    def __init__(self, sim, params: Params, boundaries):
        self.params = params
        self.check_every = params.check_every
        self.boundaries = boundaries
        if not live(boundaries, PressureBoundary):
            raise ValueError("consolidation needs a 'membrane' boundary")
        self.had_servos = bool(self.servos)
        self.held = 0
        self.start_step = sim.step_count
        self.converged_at = -1
        self.last_pressure = float("nan")

    @property
    def membrane(self):
        return live(self.boundaries, PressureBoundary)[0]

    @property
    def servos(self):
        return [w for w in live(self.boundaries, ServoBoundary) if w.servo is not None]

    def criterion(self, sim) -> bool:
        if self.had_servos and not self.servos:
            raise ValueError(f"{NAME}: a stage removed every servo wall, so nothing reaches "
                             "the target stress: keep a servo wall while the protocol's "
                             "criterion ends the stage")
        mem = self.membrane
        target = mem.target_pressure
        self.last_pressure = mem.measured_pressure()
        err = target - self.last_pressure
        if self.params.pressure_servo and sim.unbalanced_force_ratio < 1e-2:
            # the membrane servo (paper section 3.3): only once the specimen carries the
            # membrane, else the reading is the dynamics, not the pressure
            mem.applied_pressure += self.params.pressure_gain * err
        ok = (sim.unbalanced_force_ratio < self.params.unbalanced_ratio
              and abs(self.last_pressure - target) <= self.params.pressure_tolerance * abs(target)
              and all(w.converged for w in self.servos))
        self.held = self.held + 1 if ok else 0
        done = self.held >= self.params.hold_checks
        if done and self.converged_at < 0:
            self.converged_at = sim.step_count - self.start_step
        return done

    def series(self, sim) -> dict:
        return {"measured_confining_pressure": (self.last_pressure, "Pa"),
                "axial_stress": (np.array([w.sigma for w in self.servos]), "Pa")}

    def results(self, sim) -> dict:
        mem = self.membrane
        return {
            "applied_pressure": (mem.applied_pressure, "Pa"),
            "measured_confining_pressure": (mem.measured_pressure(), "Pa"),
            "target_confining_pressure": (mem.target_pressure, "Pa"),
            "axial_stress": (np.array([w.sigma for w in self.servos]), "Pa"),
            "specimen_volume": (mem.volume(), "m^3"),
            "converged": (int(self.converged_at >= 0), "1"),
            "steps_to_converge": (self.converged_at, "1"),
            "unbalanced_force_ratio": (sim.unbalanced_force_ratio, "1"),
        }

    def state(self) -> dict:
        return {"held": self.held, "start_step": self.start_step,
                "converged_at": self.converged_at, "last_pressure": self.last_pressure}

    def restore(self, d: dict) -> None:
        self.held, self.start_step = int(d["held"]), int(d["start_step"])
        self.converged_at, self.last_pressure = int(d["converged_at"]), float(d["last_pressure"])


def check_scene(params: Params, scene) -> list:
    """A stage that ends with this protocol's criterion keeps a servo wall to control."""
    return servo_walls_kept(scene, NAME)


def attach(sim, params: Params, boundaries=()) -> Handle:
    return Handle(sim, params, boundaries)


class Consolidation:
    """Plugin object registered as ``consolidation`` (group ``dem_core.protocols``)."""

    name = "consolidation"
    example = "dem_core.examples:membrane_consolidation.yaml"  # the contract test's tiny scene
    check_scene = staticmethod(check_scene)
    Params = Params
    attach = staticmethod(attach)
    #: the results it writes to /results (name: units), checked by calibrations
    results_units = {"applied_pressure": "Pa", "measured_confining_pressure": "Pa",
                     "target_confining_pressure": "Pa", "axial_stress": "Pa", "specimen_volume": "m^3",
                     "converged": "1", "steps_to_converge": "1", "unbalanced_force_ratio": "1"}
    #: the results among them that are arrays (a curve, or one value per wall)
    results_curves = frozenset(("axial_stress",))
