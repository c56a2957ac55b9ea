"""Protocol ``tensile``: the paper's membrane tensile test (section 4.2) on a
``membrane_strip``: the far clamp is pulled in ``increments`` strain increments of
``strain_increment`` (each applied at a constant clamp speed over ``move_steps`` steps),
each relaxed until the unbalanced-force ratio is below ``unbalanced_ratio`` (e.g.
1e-10); after each, the clamp reaction over the strip's nominal cross-section (width x
the sheet's thickness: the strip's ``sheet_thickness``, or its particles' diameter) and
the strain over the gauge length (between the innermost clamped rows) give one point of
the stress-strain curve.  The criterion (``until_protocol``) holds once the
last increment is relaxed.

Results: ``youngs_modulus`` [Pa] (least-squares slope through the origin of the curve),
``strain`` [-] and ``stress`` [Pa] (the curve), ``gauge_length`` [m].
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    strain_increment: float = Field(5e-4, gt=0, le=0.05, description="[-] per increment")
    increments: int = Field(4, ge=1)
    move_steps: int = Field(2000, gt=0, description="steps over which an increment is applied")
    unbalanced_ratio: float = Field(1e-10, gt=0, description="relaxed below this ratio [-]")
    check_every: int = Field(100, gt=0)
    max_relax_steps: int = Field(400_000, gt=0, description="per increment, then it stops "
                                                            "with converged = 0")


class Handle:
    def __init__(self, sim, params: Params, boundaries):
        strips = [b for b in boundaries if hasattr(b, "set_pull_velocity")]
        if not strips:
            raise ValueError("tensile needs a 'membrane_strip' boundary")
        self.strip = strips[0]
        self.params = params
        self.check_every = params.check_every
        self.phase, self.done, self.phase_start = "move", 0, sim.step_count
        self.strain, self.stress = [], []
        self.failed = False
        self._start_move(sim)

    def _start_move(self, sim):
        p = self.params
        v = p.strain_increment * self.strip.gauge_length / (p.move_steps * sim.dt)
        self.strip.set_pull_velocity(v)
        self.phase, self.phase_start = "move", sim.step_count

    def criterion(self, sim) -> bool:
        p = self.params
        if self.phase == "move" and sim.step_count - self.phase_start >= p.move_steps:
            self.strip.set_pull_velocity(0.0)
            self.phase, self.phase_start = "relax", sim.step_count
        elif self.phase == "relax":
            relaxed = sim.unbalanced_force_ratio < p.unbalanced_ratio
            if relaxed or sim.step_count - self.phase_start > p.max_relax_steps:
                self.failed |= not relaxed
                s = self.strip
                area = s.params.width * (s.params.sheet_thickness or s.params.thickness)
                self.strain.append(s.elongation() / s.gauge_length)
                self.stress.append(s.reaction() / area)
                self.done += 1
                if self.done >= p.increments or self.failed:
                    return True
                self._start_move(sim)
        return False

    def results(self, sim) -> dict:
        e, s = np.asarray(self.strain), np.asarray(self.stress)
        modulus = float(e @ s / (e @ e)) if len(e) else float("nan")
        return {"youngs_modulus": (modulus, "Pa"), "strain": (e, "1"), "stress": (s, "Pa"),
                "gauge_length": (self.strip.gauge_length, "m"),
                "converged": (int(not self.failed and self.done >= self.params.increments), "1")}

    def state(self) -> dict:
        return {"phase": self.phase, "done": self.done, "phase_start": self.phase_start,
                "strain": list(map(float, self.strain)), "stress": list(map(float, self.stress)),
                "failed": self.failed}

    def restore(self, d: dict) -> None:
        self.phase, self.done, self.phase_start = d["phase"], int(d["done"]), int(d["phase_start"])
        self.strain, self.stress, self.failed = list(d["strain"]), list(d["stress"]), bool(d["failed"])


def result_shapes(params: Params) -> dict[str, int]:
    """Lengths of the array results: one strain and stress per increment."""
    return {"strain": params.increments, "stress": params.increments}


def check_scene(params: Params, scene) -> list[tuple[str, str]]:
    """The test pulls a membrane_strip clamped at both ends."""
    strips = [b for kind, b in scene.boundaries if kind == "membrane_strip"]
    if not strips:
        return [("", "tensile needs a 'membrane_strip' boundary (clamp: both)")]
    if strips[0].clamp != "both":
        return [("", f"tensile pulls a strip clamped at both ends; the membrane_strip has "
                     f"clamp: {strips[0].clamp}")]
    return []


def attach(sim, params: Params, boundaries=()) -> Handle:
    return Handle(sim, params, boundaries)


class Tensile:
    """Plugin object registered as ``tensile`` (group ``dem_core.protocols``)."""

    name = "tensile"
    example = "dem_core.examples:tensile.yaml"  # the contract test's tiny scene
    check_scene = staticmethod(check_scene)
    result_shapes = staticmethod(result_shapes)
    Params = Params
    attach = staticmethod(attach)
    #: the results it writes to /results (name: units), checked by calibrations
    results_units = {"youngs_modulus": "Pa", "strain": "1", "stress": "Pa", "gauge_length": "m",
                     "converged": "1"}
    #: the results among them that are arrays (a curve, or one value per wall)
    results_curves = frozenset(("strain", "stress"))
