"""Protocol ``triaxial_box``: a cuboid specimen between six rigid walls, its strains and
stresses from the walls, for an isotropic consolidation followed by a drained shear.

The walls are six ``rigid_wall`` planes (``x_low`` ... ``top``, boundary indices); their
roles come from the scenario (servo walls for the consolidation; for the shear, the end
walls at a constant true strain rate, ``stages[].walls``, the side walls kept servo-held).

Measures (ASTM D7181 as the paper's Eq. 20-23, on the box): height h = the distance
between ``bottom`` and ``top``, volume V = the product of the three wall distances,
axial strain ``eps_1 = (h_0 - h) / h_0`` (Eq. 20), volumetric strain
``eps_v = (V_0 - V) / V_0`` (Eq. 21), h_0 and V_0 taken when ``shear_stage`` starts
(before it, at the start of the run); ``sigma_1`` the mean normal force of the end walls
over the current cross-section V / h (Eq. 22's form), ``sigma_2``/``sigma_3`` those of
the y and x walls over their current faces, ``p = (sigma_1 + sigma_2 + sigma_3) / 3``,
``q = sigma_1 - (sigma_2 + sigma_3) / 2`` (Eq. 23 with the measured lateral stress), all
compression positive [Pa].

Criterion (for ``until_protocol``): before ``shear_stage``: every servo wall within its
tolerance and the unbalanced-force ratio below ``unbalanced_ratio``, for ``hold_checks``
consecutive checks; in it: ``eps_1 >= axial_strain``.

Time series: ``specimen_height`` [m], ``specimen_volume`` [m^3], ``axial_strain``,
``volumetric_strain`` [1], ``sigma_1``, ``sigma_2``, ``sigma_3``, ``p``, ``q`` [Pa],
``stress_ratio`` q/p [1], ``lateral_stress_error`` [1] (the larger relative deviation of
sigma_2 and sigma_3 from their walls' servo target; 0 when they are not servo-held).
Results: the consolidation's ``steps_to_consolidate``; the shear's ``inertia_number`` (Eq.
19, with the end walls' total strain rate, the mean diameter, the side walls' target and
the particles' density; above 1e-3 the run says so when the shear starts, naming the rate
that would bring it below); of the shear ``peak_stress_ratio``,
``axial_strain_at_peak``, ``final_axial_strain``, ``final_volumetric_strain``,
``max_lateral_stress_error`` and ``max_side_wall_stress_error`` (the largest deviation of
one side wall's own stress), sampled every ``check_every`` steps of the shear.
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, model_validator

from dem_core.params import BoundaryRef

NAME = "triaxial_box"
WALLS = ("x_low", "x_high", "y_low", "y_high", "bottom", "top")


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    x_low: BoundaryRef = Field(..., description="the wall at low x (boundary index)")
    x_high: BoundaryRef = Field(..., description="the wall at high x")
    y_low: BoundaryRef = Field(..., description="the wall at low y")
    y_high: BoundaryRef = Field(..., description="the wall at high y")
    bottom: BoundaryRef = Field(..., description="the lower end wall (axial direction z)")
    top: BoundaryRef = Field(..., description="the upper end wall")
    shear_stage: str = Field(..., min_length=1, description="name of the shearing stage")
    axial_strain: float = Field(0.15, gt=0, lt=1, description="the shear ends at this eps_1 [1]")
    check_every: int = Field(100, gt=0, description="steps between criterion checks")
    hold_checks: int = Field(3, gt=0, description="consecutive converged checks (consolidation)")
    unbalanced_ratio: float = Field(1e-3, gt=0, description="consolidated below this ratio [-]")

    @model_validator(mode="after")
    def _distinct(self):
        got = [getattr(self, w) for w in WALLS]
        if len(set(got)) != 6:
            raise ValueError(f"the six walls must be six different boundaries; got {got}")
        return self


class Handle:
    """What :func:`attach` returns (see ``dem_core.contract.HANDLE_MEMBERS``)."""

    def __init__(self, sim, params: Params, boundaries):
        self.params = params
        self.check_every = params.check_every
        self.walls = [boundaries[getattr(params, w)] for w in WALLS]
        for name, h in zip(WALLS, self.walls, strict=True):
            if getattr(h, "index", None) is None or not hasattr(h, "area"):
                raise ValueError(f"{NAME}: {name} (boundary {getattr(params, name)}) is not a "
                                 "rigid_wall")
        self.shearing = False
        self.held = 0
        self.start_step = sim.step_count
        self.consolidated_at = -1
        self.h0, self.v0 = self._geometry(sim)
        self.peak = (-math.inf, 0.0)  # (stress ratio, eps_1)
        self.max_error = self.max_wall_error = 0.0
        self.inertia, self.rate = math.nan, 0.0

    def _gap(self, sim, a, b) -> float:
        w1, w2 = a.index, b.index
        return abs(float((sim.wall_point[w2] - sim.wall_point[w1]) @ sim.wall_axis[w1]))

    def _geometry(self, sim) -> tuple[float, float]:
        xl, xh, yl, yh, bo, to = self.walls
        lx, ly, h = self._gap(sim, xl, xh), self._gap(sim, yl, yh), self._gap(sim, bo, to)
        return h, lx * ly * h

    def on_stage(self, sim, index: int, name: str) -> None:
        if name == self.params.shear_stage:
            self.shearing = True
            self.h0, self.v0 = self._geometry(sim)
            self.start_step = sim.step_count
            self.inertia = self.inertia_number(sim)
            if self.inertia > 1e-3:
                import sys

                print(f"{NAME}: the shear's inertia number is {self.inertia:.3g} (Eq. 19), above "
                      "1e-3: the test is not quasi-static; lower the end walls' strain_rate "
                      f"below {self.rate / self.inertia * 1e-3:.3g} 1/s in total", file=sys.stderr)

    def inertia_number(self, sim) -> float:
        """Eq. 19, I = rate d / sqrt(sigma_3 / rho): rate the end walls' total true strain
        rate [1/s], d the mean particle diameter [m], sigma_3 the side walls' target (or
        measured) stress [Pa], rho the particles' density [kg/m^3]."""
        st = sim.state
        self.rate = sum(w.rate[0] for w in self.walls[4:] if w.rate is not None)
        side = [w.servo.target_stress for w in self.walls[:4] if w.servo is not None]
        sigma = sum(side) / len(side) if side else max(self.measures(sim)["s3"], 1e-300)
        vol = 4.0 / 3.0 * math.pi * st.radius**3
        rho = float(st.body_mass.sum() / vol.sum())
        return abs(self.rate) * float(2.0 * st.radius.mean()) / math.sqrt(sigma / rho)

    def measures(self, sim) -> dict:
        xl, xh, yl, yh, bo, to = self.walls
        lx, ly, h = self._gap(sim, xl, xh), self._gap(sim, yl, yh), self._gap(sim, bo, to)
        v = lx * ly * h
        f = sim.wall_normal_force
        s1 = 0.5 * (float(f[bo.index]) + float(f[to.index])) / (lx * ly)
        s2 = 0.5 * (float(f[yl.index]) + float(f[yh.index])) / (lx * h)
        s3 = 0.5 * (float(f[xl.index]) + float(f[xh.index])) / (ly * h)
        p = (s1 + s2 + s3) / 3.0
        q = s1 - 0.5 * (s2 + s3)
        err = wall_err = 0.0
        for pair, s in (((yl, yh), s2), ((xl, xh), s3)):
            targets = [w.servo.target_stress for w in pair if w.servo is not None]
            if len(targets) == 2:
                t = 0.5 * (targets[0] + targets[1])
                err = max(err, abs(s - t) / t)
            for w in pair:
                if w.servo is not None:
                    t = w.servo.target_stress
                    wall_err = max(wall_err, abs(float(f[w.index]) / w.area() - t) / t)
        return dict(h=h, v=v, eps1=(self.h0 - h) / self.h0, epsv=(self.v0 - v) / self.v0,
                    s1=s1, s2=s2, s3=s3, p=p, q=q, ratio=q / p if p > 0 else math.nan, err=err,
                    wall_err=wall_err)

    def criterion(self, sim) -> bool:
        m = self.measures(sim)
        if self.shearing:
            return m["eps1"] >= self.params.axial_strain
        servos = [w for w in self.walls if w.servo is not None]
        ok = bool(servos) and all(w.converged for w in servos) and \
            sim.unbalanced_force_ratio < self.params.unbalanced_ratio
        self.held = self.held + 1 if ok else 0
        done = self.held >= self.params.hold_checks
        if done and self.consolidated_at < 0:
            self.consolidated_at = sim.step_count - self.start_step
        return done

    def sample(self, sim) -> None:
        """post_integrate hook: the shear's peak and stress errors, every check_every
        steps (whatever the records and the chunks a run is stepped in)."""
        if not self.shearing or sim.step_count % self.check_every:
            return
        m = self.measures(sim)
        if m["ratio"] > self.peak[0]:
            self.peak = (m["ratio"], m["eps1"])
        self.max_error = max(self.max_error, m["err"])
        self.max_wall_error = max(self.max_wall_error, m["wall_err"])

    def series(self, sim) -> dict:
        m = self.measures(sim)
        return {"specimen_height": (m["h"], "m"), "specimen_volume": (m["v"], "m^3"),
                "axial_strain": (m["eps1"], "1"), "volumetric_strain": (m["epsv"], "1"),
                "sigma_1": (m["s1"], "Pa"), "sigma_2": (m["s2"], "Pa"), "sigma_3": (m["s3"], "Pa"),
                "p": (m["p"], "Pa"), "q": (m["q"], "Pa"), "stress_ratio": (m["ratio"], "1"),
                "lateral_stress_error": (m["err"], "1")}

    def results(self, sim) -> dict:
        m = self.measures(sim)
        return {"steps_to_consolidate": (self.consolidated_at, "1"),
                "inertia_number": (self.inertia, "1"),
                "peak_stress_ratio": (self.peak[0] if self.shearing else math.nan, "1"),
                "axial_strain_at_peak": (self.peak[1] if self.shearing else math.nan, "1"),
                "final_axial_strain": (m["eps1"], "1"),
                "final_volumetric_strain": (m["epsv"], "1"),
                "max_lateral_stress_error": (self.max_error, "1"),
                "max_side_wall_stress_error": (self.max_wall_error, "1")}

    def state(self) -> dict:
        return {"shearing": self.shearing, "held": self.held, "start_step": self.start_step,
                "consolidated_at": self.consolidated_at, "h0": self.h0, "v0": self.v0,
                "peak": list(self.peak), "max_error": self.max_error,
                "max_wall_error": self.max_wall_error, "inertia": self.inertia, "rate": self.rate}

    def restore(self, d: dict) -> None:
        self.shearing, self.held = bool(d["shearing"]), int(d["held"])
        self.start_step, self.consolidated_at = int(d["start_step"]), int(d["consolidated_at"])
        self.h0, self.v0 = float(d["h0"]), float(d["v0"])
        self.peak, self.max_error = (float(d["peak"][0]), float(d["peak"][1])), float(d["max_error"])
        self.max_wall_error = float(d["max_wall_error"])
        self.inertia, self.rate = float(d["inertia"]), float(d["rate"])


