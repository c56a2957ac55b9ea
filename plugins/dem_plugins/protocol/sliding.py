"""Protocol ``sliding``: the paper's inclined-plane sliding test (section 4.3, Fig. 19),
run the way the paper calibrates with it.

Object A (every body of ``lower_group``: a wall, a fixed membrane sheet or a clast) is
fixed with its upper surface parallel to the slope; object B (``upper_group``) lies on it.
The slope is set to a measured slip angle ``slope_angle`` alpha: rather than turning the
geometry, gravity is turned by alpha about y (g (sin alpha, 0, -cos alpha): downslope is
+x), which is the same mechanics in the slope's frame.  At the trial friction
coefficient (``trial_friction``), B first settles on A with the slope level (for
``settle_time`` and until every particle of B is slower than ``rest_speed``), then the slope is raised to alpha at a steady rate over ``tilt_time`` (the
laboratory's slow tilting; it also spares B the shock of a sudden slope).  Then the A-B
friction coefficient is lowered level by level, each held for ``hold_time``, until B
slips, that is, until B's mean position has moved more than ``slip_distance`` downslope
within one level.  To spare the many fine levels between a far trial value and the
threshold, the levels start ``coarse_step`` apart; when B slips on a coarse level, the
whole scene goes back (an in-memory snapshot) to the start of the level before and the
descent goes on in steps five times finer, down to ``friction_step``.  The friction
coefficient of the fine level on which B slips is the result
(``/results/friction_coefficient``, as the paper records it; B held on the level before,
``friction_held``, one ``friction_step`` above: the threshold lies between the two, to
within what a level of ``hold_time`` can detect, half a step with ``hold_time: auto``).
As in the paper, 20 measured angles are 20 runs: give
them as the scenario's ``sweep`` over ``protocol.params.slope_angle``, and the summary
holds one friction coefficient per angle with its mean and spread.

``hold_time: auto`` holds each level long enough that a friction coefficient half a step
below the threshold moves B by ``slip_distance``: B then accelerates at
``g cos(alpha) (1 - local_damping) (tan(alpha) - mu)`` at least, so
``T = sqrt(4 d / (g cos(alpha) (1 - c) step))`` (shorter on coarse levels).  Time and
step count run on across a going-back (the time series stays monotonic); the snapshots
travel in checkpoints, so a continued run gives the same numbers.

``upper_rotation: fixed`` keeps B from turning (the verification block that cannot roll).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from dem_core.params import Group


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    slope_angle: float = Field(..., gt=0, lt=80, description="measured slip angle alpha [deg]")
    lower_group: Group = Field(..., description="group of object A (fixed)")
    upper_group: Group = Field(..., description="group of object B (free)")
    trial_friction: float | None = Field(None, gt=0, description="starting friction coefficient "
                                                                 "[-] (default tan(alpha) + "
                                                                 "trial_margin)")
    trial_margin: float = Field(0.1, gt=0, description="trial value above tan(alpha) [-]")
    friction_step: float = Field(0.01, gt=0, le=0.2, description="finest decrement, the "
                                                                  "resolution [-]")
    coarse_step: float = Field(0.05, gt=0, le=0.5, description="first decrement [-] (equal "
                                                                "to friction_step: no refining)")
    settle_time: float = Field(0.1, gt=0, description="B settles on the level slope at least "
                                                       "this long [s], and until it is at rest")
    rest_speed: float = Field(1e-3, gt=0, description="B is at rest below this speed [m/s]")
    tilt_time: float = Field(0.2, gt=0, description="the slope is raised to alpha over [s]")
    hold_time: float | str = Field("auto", description="per level [s], or 'auto' (module doc)")
    slip_distance: float = Field(1.0e-3, gt=0, description="downslope travel within one "
                                                           "level that counts as slip [m]")
    upper_rotation: str = Field("free", pattern="^(free|fixed)$")
    tilt_slip_distance: float = Field(5.0e-3, gt=0, description="travel while the slope is "
                                                                 "raised that counts as slip at "
                                                                 "the trial value [m]")
    check_every: int = Field(100, gt=0)

    @model_validator(mode="after")
    def _consistent(self):
        if self.lower_group == self.upper_group:
            raise ValueError("lower_group and upper_group must differ (object A and object B)")
        if self.coarse_step < self.friction_step:
            raise ValueError(f"coarse_step {self.coarse_step:g} must be at least friction_step "
                             f"{self.friction_step:g}")
        if self.hold_time != "auto":
            try:
                fixed = float(self.hold_time)
            except ValueError:
                raise ValueError(f"hold_time {self.hold_time!r} must be a time [s] or 'auto'") from None
            if not (fixed > 0 and math.isfinite(fixed)):
                raise ValueError(f"hold_time {self.hold_time!r} must be a finite time > 0 [s] or 'auto'")
        return self


def check_scene(params: Params, scene) -> list[tuple[str, str]]:
    """The test needs gravity, in the scenario or in a stage."""
    sc = scene.scenario
    if not any(sc.gravity) and not any(st.gravity and any(st.gravity) for st in sc.stages):
        return [("", "the sliding test needs gravity: give e.g. gravity: [0, 0, -9.81]")]
    return []


class Handle:
    def __init__(self, sim, params: Params, boundaries=()):
        from dem_core.state import DOF_ALL, DOF_ROTATION

        st = sim.state
        self.sim = sim
        self.params = p = params
        self.lower, self.upper = int(p.lower_group), int(p.upper_group)
        if self.lower == self.upper:
            raise ValueError("lower_group and upper_group must differ")
        self.upper_particles = np.flatnonzero(st.group == self.upper)
        if not len(self.upper_particles):
            raise ValueError(f"no particle is in upper_group {p.upper_group!r} (object B)")
        lower_particles = np.flatnonzero(st.group == self.lower)
        wall_group = getattr(sim, "wall_group", np.zeros(0, dtype=np.int32))
        if not len(lower_particles) and not np.any(wall_group == self.lower):
            raise ValueError(f"neither a particle nor a wall is in lower_group "
                             f"{p.lower_group!r} (object A)")
        if sim.contact_params(self.lower, self.upper) is None:
            raise ValueError("no contact model is set between lower_group and upper_group: "
                             "add a 'contacts' entry between them (its friction is lowered)")
        g = float(np.linalg.norm(sim.gravity))
        if not g > 0:
            raise ValueError("the sliding test needs gravity: give e.g. gravity: [0, 0, -9.81]")
        a = math.radians(p.slope_angle)
        self.g = g
        self._tilt(sim, 0.0)
        if len(lower_particles):
            st.set_fixed(np.unique(st.body[lower_particles]), dof=DOF_ALL, velocity=(0.0, 0.0, 0.0))
        if p.upper_rotation == "fixed":
            st.set_fixed(np.unique(st.body[self.upper_particles]), dof=DOF_ROTATION,
                         angular_velocity=(0.0, 0.0, 0.0))
        self.trial = p.trial_friction if p.trial_friction is not None else math.tan(a) + p.trial_margin
        if p.coarse_step < p.friction_step:
            raise ValueError("coarse_step must be at least friction_step")
        self._accel = g * math.cos(a) * (1.0 - sim.local_damping)
        if p.hold_time != "auto":
            try:
                fixed = float(p.hold_time)
            except ValueError:
                raise ValueError("hold_time must be a time [s] or 'auto'") from None
            if not fixed > 0:
                raise ValueError("hold_time must be > 0 [s]")
        self.hold_time = self._hold(p.friction_step)
        self.step = p.coarse_step
        self.snaps: list = []  # [(MemorySnapshot, friction before the level)], last two
        self.restores = 0
        self.check_every = p.check_every
        self.friction = self.trial
        sim.set_contact_params(self.lower, self.upper, friction_coefficient=self.friction)
        self.phase, self.level_start, self.levels = "settle", sim.time, 0
        self.reference = self._x(sim)
        self.slip_friction = float("nan")
        self.message = ""

    def _hold(self, step: float) -> float:
        if self.params.hold_time != "auto":
            return float(self.params.hold_time)
        return math.sqrt(4.0 * self.params.slip_distance / (self._accel * step))

    def _new_level(self, sim) -> None:
        """Snapshot the scene (B at rest at the friction in force), then lower it a step."""
        from dem_core.io.checkpoint import MemorySnapshot

        self.snaps.append((MemorySnapshot(sim), self.friction))
        if len(self.snaps) > 2:
            self.snaps.pop(0)[0].close()
        self._set(sim, self.friction - self.step)
        self.levels += 1
        self.level_start, self.reference = sim.time, self._x(sim)

    def _go_back(self, sim) -> None:
        """B slipped on a coarse level: back to the start of the level before it (B at
        rest, above the threshold), five times finer from there."""
        snap, mu = self.snaps[0]
        t, n = sim.time, sim.step_count
        snap.restore(sim)
        sim.time, sim.step_count = t, n
        for s_, _ in self.snaps:
            s_.close()
        self.snaps = []
        self.friction = mu
        self.step = max(self.params.friction_step, self.step / 5.0)
        self.restores += 1
        self._new_level(sim)

    def _tilt(self, sim, angle: float) -> None:
        """The slope at ``angle`` [rad]: gravity turned about y."""
        sim.gravity[:] = (self.g * math.sin(angle), 0.0, -self.g * math.cos(angle))

    def _x(self, sim) -> float:
        return float(sim.state.position[self.upper_particles, 0].mean())

    def _set(self, sim, mu: float) -> None:
        self.friction = mu
        sim.set_contact_params(self.lower, self.upper, friction_coefficient=mu)

    def criterion(self, sim) -> bool:
        p = self.params
        a = math.radians(p.slope_angle)
        if self.phase == "settle":
            t = sim.time - self.level_start
            if t >= p.settle_time:
                v = sim.state.velocity[self.upper_particles]
                if float(np.sqrt((v * v).sum(axis=1).max())) < p.rest_speed:
                    self.phase, self.level_start, self.reference = "tilt", sim.time, self._x(sim)
                elif t > max(2.0, 10.0 * p.settle_time):
                    self.message = (f"B did not come to rest on A within {t:.3g} s on the level "
                                    "slope: check that it lies on A")
                    self.phase = "failed"
                    return True
            return False
        moved = self._x(sim) - self.reference
        if self.phase == "tilt":
            if moved > p.tilt_slip_distance:
                self.message = (f"B slipped at the trial friction {self.trial:.4g} while the slope "
                                "was raised: raise trial_friction (or B tipped over)")
                self.phase = "failed"
                return True
            f = min(1.0, (sim.time - self.level_start) / p.tilt_time)
            self._tilt(sim, f * a)
            if f >= 1.0:
                self.phase, self.level_start = "seat", sim.time
            return False
        if self.phase == "seat":  # B may rock to a new seat on a rough A: wait for rest
            if moved > p.tilt_slip_distance:
                self.message = (f"B slipped at the trial friction {self.trial:.4g} on the raised "
                                "slope: raise trial_friction (or B tipped over)")
                self.phase = "failed"
                return True
            v = sim.state.velocity[self.upper_particles]
            if float(np.sqrt((v * v).sum(axis=1).max())) < p.rest_speed:
                self.phase = "lower"
                self._new_level(sim)
            elif sim.time - self.level_start > max(2.0, 10.0 * p.settle_time):
                self.message = (f"B did not come to rest on the raised slope at the trial "
                                f"friction {self.trial:.4g}: raise trial_friction")
                self.phase = "failed"
                return True
            return False
        if moved > p.slip_distance:
            if self.step > p.friction_step * (1 + 1e-9):
                self._go_back(sim)
                return False
            self.slip_friction = self.friction
            self.phase = "slipped"
            return True
        if sim.time - self.level_start >= self._hold(self.step):
            if self.friction - self.step <= 0.0:
                self.message = "B did not slip down to zero friction (interlocked or tipped over?)"
                self.phase = "failed"
                return True
            self._new_level(sim)
        return False

    def results(self, sim) -> dict:
        a = self.params.slope_angle
        held = self.slip_friction + self.step if self.phase == "slipped" else float("nan")
        return {"friction_coefficient": (self.slip_friction, "1"),
                "friction_held": (held, "1"),
                "slope_angle": (a, "deg"), "tan_slope_angle": (math.tan(math.radians(a)), "1"),
                "trial_friction": (self.trial, "1"), "friction_step": (self.params.friction_step, "1"),
                "hold_time": (self.hold_time, "s"), "levels": (self.levels, "1"),
                "restores": (self.restores, "1"),
                "slipped": (int(self.phase == "slipped"), "1")} | (
                    {"message": (self.message, "")} if self.message else {})

    def series(self, sim) -> dict:
        return {"friction_coefficient": (self.friction, "1"),
                "upper_displacement_x": (self._x(sim), "m")}

    def state(self) -> dict:
        import base64

        snaps = [(base64.b64encode(sn.image()).decode(), mu) for sn, mu in self.snaps]
        return {"phase": self.phase, "level_start": self.level_start, "levels": self.levels,
                "reference": self.reference, "friction": self.friction, "step": self.step,
                "restores": self.restores, "snapshots": snaps,
                "slip_friction": self.slip_friction, "message": self.message}

    def restore(self, d: dict) -> None:
        import base64

        from dem_core.io.checkpoint import MemorySnapshot

        self.phase, self.level_start, self.levels = d["phase"], float(d["level_start"]), int(d["levels"])
        self.reference, self.friction = float(d["reference"]), float(d["friction"])
        self.step, self.restores = float(d["step"]), int(d["restores"])
        self.snaps = [(MemorySnapshot.from_image(base64.b64decode(img)), mu)
                      for img, mu in d["snapshots"]]
        self.slip_friction, self.message = float(d["slip_friction"]), d["message"]
        self._set(self.sim, self.friction)  # the level in force when the checkpoint was taken
        if self.phase == "tilt":
            f = min(1.0, (self.sim.time - self.level_start) / self.params.tilt_time)
            self._tilt(self.sim, f * math.radians(self.params.slope_angle))
        elif self.phase != "settle":
            self._tilt(self.sim, math.radians(self.params.slope_angle))


def attach(sim, params: Params, boundaries=()) -> Handle:
    return Handle(sim, params, boundaries)


class Sliding:
    """Plugin object registered as ``sliding`` (group ``dem_core.protocols``)."""

    name = "sliding"
    example = "dem_core.examples:sliding.yaml"  # the contract test's tiny scene
    check_scene = staticmethod(check_scene)
    #: results a sweep summarises with mean and spread
    summary = ("friction_coefficient",)
    Params = Params
    attach = staticmethod(attach)
    #: the results it writes to /results (name: units), checked by calibrations
    results_units = {"friction_coefficient": "1", "friction_held": "1", "slope_angle": "deg",
                     "tan_slope_angle": "1", "trial_friction": "1", "friction_step": "1",
                     "hold_time": "s", "levels": "1", "restores": "1", "slipped": "1", "message": ""}
    #: the results among them that are arrays (a curve, or one value per wall)
    results_curves = frozenset(())