def check_scene(params: Params, scene) -> list:
    """The six walls are rigid planes, and the shear stage exists."""
    sc = scene.scenario
    out = []
    names = [st.name for st in sc.stages]
    if params.shear_stage not in names:
        out.append(("shear_stage", f"no stage is named {params.shear_stage!r}; stages: "
                                   f"{', '.join(names)}"))
    for w in WALLS:
        k = getattr(params, w)
        if k < len(scene.boundaries):
            kind, p = scene.boundaries[k]
            if kind != "rigid_wall" or getattr(p, "shape", None) != "plane":
                out.append((w, f"boundary {k} is a {kind} ({getattr(p, 'shape', '')}), not a "
                               "rigid_wall plane"))
    return out


def attach(sim, params: Params, boundaries=()) -> Handle:
    h = Handle(sim, params, boundaries)
    sim.add_hook("post_integrate", h.sample)
    return h


class TriaxialBox:
    """Plugin object registered as ``triaxial_box`` (group ``dem_core.protocols``)."""

    name = NAME
    example = "dem_core.examples:triaxial_box.yaml"
    Params = Params
    attach = staticmethod(attach)
    check_scene = staticmethod(check_scene)
    results_units = {"steps_to_consolidate": "1", "inertia_number": "1", "peak_stress_ratio": "1",
                     "axial_strain_at_peak": "1", "final_axial_strain": "1",
                     "final_volumetric_strain": "1", "max_lateral_stress_error": "1",
                     "max_side_wall_stress_error": "1"}
    summary = ("peak_stress_ratio", "final_volumetric_strain")
