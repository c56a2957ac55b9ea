"""Protocol ``triaxial``: the paper's triaxial test of rock clasts (sections 3.4 and 5),
from the layered sample preparation in a rigid cylinder to the drained shear inside the
bonded-particle membrane (or a rigid servo-controlled cylinder).

Three stages, named in the parameters (``prepare``, ``consolidate``, ``shear``):

**Preparation** (section 3.4, steps 1-5), stage ``prepare_stage`` with ``until_protocol``.
The specimen (radius R, height H, in ``layers`` layers of h = H / layers) is built layer
by layer in the rigid cylinder ``cylinder`` standing on the base plate ``base``.  Each
layer's clasts (clump templates scaled to sizes drawn from the gradation) have a total
solid volume V_s = pi R^2 h / (1 + e), e the designed ``void_ratio``, the clasts' mesh
volumes being their solid volume.  They are placed without overlap above everything
already there (at the random placement's ~30 % solid fraction, so about 2 h tall) and
fall under the scenario's gravity with the clast-clast friction set to the compaction
friction mu_0.  Once they rest (unbalanced-force ratio below ``settle_ratio``) the
compaction plate ``compaction_plate`` comes down at ``plate_speed`` until it is at the
layer's design top, z_b + (k + 1) h: there the layer has its void ratio.  It is lifted
by h / 2 and, the layer at rest again, the rebound (the highest clast top of the layer
above its design top) is measured; the compaction is repeated while the rebound exceeds
``rebound_tolerance``.  A layer that still rebounds after ``max_compactions`` (or that the
plate cannot push to within ``rebound_tolerance`` of its design top with less than
``max_plate_stress``, or without pressing a pebble to more than half the scene's
``max_overlap_ratio``: the clasts do not pack that densely in that container) is deleted
and made again with a new seed, mu_0 multiplied by ``friction_factor``; after
``max_regenerations`` the run stops, saying which limit held the plate back and where
the layer's void ratio was.  Every attempt is counted in the results.  After the last
layer the compaction plate is taken out, the scenario's own friction
comes back, and the loading plate ``loading_plate`` is put on the specimen's top.

**Consolidation** (section 3.4, consolidation steps 1-3), stage ``consolidate_stage``
with ``until_protocol`` (the scenario's stage turns gravity off, as the paper does).
``boundary: membrane`` replaces the rigid cylinder by the ``membrane`` boundary (its
parameters ``membrane``; radius R, between the base and the loading plate, its end rings
fixed to them) loaded by sigma_c (Eq. 16-17); ``boundary: rigid`` keeps the cylinder and
servo-controls its radius to sigma_c (the classical, cheaper boundary).  The loading
plate is servo-controlled to sigma_c, the base is fixed.  The stage ends when the
unbalanced-force ratio is below ``unbalanced_ratio`` (1e-5 in the paper), the measured
confining pressure within ``pressure_tolerance`` (0.1 %) of sigma_c and the plate at its
target, for ``hold_checks`` checks (the ``consolidation`` protocol's criteria; the
membrane's applied pressure is corrected so that the *measured* one meets sigma_c).

**Shear** (section 5), stage ``shear_stage`` with ``until_protocol``: both plates move
towards each other at the same constant speed, together ``strain_rate`` x h_0 (the
paper's constant loading velocity, 0.05 h_0 per second), the membrane (or the cylinder
servo) keeping sigma_c, until ``axial_strain``.  The inertia number (Eq. 19) is computed
when the shear starts; above 1e-3 the run says so, naming the rate that brings it below.

Measures (ASTM D7181, Eq. 20-23), compression positive:
h the distance between the plates, V the specimen volume (membrane: Eq. 18 of the
deformed membrane's inner face; rigid: pi r^2 h), eps_1 = (h_0 - h)/h_0 (Eq. 20),
eps_v = (V_0 - V)/V_0 (Eq. 21), h_0 and V_0 when the shear starts.  In the laboratory
the load cell reads the piston force above the chamber pressure; in the DEM the loading
plate carries all of sigma_1, so the deviator load is the plate's normal force less the
confining pressure on the plate's area, f = F_top - sigma_c A_plate (A_plate = pi R^2:
the membrane's end rings are fixed to the plates; rigid: pi r^2 of the cylinder), and
q = h f / V (Eq. 22), p = sigma_c + q / 3 (Eq. 23), with sigma_c the target.  The void
ratio is e = V / V_s - 1 with V_s the clasts' solid volume.  The maximum dilatancy rate is
the largest -(delta eps_v) / (delta eps_1) over successive intervals of ``dilatancy_window``
of eps_1.

Time series: ``specimen_height`` [m], ``specimen_volume`` [m^3], ``axial_strain``,
``volumetric_strain``, ``stress_ratio`` [1], ``q``, ``p``, ``sigma_1`` (F_top / A_plate),
``confining_pressure`` (measured: the membrane's, or the cylinder's stress) [Pa],
``void_ratio`` [1], ``plate_force`` [N]; during preparation ``layer``,
``layer_attempt``, ``compactions`` [1].  Results: see :data:`RESULTS`.
"""

from __future__ import annotations

import math
import sys
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, model_validator

from dem_core.kernels import integrate as ki
from dem_core.params import BoundaryRef, Group
from dem_core.scenario.models import GradationSpec

NAME = "triaxial"
PREPARE, FALL, PRESS, LIFT, REBOUND, DONE = range(6)
#: a compaction stroke gives up when a pebble overlaps by more than this fraction of the
#: scene's max_overlap_ratio (the blow-up monitor's limit)
PLATE_OVERLAP = 0.5
#: a layer's clasts are placed at about this solid fraction (random placement, ~0.25-0.35)
PLACEMENT_FRACTION = 0.28
#: the densest void ratio a random assembly of rock clasts is taken to reach (solid
#: fraction 0.74, above the densest random packings of convex grains)
MIN_VOID_RATIO = 0.35


class Clasts(BaseModel):
    """The clasts of every layer."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    templates: list[str] = Field(..., min_length=1, description="clump template files "
                                 "(*.clump.h5, `demrun clump`), relative to the scenario")
    density: float = Field(..., gt=0, description="clast density [kg/m^3] (of the mesh volume)")
    gradation: Literal["arema_no3"] | GradationSpec | None = Field(
        None, description="sieve curve of the sizes (equivalent diameters), or arema_no3")
    max_size: float | None = Field(None, gt=0, description="arema_no3 scaled to this largest "
                                                           "size [m] (default 50 mm)")
    size: float | None = Field(None, gt=0, description="one equivalent diameter for every "
                                                       "clast [m] (instead of a gradation)")
    attempts: int = Field(2000, gt=0, description="placement tries per clast")

    @model_validator(mode="after")
    def _sizes(self):
        if (self.gradation is None) == (self.size is None):
            raise ValueError("give exactly one of 'gradation' and 'size'")
        return self


class Preparation(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    radius: float = Field(..., gt=0, le=5, description="specimen radius R = the cylinder's [m]")
    z_bottom: float = Field(0.0, description="height of the base plate [m]")
    height: float = Field(..., gt=0, le=10, description="specimen height H [m]")
    layers: int = Field(3, ge=1, le=50, description="layers, each H / layers high")
    void_ratio: float = Field(0.56, description="designed void ratio e of each layer [1]")
    compaction_friction: float = Field(0.1, ge=0, description="clast-clast friction mu_0 "
                                                              "while placing and compacting")
    friction_factor: float = Field(1.0, gt=0, le=1, description="mu_0 multiplied by this for "
                                                                "a layer made again")
    plate_speed: float = Field(0.2, gt=0, le=50, description="compaction plate speed [m/s]")
    rebound_tolerance: float = Field(0.01, gt=0, description="largest rebound of a compacted "
                                                             "layer [m] (1 cm in the paper)")
    max_compactions: int = Field(3, ge=1, description="compactions of a layer before it is "
                                                      "made again")
    max_regenerations: int = Field(3, ge=0, description="times a layer may be made again")
    max_plate_stress: float = Field(2e6, gt=0, description="the plate gives up a stroke "
                                                           "above this stress [Pa]")
    settle_ratio: float = Field(0.02, gt=0, description="clasts rest below this unbalanced-"
                                                        "force ratio [1]")
    seed: int = Field(0, ge=0, description="placement seed of the first layer")

    @model_validator(mode="after")
    def _reachable(self):
        if not self.void_ratio > MIN_VOID_RATIO:
            raise ValueError(f"void_ratio {self.void_ratio:g} is below {MIN_VOID_RATIO}: "
                             f"a solid fraction above {1 / (1 + MIN_VOID_RATIO):.2f}, which "
                             "no random assembly of clasts reaches; use a larger void ratio "
                             "(0.56 in the paper)")
        return self


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    _templates: list | None = PrivateAttr(None)  # loaded by particles()
    _lab: dict | None = PrivateAttr(None)  # this run's laboratory curve (particles())

    confining_pressure: float = Field(..., gt=0, description="sigma_c [Pa] (the swept key "
                                                             "of a series of pressures)")
    boundary: Literal["membrane", "rigid"] = Field(
        "membrane", description="membrane: the bonded-particle membrane; rigid: the cylinder, "
                                "servo-controlled to sigma_c")
    base: BoundaryRef = Field(..., description="the base plate (a rigid_wall plane or disk)")
    cylinder: BoundaryRef = Field(..., description="the container (a rigid_wall cylinder)")
    compaction_plate: BoundaryRef = Field(..., description="the compaction plate (a disk, "
                                                           "parked above the container)")
    loading_plate: BoundaryRef = Field(..., description="the loading plate (a disk, parked "
                                                        "above the container)")
    clasts: Clasts
    clast_group: Group = Field(0, description="material group of the clasts (its name)")
    preparation: Preparation
    membrane: dict = Field(default_factory=dict, description="parameters of the membrane "
                           "boundary (thickness, bond stiffnesses, ...); its geometry and "
                           "pressure come from the specimen, its group is membrane_group")
    membrane_group: Group = Field(0, description="material group of the membrane particles")
    membrane_end_group: Group | None = Field(None, description="material group of the "
                                             "membrane's end rings (the membrane's end_group: "
                                             "the plates' group makes them the plates' rims)")
    strain_rate: float = Field(0.05, gt=0, le=10, description="total axial strain rate of "
                                                              "the shear [1/s]")
    axial_strain: float = Field(0.15, gt=0, lt=0.5, description="the shear ends here [1]")
    dilatancy_window: float = Field(0.005, gt=0, lt=0.1, description="axial-strain interval of "
                                    "the dilatancy rate -d eps_v / d eps_1 (a shorter one "
                                    "reads the membrane volume's jitter) [1]")
    servo_speed: float = Field(0.05, gt=0, le=10, description="largest servo wall speed [m/s]")
    pressure_ramp: float = Field(0.05, ge=0, description="the membrane's pressure rises from 0 "
                                                         "to sigma_c over this time [s] (a "
                                                         "sudden load would strike the clasts)")
    prepare_stage: str = "prepare"
    consolidate_stage: str = "consolidate"
    shear_stage: str = "shear"
    check_every: int = Field(200, gt=0, description="steps between criterion checks")
    hold_checks: int = Field(3, gt=0, description="consecutive converged checks (consolidation)")
    unbalanced_ratio: float = Field(1e-5, gt=0, description="consolidated below this ratio")
    pressure_tolerance: float = Field(1e-3, gt=0, description="relative deviation of the "
                                                              "measured confining pressure")
    lab_curves: list[str] = Field(default_factory=list, description="laboratory curves (CSV: "
                                  "axial_strain, stress_ratio or q [Pa], volumetric_strain, "
                                  "confining_pressure [Pa]), relative to the scenario: the "
                                  "run at a curve's pressure is compared with it")

    @model_validator(mode="after")
    def _walls(self):
        refs = [self.base, self.cylinder, self.compaction_plate, self.loading_plate]
        if len(set(refs)) != 4:
            raise ValueError(f"base, cylinder, compaction_plate and loading_plate must be four "
                             f"different boundaries; got {refs}")
        if self.membrane_end_group is not None and self.membrane_end_group == self.clast_group:
            raise ValueError("membrane_end_group is the clasts' group: give the plates' group")
        stages = [self.prepare_stage, self.consolidate_stage, self.shear_stage]
        if len(set(stages)) != 3:
            raise ValueError(f"the three stage names must differ; got {stages}")
        for k in ("radius", "height", "z_bottom", "center", "confining_pressure", "bottom_plate",
                  "top_plate", "group", "end_group"):
            if k in self.membrane:
                by = {"group": "membrane_group", "end_group": "membrane_end_group"}.get(
                    k, "the specimen")
                raise ValueError(f"membrane.{k} comes from {by}; leave it out")
        return self

    def membrane_params(self, z_bottom: float, height: float):
        """The membrane boundary's parameters for a specimen from ``z_bottom`` [m]."""
        from dem_plugins.boundary.membrane import Params as MembraneParams

        return MembraneParams(**{**self.membrane, "radius": self.preparation.radius,
                                 "height": height, "z_bottom": z_bottom,
                                 "confining_pressure": self.confining_pressure,
                                 "group": self.membrane_group,
                                 "end_group": self.membrane_end_group, "bottom_plate": self.base,
                                 "top_plate": self.loading_plate})


#: the results (name: units)
RESULTS = {
    "layers_made": "1", "layer_attempts": "1", "compactions": "1", "regenerations": "1",
    "specimen_void_ratio": "1", "solid_volume": "m^3", "steps_to_prepare": "1",
    "steps_to_consolidate": "1", "consolidated_confining_pressure": "Pa",
    "consolidated_axial_stress": "Pa", "pre_shear_void_ratio": "1", "inertia_number": "1",
    "peak_stress_ratio": "1", "axial_strain_at_peak": "1", "peak_friction_angle": "deg",
    "max_dilatancy_rate": "1", "final_axial_strain": "1", "final_volumetric_strain": "1",
    "confining_pressure": "Pa", "max_confining_pressure_error": "1",
    "lab_axial_strain": "1", "lab_stress_ratio": "1", "lab_q": "Pa",
    "lab_volumetric_strain": "1", "at_lab_stress_ratio": "1", "at_lab_q": "Pa",
    "at_lab_volumetric_strain": "1", "lab_rms_stress_ratio": "1", "lab_rms_q": "Pa",
    "lab_rms_volumetric_strain": "1", "message": "",
}
#: the curve results: the laboratory curve of this run's pressure (``lab_*``, NaN where the
#: laboratory gives no such column) and the run's values at the laboratory's axial strains
#: (``at_lab_*``, NaN beyond the strain the run reached) -- calibration targets
CURVES = frozenset({"lab_axial_strain", "lab_stress_ratio", "lab_q", "lab_volumetric_strain",
                    "at_lab_stress_ratio", "at_lab_q", "at_lab_volumetric_strain"})
LAB_COLUMNS = ("stress_ratio", "q", "volumetric_strain")


def _templates(params: Params, base_dir):
    from dem_core.shapes.clump import load_template

    out = []
    for m, name in enumerate(params.clasts.templates):
        try:
            out.append(load_template(base_dir / name))
        except (OSError, ValueError) as exc:
            raise ValueError(f"clasts.templates.{m}: {exc}") from None
    return out


def _sizes(params: Params, solid_volume: float, seed: int, templates) -> tuple:
    """Sizes (largest first) and template choice of one layer's clasts."""
    from dem_core.shapes.gradation import Gradation, arema_no3, sample_sizes

    c = params.clasts
    rng = np.random.default_rng(seed)
    if c.gradation is not None:
        g = (arema_no3(c.max_size or 0.05) if c.gradation == "arema_no3"
             else Gradation(tuple(c.gradation.sizes), tuple(c.gradation.passing)))
        sizes = np.sort(sample_sizes(g, solid_volume, seed))[::-1]
    else:
        n = max(1, int(round(solid_volume / (math.pi * c.size**3 / 6.0))))
        sizes = np.full(n, c.size)
    choice = rng.integers(0, len(templates), len(sizes))
    # the volume of each template at that size is its mesh volume scaled: match V_s
    vol = np.array([templates[k].volume * (s / templates[k].equivalent_diameter) ** 3
                    for k, s in zip(choice, sizes, strict=True)])
    return sizes * (solid_volume / vol.sum()) ** (1.0 / 3.0), choice


def largest_size(params: Params) -> float:
    c = params.clasts
    if c.size is not None:
        return c.size
    if c.gradation == "arema_no3":
        return c.max_size or 0.05
    return float(c.gradation.sizes[-1])


def layer_bodies(params: Params, layer: int, attempt: int, z_low: float, templates, ceiling,
                 builder) -> tuple[float, int]:
    """The clasts of one layer placed above ``z_low`` (added to the
    :class:`dem_core.state.SceneBuilder` ``builder``); returns their solid volume [m^3]
    and the number of pebbles."""
    from dem_core.shapes.placement import add_placement, place_clumps

    p = params.preparation
    h = p.height / p.layers
    vs = math.pi * p.radius**2 * h / (1.0 + p.void_ratio)
    seed = p.seed + 7919 * layer + 104729 * attempt
    sizes, choice = _sizes(params, vs, seed, templates)
    tall = vs / (PLACEMENT_FRACTION * math.pi * p.radius**2)
    pl = None
    for grow in range(5):
        z_top = z_low + tall * 1.4**grow
        if z_top > ceiling:
            break
        pl = place_clumps(templates, sizes, dict(shape="cylinder", center=(0.0, 0.0),
                                                 radius=p.radius, z_min=z_low, z_max=z_top),
                          seed=seed, attempts=params.clasts.attempts, template_choice=choice)
        if pl.n_placed == len(sizes):
            break
    if pl is None or pl.n_placed < len(sizes):
        raise ValueError(f"layer {layer}: the {len(sizes)} clasts ({vs:.4g} m^3) found no room "
                         f"between z = {z_low:.4g} m and the plates parked at z = {ceiling:.4g} m: "
                         "park compaction_plate and loading_plate higher (at least "
                         f"{z_low + 2.5 * tall:.3g} m)")
    return vs, add_placement(builder, templates, pl, params.clasts.density, int(params.clast_group))


def smallest_size(params: Params) -> float:
    c = params.clasts
    if c.size is not None:
        return c.size
    if c.gradation == "arema_no3":
        from dem_core.shapes.gradation import arema_no3

        g = arema_no3(c.max_size or 0.05)
        return float(g.sizes[int(np.flatnonzero(np.asarray(g.passing) > 0)[0]) - 1])
    k = int(np.flatnonzero(np.asarray(c.gradation.passing) > 0)[0])
    return float(c.gradation.sizes[max(k - 1, 0)])


def _membrane_holds_the_clasts(params: Params) -> None:
    """The membrane's own check (boundary ``membrane``: no clast passes it), made on the
    smallest clast the gradation gives before anything runs, not at consolidation."""
    mp = params.membrane_params(params.preparation.z_bottom, params.preparation.height)
    d = smallest_size(params)
    r = min(float(t.radius.max()) / t.equivalent_diameter for t in params._templates) * d
    if r < 0.5 * mp.thickness:
        raise ValueError(
            f"membrane.thickness {mp.thickness:g} m: the membrane particles are coarser than "
            f"the largest pebble of the smallest clast ({d:.4g} m: pebble radius {r:.4g} m), "
            "which would slip between them; use a thinner membrane or larger clasts")


def lab_curve(params: Params, base_dir) -> dict | None:
    """The laboratory curve of this run's confining pressure among ``lab_curves`` (its
    ``confining_pressure`` column within 1 %; a single curve without that column stands
    for every pressure), or None; raises ValueError naming the file that cannot be used."""
    from dem_plugins.protocol.triaxial_report import read_lab_curve

    found = []
    for m, name in enumerate(params.lab_curves):
        try:
            c = read_lab_curve(base_dir / name)
        except (OSError, ValueError) as exc:
            raise ValueError(f"lab_curves.{m}: {exc}") from None
        x = c["axial_strain"]
        if np.any(np.diff(x) <= 0) or x[0] < 0 or x[-1] >= 1:
            raise ValueError(f"lab_curves.{m}: {name}: axial_strain must rise strictly, as a "
                             "fraction in [0, 1) (percent divided by 100?)")
        sc = c.get("confining_pressure")
        if sc is None:
            if len(params.lab_curves) > 1:
                raise ValueError(f"lab_curves.{m}: {name} has no confining_pressure column: "
                                 "with several curves each must say its pressure [Pa]")
            found.append(c)
        elif np.all(np.abs(sc / params.confining_pressure - 1.0) <= 0.01):
            found.append(c)
        elif not np.all(sc > 0):
            raise ValueError(f"lab_curves.{m}: {name}: confining_pressure must be positive [Pa]")
    if len(found) > 1:
        raise ValueError(f"lab_curves: {len(found)} curves are at sigma_c = "
                         f"{params.confining_pressure:g} Pa: give one per pressure")
    return found[0] if found else None


def particles(params: Params, builder, base_dir) -> int:
    """The first layer's clasts, added to the scene before it is built (the scenario
    builder calls this, with the scenario's folder); returns the number of pebbles."""
    params._templates = _templates(params, base_dir)  # the later layers' too
    params._lab = lab_curve(params, base_dir)
    if params.boundary == "membrane":
        _membrane_holds_the_clasts(params)
    return layer_bodies(params, 0, 0, params.preparation.z_bottom, params._templates, math.inf,
                        builder)[1]


class Handle:
    """What :func:`attach` returns (see ``dem_core.contract.HANDLE_MEMBERS``)."""

    def __init__(self, sim, params: Params, boundaries: list):
        self.sim = sim
        self.params = params
        self.check_every = params.check_every
        self.boundaries = boundaries
        if params._templates is None:
            raise ValueError(f"{NAME}: its particles() was not called: the scene must be built "
                             "from a scenario (dem_core.runner.run_scenario)")
        self.templates = params._templates
        for name in ("base", "cylinder", "compaction_plate", "loading_plate"):
            h = boundaries[getattr(params, name)]
            if getattr(h, "index", None) is None or not hasattr(h, "set_servo"):
                raise ValueError(f"{NAME}: {name} (boundary {getattr(params, name)}) is not a "
                                 "rigid_wall")
        self.phase = PREPARE
        self.layer = self.attempt = self.compactions = 0
        self.total_attempts, self.total_compactions, self.regenerations = 1, 0, 0
        self.layer_body0 = 0  # first body of the layer being made
        self.solid_volume = self.layer_solid = 0.0
        self.mu0 = params.preparation.compaction_friction
        self.mu_real: dict = {}  # (g1, g2) -> the scenario's friction
        self.parked = float(sim.wall_point[self._w("compaction_plate"), 2])
        self.stage = ""
        self.start_step = sim.step_count
        self.prepared_at = self.consolidated_at = -1
        self.held = 0
        self.membrane = None
        self.h0 = self.v0 = math.nan
        self.peak = (-math.inf, 0.0)
        self.max_dilatancy = -math.inf
        self.last = (math.nan, math.nan)  # (eps_1, eps_v) of the last sample
        self.inertia = math.nan
        self.pre_shear_e = math.nan
        self.consolidated = (math.nan, math.nan)
        self.max_pressure_error = 0.0
        self.plate_stroke = None  # (target z, direction) of the plate hook
        self.stroke_failed = self.press_failed = False
        self.stroke_stop = ""  # which limit stopped the last failed stroke, and where
        self.ramp_until = -math.inf  # the membrane's pressure ramp ends at this time [s]
        self.note = ""  # what the results' message says (a consolidation that did not converge)
        self.pending: list = []  # warnings for the shear's first check
        self.lab = params._lab
        n_lab = 0 if self.lab is None else len(self.lab["axial_strain"])
        #: the run's (q/p, q, eps_v) at the laboratory's axial strains, filled as it passes them
        self.at_lab = np.full((3, n_lab), math.nan)
        self.prev = (math.nan, math.nan, math.nan, math.nan)  # (eps_1, q/p, q, eps_v)

    # ------------------------------------------------------------------ helpers
    def _w(self, name: str) -> int:
        return int(self.boundaries[getattr(self.params, name)].index)

    def _h(self, name: str):
        return self.boundaries[getattr(self.params, name)]

    def _clast_bodies(self, sim) -> np.ndarray:
        """Bodies of the clasts (the clast group's)."""
        st = sim.state
        g = int(self.params.clast_group)
        first = st.group[st.body_start[:-1]] == g
        return np.flatnonzero(first)

    def _top(self, sim, body0: int = 0) -> float:
        """Highest clast top of the bodies from ``body0`` on [m]."""
        st = sim.state
        lo = int(st.body_start[body0])
        g = st.group[lo:] == int(self.params.clast_group)
        if not g.any():
            return -math.inf
        return float((st.position[lo:, 2][g] + st.radius[lo:][g]).max())

    def _set_friction(self, sim, mu: float | None) -> None:
        """Clast-clast friction: mu, or the scenario's own (None)."""
        g = int(self.params.clast_group)
        if not self.mu_real:
            self.mu_real[(g, g)] = float(sim.contact_params(g, g)[1].friction_coefficient)
        sim.set_contact_params(g, g, friction_coefficient=self.mu_real[(g, g)] if mu is None else mu)

    def _move_wall(self, sim, w: int, z: float) -> None:
        sim.wall_point[w, 2] = z
        sim.wall_velocity[w] = 0.0
        sim.needs_rebuild = True

    # ------------------------------------------------------------------ stages
    def on_stage(self, sim, index: int, name: str) -> None:
        p = self.params
        self.stage = name
        self.start_step = sim.step_count
        if name == p.prepare_stage:
            self.phase = FALL
            self.layer_body0 = 0
            self.layer_solid = math.pi * p.preparation.radius**2 * self._layer_h() / \
                (1 + p.preparation.void_ratio)
            self._set_friction(sim, self.mu0)
        elif name == p.consolidate_stage:
            self._consolidate(sim)
        elif name == p.shear_stage:
            self._shear(sim)

    def _layer_h(self) -> float:
        p = self.params.preparation
        return p.height / p.layers

    def _z_base(self, sim) -> float:
        return float(sim.wall_point[self._w("base"), 2])

    # ------------------------------------------------------------------ preparation
    def plate_hook(self, sim) -> None:
        """post_integrate hook: ends the compaction plate's stroke at its target height
        (or when it pushes harder than max_plate_stress); raises the membrane's pressure
        over ``pressure_ramp``."""
        if self.ramp_until > sim.time:
            t = 1.0 - (self.ramp_until - sim.time) / self.params.pressure_ramp
            self.membrane.applied_pressure = t * self.params.confining_pressure
        if self.plate_stroke is None:
            return
        w = self._w("compaction_plate")
        target, direction = self.plate_stroke
        z = sim.wall_point[w, 2]
        p = self.params.preparation
        area = math.pi * p.radius**2
        stress = sim.wall_normal_force[w] / area
        overlap = sim.summary[ki.S_MAX_OVERLAP]
        over = direction < 0 and (stress > p.max_plate_stress
                                  or overlap > PLATE_OVERLAP * sim.max_overlap_ratio)
        if (z - target) * direction >= 0.0 or over:
            if not over:
                sim.wall_point[w, 2] = target
            else:
                e = self._layer_void_ratio(sim, z)
                self.stroke_stop = (
                    f"the plate stopped {z - target:.3g} m above the layer's design top (void "
                    f"ratio {e:.3g} there) at {stress:.3g} Pa with a pebble pressed to "
                    f"{overlap:.2f} of its radius (limits: max_plate_stress "
                    f"{p.max_plate_stress:g} Pa, {PLATE_OVERLAP:g} x max_overlap_ratio)")
            sim.wall_velocity[w] = 0.0
            self.plate_stroke = None
            # held back within the rebound tolerance of the design top, the layer is as
            # good as one that rebounds there
            self.stroke_failed = bool(over and z - target > p.rebound_tolerance)

    def _layer_void_ratio(self, sim, z_top: float) -> float:
        """Void ratio of the layer being made if its top were at ``z_top`` [1]."""
        p = self.params.preparation
        z0 = self._z_base(sim) + self.layer * self._layer_h()
        return math.pi * p.radius**2 * (z_top - z0) / self.layer_solid - 1.0

    def _prepare_step(self, sim) -> bool:
        """The layer state machine, every check_every steps; True when the specimen is made."""
        p = self.params.preparation
        settled = sim.unbalanced_force_ratio < p.settle_ratio and \
            sim.step_count - self.start_step > 10 * self.check_every
        w = self._w("compaction_plate")
        z_design = self._z_base(sim) + (self.layer + 1) * self._layer_h()
        if self.phase == FALL and settled:
            self.phase = PRESS
            self._move_wall(sim, w, max(self._top(sim), z_design) + 0.05 * self._layer_h())
            sim.wall_velocity[w, 2] = -p.plate_speed
            self.plate_stroke = (z_design, -1.0)
            self.stroke_failed = False
            self.compactions += 1
            self.total_compactions += 1
        elif self.phase == PRESS and self.plate_stroke is None:
            self.phase = LIFT
            sim.wall_velocity[w, 2] = p.plate_speed
            self.plate_stroke = (z_design + 0.5 * self._layer_h(), 1.0)
            self.press_failed = self.stroke_failed
        elif self.phase == LIFT and self.plate_stroke is None:
            self.phase = REBOUND
            self.start_step = sim.step_count
        elif self.phase == REBOUND and settled:
            rebound = self._top(sim, self.layer_body0) - z_design
            if rebound <= p.rebound_tolerance and not self.press_failed:
                return self._next_layer(sim)
            if self.compactions < p.max_compactions:
                self.phase = FALL  # rests already: press again at the next check
                self.start_step = -10 * self.check_every - 1
                return False
            self._regenerate(sim, rebound)
        return False

    def _add_layer(self, sim, z_low: float) -> None:
        self._move_wall(sim, self._w("compaction_plate"), self.parked)
        ceiling = min(float(sim.wall_point[self._w(n), 2]) for n in ("compaction_plate",
                                                                     "loading_plate"))
        from dem_core.state import SceneBuilder

        b = SceneBuilder()
        vs, _ = layer_bodies(self.params, self.layer, self.attempt, z_low, self.templates,
                             ceiling - 0.01 * self._layer_h(), b)
        sim.add_state(b.build(), keep_bodies=self.layer_body0)
        self.layer_solid = vs
        self.phase, self.compactions = FALL, 0
        self.start_step = sim.step_count

    def _regenerate(self, sim, rebound: float) -> None:
        p = self.params.preparation
        if self.regenerations >= p.max_regenerations:
            if self.press_failed:
                raise ValueError(
                    f"{NAME}: layer {self.layer} could not be pressed to its void ratio "
                    f"{p.void_ratio:g}, made {self.regenerations + 1} times: {self.stroke_stop}; "
                    "these clasts do not pack so densely in this container (a coarse "
                    "template's pebbles leave more room than a fine one's): raise the "
                    "void_ratio, or widen the container against the clasts")
            raise ValueError(
                f"{NAME}: layer {self.layer} still rebounds {rebound:.4g} m (tolerance "
                f"{p.rebound_tolerance:g} m) after {p.max_compactions} compactions, made "
                f"{self.regenerations + 1} times: lower compaction_friction (or friction_factor), "
                "raise the void_ratio or max_compactions")
        self.regenerations += 1
        self.attempt += 1
        self.total_attempts += 1
        self.mu0 *= p.friction_factor
        self._set_friction(sim, self.mu0)
        print(f"{NAME}: layer {self.layer} rebounds {rebound:.4g} m after {self.compactions} "
              f"compactions: made again (attempt {self.attempt + 1}, mu_0 = {self.mu0:.3g})",
              file=sys.stderr)
        self._add_layer(sim, self._top_below(sim) if self.layer_body0 else self._z_base(sim))

    def _top_below(self, sim) -> float:
        """Highest clast top of the layers below the one being made."""
        st = sim.state
        hi = int(st.body_start[self.layer_body0])
        g = st.group[:hi] == int(self.params.clast_group)
        return float((st.position[:hi, 2][g] + st.radius[:hi][g]).max())

    def _next_layer(self, sim) -> bool:
        p = self.params.preparation
        self.solid_volume += self.layer_solid
        self.layer += 1
        if self.layer < p.layers:
            self.layer_body0 = sim.state.n_bodies
            self.attempt = 0
            self.total_attempts += 1
            self._add_layer(sim, self._top(sim))
            return False
        # the specimen is made: the plate goes, the real friction comes, the loading plate
        self._h("compaction_plate").remove(sim)
        self._set_friction(sim, None)
        self._move_wall(sim, self._w("loading_plate"), self._top(sim))
        self.phase = DONE
        self.prepared_at = sim.step_count
        return True

    # ------------------------------------------------------------------ consolidation
    def _consolidate(self, sim) -> None:
        from dem_core import registry
        from dem_core.contract import SetupContext
        from dem_plugins.boundary.rigid_wall import Servo

        p = self.params
        pr = p.preparation
        sc = p.confining_pressure
        if not self.solid_volume > 0:
            b = self._clast_bodies(sim)  # the real masses (mass scaling, dem_core.mass_scaling)
            self.solid_volume = float(np.sum(sim.state.body_mass[b] / sim.state.body_mass_scale[b])) \
                / p.clasts.density
        top, base = self._h("loading_plate"), self._h("base")
        zb, zt = self._z_base(sim), float(sim.wall_point[top.index, 2])
        base.fix()
        if p.boundary == "membrane":
            plugin = registry.load("boundary", "membrane")
            mp = p.membrane_params(zb, zt - zb)
            self._h("cylinder").remove(sim)
            there, mp = self._membrane_there(sim, mp)
            self.membrane = plugin.setup(sim, mp, SetupContext(there, tuple(self.boundaries)))
            self.boundaries.append(self.membrane)
            area = math.pi * pr.radius**2
            if p.pressure_ramp > 0:
                self.membrane.applied_pressure = 0.0
                self.ramp_until = sim.time + p.pressure_ramp
        else:
            cyl = self._h("cylinder")
            cyl.set_servo(Servo(target_stress=sc, max_speed=p.servo_speed, area="plates"))
            area = math.pi * float(sim.wall_radius[cyl.index]) ** 2
        top.set_servo(Servo(target_stress=sc, max_speed=p.servo_speed, area=area))

    def _membrane_there(self, sim, mp) -> tuple:
        """(the membrane's particles, its parameters) when the scene has them already (a
        restart: the checkpoint's particles came first; the lattice the one with as many
        particles), else (None, mp): the membrane adds them."""
        from dem_plugins.boundary.membrane import with_particle_count

        st = sim.state
        groups = [int(self.params.membrane_group)]
        if self.params.membrane_end_group is not None:
            groups.append(int(self.params.membrane_end_group))
        mine = np.flatnonzero(np.isin(st.group, groups))
        n = len(mine)
        if n and mine[0] == st.n_particles - n:
            return range(st.n_particles - n, st.n_particles), with_particle_count(mp, n)
        return None, mp

    def plate_area(self, sim) -> float:
        if self.membrane is not None:
            return math.pi * self.params.preparation.radius**2
        return math.pi * float(sim.wall_radius[self._w("cylinder")]) ** 2

    def measured_confining(self, sim) -> float:
        if self.membrane is not None:
            return self.membrane.measured_pressure()
        return self._h("cylinder").stress()

    def _consolidate_step(self, sim) -> bool:
        p = self.params
        sc = p.confining_pressure
        measured = self.measured_confining(sim)
        if self.membrane is not None and sim.unbalanced_force_ratio < 1e-2 and \
                sim.time >= self.ramp_until:
            self.membrane.applied_pressure += 0.5 * (sc - measured)
        top = self._h("loading_plate")
        ok = (sim.unbalanced_force_ratio < p.unbalanced_ratio
              and abs(measured - sc) <= p.pressure_tolerance * sc and top.converged
              and (self.membrane is not None or self._h("cylinder").converged))
        self.held = self.held + 1 if ok else 0
        if self.held >= p.hold_checks:
            self.consolidated_at = sim.step_count - self.start_step
            self.consolidated = (measured, top.stress())
            return True
        return False

    # ------------------------------------------------------------------ shear
    def _shear(self, sim) -> None:
        p = self.params
        top, base = self._h("loading_plate"), self._h("base")
        self.h0, self.v0 = self.height(sim), self.volume(sim)
        v = 0.5 * p.strain_rate * self.h0
        # the plates' normals point into the specimen: each moves along its own normal
        base.set_velocity(v * np.asarray(sim.wall_axis[base.index]))
        top.set_velocity(v * np.asarray(sim.wall_axis[top.index]))
        self.pre_shear_e = self.v0 / self.solid_volume - 1.0
        self.inertia = self.inertia_number(sim)
        self.pending = []  # said at the shear's first check (not when a restart replays this)
        if self.consolidated_at < 0:
            self.note = (f"the consolidation did not converge in its stage (measured confining "
                         f"pressure {self.measured_confining(sim):.6g} Pa, plate "
                         f"{self._h('loading_plate').stress():.6g} Pa, target {p.confining_pressure:g}"
                         f" Pa, unbalanced-force ratio {sim.unbalanced_force_ratio:.3g}, asked "
                         f"{p.unbalanced_ratio:g}): the shear started from it; give the "
                         "consolidation stage more time")
            self.pending.append(self.note)
        if self.inertia > 1e-3:
            self.pending.append(f"the shear's inertia number is {self.inertia:.3g} (Eq. 19), "
                                "above 1e-3: the test is not quasi-static; lower strain_rate "
                                f"below {p.strain_rate / self.inertia * 1e-3:.3g} 1/s")

    def inertia_number(self, sim) -> float:
        """Eq. 19: I = rate d_c / sqrt(sigma_c / rho_c), d_c the mean clast diameter
        (of equal volume) [m], rho_c the clast density; with mass scaling
        (:mod:`dem_core.mass_scaling`) the density the dynamics see, the clasts' scaled
        mass over their volume."""
        c, st = self.params.clasts, sim.state
        b = self._clast_bodies(sim)
        vol = st.body_mass[b] / st.body_mass_scale[b] / c.density
        d = float(np.mean(np.cbrt(6.0 * vol / math.pi)))
        rho = float(st.body_mass[b].sum() / vol.sum())
        return self.params.strain_rate * d / math.sqrt(self.params.confining_pressure / rho)

    def height(self, sim) -> float:
        return float(sim.wall_point[self._w("loading_plate"), 2]) - self._z_base(sim)

    def volume(self, sim) -> float:
        if self.membrane is not None:
            return self.membrane.volume()
        r = float(sim.wall_radius[self._w("cylinder")])
        return math.pi * r * r * self.height(sim)

    def measures(self, sim) -> dict:
        h, v = self.height(sim), self.volume(sim)
        sc = self.params.confining_pressure
        a = self.plate_area(sim)
        f_top = float(sim.wall_normal_force[self._w("loading_plate")])
        q = h * (f_top - sc * a) / v  # Eq. 22 with the deviator load
        p = sc + q / 3.0  # Eq. 23
        e1 = (self.h0 - h) / self.h0 if self.h0 == self.h0 else math.nan
        ev = (self.v0 - v) / self.v0 if self.v0 == self.v0 else math.nan
        e = v / self.solid_volume - 1.0 if self.solid_volume > 0 else math.nan
        return dict(h=h, v=v, q=q, p=p, ratio=q / p, s1=f_top / a, f=f_top, eps1=e1, epsv=ev, e=e)

    # ------------------------------------------------------------------ the core's calls
    def criterion(self, sim) -> bool:
        p = self.params
        if self.stage == p.prepare_stage:
            return self._prepare_step(sim)
        if self.stage == p.consolidate_stage:
            return self._consolidate_step(sim)
        if self.stage == p.shear_stage:
            for line in self.pending:
                print(f"{NAME}: {line}", file=sys.stderr)
            self.pending = []
            m = self.measures(sim)
            measured = self.measured_confining(sim)
            if self.membrane is not None:  # the membrane keeps sigma_c (its servo goes on)
                self.membrane.applied_pressure += 0.5 * (p.confining_pressure - measured)
            self.max_pressure_error = max(self.max_pressure_error,
                                          abs(measured / p.confining_pressure - 1.0))
            if m["ratio"] > self.peak[0]:
                self.peak = (m["ratio"], m["eps1"])
            self._sample_lab(m)
            e1, ev = self.last
            if e1 == e1 and m["eps1"] - e1 >= p.dilatancy_window:
                self.max_dilatancy = max(self.max_dilatancy, -(m["epsv"] - ev) / (m["eps1"] - e1))
                self.last = (m["eps1"], m["epsv"])
            elif e1 != e1:
                self.last = (m["eps1"], m["epsv"])
            return m["eps1"] >= p.axial_strain
        return False

    def _sample_lab(self, m: dict) -> None:
        """Linear interpolation of the run's curves at the laboratory strains passed since
        the last check (no history kept: a fixed array)."""
        now = (m["eps1"], m["ratio"], m["q"], m["epsv"])
        e0 = self.prev[0]
        if self.lab is not None and e0 == e0 and now[0] > e0:
            x = self.lab["axial_strain"]
            for k in np.flatnonzero((x > e0) & (x <= now[0])):
                t = (x[k] - e0) / (now[0] - e0)
                for j in range(3):
                    self.at_lab[j, k] = self.prev[j + 1] + t * (now[j + 1] - self.prev[j + 1])
        elif self.lab is not None and e0 != e0:  # the first sample: strains at or below it
            x = self.lab["axial_strain"]
            self.at_lab[:, x <= now[0]] = np.array(now[1:])[:, None]
        self.prev = now

    def _lab_results(self) -> dict:
        nan = np.full(0, math.nan)
        lab = self.lab or {}
        x = lab.get("axial_strain", nan)
        out = {"lab_axial_strain": (x, "1")}
        for j, name in enumerate(LAB_COLUMNS):
            units = "Pa" if name == "q" else "1"
            y = lab.get(name, np.full(len(x), math.nan))
            run = self.at_lab[j]
            ok = np.isfinite(y) & np.isfinite(run)
            rms = float(np.sqrt(np.mean((run[ok] - y[ok]) ** 2))) if ok.any() else math.nan
            out[f"lab_{name}"] = (y, units)
            out[f"at_lab_{name}"] = (run.copy(), units)
            out[f"lab_rms_{name}"] = (rms, units)
        return out

    def series(self, sim) -> dict:
        out = {"layer": (self.layer, "1"), "layer_attempt": (self.attempt, "1"),
               "compactions": (self.total_compactions, "1")}
        if self.stage in (self.params.consolidate_stage, self.params.shear_stage):
            m = self.measures(sim)
            out.update({"specimen_height": (m["h"], "m"), "specimen_volume": (m["v"], "m^3"),
                        "axial_strain": (m["eps1"], "1"), "volumetric_strain": (m["epsv"], "1"),
                        "q": (m["q"], "Pa"), "p": (m["p"], "Pa"), "stress_ratio": (m["ratio"], "1"),
                        "sigma_1": (m["s1"], "Pa"), "plate_force": (m["f"], "N"),
                        "confining_pressure": (self.measured_confining(sim), "Pa"),
                        "void_ratio": (m["e"], "1")})
        return out

    def results(self, sim) -> dict:
        shear = self.h0 == self.h0
        m = self.measures(sim) if self.stage != self.params.prepare_stage or \
            self.phase == DONE else {}
        M = self.peak[0] if shear else math.nan
        phi = math.degrees(math.asin(3 * M / (6 + M))) if M == M and 0 < M < 3 else math.nan
        return {
            "layers_made": (self.layer, "1"), "layer_attempts": (self.total_attempts, "1"),
            "compactions": (self.total_compactions, "1"),
            "regenerations": (self.regenerations, "1"),
            "specimen_void_ratio": (m.get("e", math.nan), "1"),
            "solid_volume": (self.solid_volume, "m^3"),
            "steps_to_prepare": (self.prepared_at, "1"),
            "steps_to_consolidate": (self.consolidated_at, "1"),
            "consolidated_confining_pressure": (self.consolidated[0], "Pa"),
            "consolidated_axial_stress": (self.consolidated[1], "Pa"),
            "pre_shear_void_ratio": (self.pre_shear_e, "1"),
            "inertia_number": (self.inertia, "1"),
            "peak_stress_ratio": (M, "1"),
            "axial_strain_at_peak": (self.peak[1] if shear else math.nan, "1"),
            "peak_friction_angle": (phi, "deg"),
            "max_dilatancy_rate": (self.max_dilatancy if shear else math.nan, "1"),
            "final_axial_strain": (m.get("eps1", math.nan), "1"),
            "final_volumetric_strain": (m.get("epsv", math.nan), "1"),
            "confining_pressure": (self.params.confining_pressure, "Pa"),
            "max_confining_pressure_error": (self.max_pressure_error, "1"),
            **self._lab_results(),
            **({"message": (self.note, "")} if self.note else {}),
        }

    STATE = ("phase", "layer", "attempt", "compactions", "total_attempts", "total_compactions",
             "regenerations", "layer_body0", "solid_volume", "layer_solid", "mu0", "stage",
             "start_step", "prepared_at", "consolidated_at", "held", "h0", "v0", "max_dilatancy",
             "inertia", "pre_shear_e", "max_pressure_error", "ramp_until")

    def state(self) -> dict:
        d = {k: getattr(self, k) for k in self.STATE}
        d.update(peak=list(self.peak), last=list(self.last), consolidated=list(self.consolidated),
                 at_lab=self.at_lab.tolist(), prev=list(self.prev), note=self.note,
                 plate_stroke=None if self.plate_stroke is None else list(self.plate_stroke),
                 mu_real=[[*k, v] for k, v in self.mu_real.items()],
                 stroke_failed=getattr(self, "stroke_failed", False),
                 press_failed=getattr(self, "press_failed", False),
                 stroke_stop=getattr(self, "stroke_stop", ""))
        return d

    def restore(self, d: dict) -> None:
        for k in self.STATE:
            setattr(self, k, type(getattr(self, k))(d[k]))
        self.peak, self.last = tuple(d["peak"]), tuple(d["last"])
        self.consolidated = tuple(d["consolidated"])
        self.pending = []  # a restart's replay of the shear's start said nothing
        # kept since 2026-12-22: a checkpoint from before has none (no laboratory curve)
        self.note = str(d.get("note", ""))
        if "at_lab" in d:
            self.at_lab = np.array(d["at_lab"], dtype=float).reshape(self.at_lab.shape)
            self.prev = tuple(d["prev"])
        self.plate_stroke = None if d["plate_stroke"] is None else tuple(d["plate_stroke"])
        self.mu_real = {(int(a), int(b)): float(v) for a, b, v in d["mu_real"]}
        self.stroke_failed, self.press_failed = bool(d["stroke_failed"]), bool(d["press_failed"])
        self.stroke_stop = str(d.get("stroke_stop", ""))
        if self.phase == DONE or self.stage != self.params.prepare_stage:
            plate = self._h("compaction_plate")
            if not plate.removed:  # taken out when the specimen was made: the restored
                # walls have it out already, and their neighbour lists are the checkpoint's
                rebuild = self.sim.needs_rebuild
                plate.remove(self.sim)
                self.sim.needs_rebuild = rebuild
        g = int(self.params.clast_group)
        preparing = self.stage == self.params.prepare_stage and self.phase != DONE
        mu = self.mu0 if preparing else self.mu_real.get((g, g))
        if mu is not None:
            self.sim.set_contact_params(g, g, friction_coefficient=mu)


def check_scene(params: Params, scene) -> list:
    """The walls are what the protocol drives, the stages exist, the layers fit."""
    sc = scene.scenario
    out = []
    names = [st.name for st in sc.stages]
    for key in ("prepare_stage", "consolidate_stage", "shear_stage"):
        if getattr(params, key) not in names:
            out.append((key, f"no stage is named {getattr(params, key)!r}; stages: "
                             f"{', '.join(names)}"))
    shapes = {"base": ("plane", "disk"), "cylinder": ("cylinder",),
              "compaction_plate": ("disk", "plane"), "loading_plate": ("disk", "plane")}
    pr = params.preparation
    for key, ok in shapes.items():
        k = getattr(params, key)
        if k >= len(scene.boundaries):
            continue
        kind, w = scene.boundaries[k]
        if kind != "rigid_wall" or w.shape not in ok:
            out.append((key, f"boundary {k} is a {kind} {getattr(w, 'shape', '')}, not a "
                             f"rigid_wall {' or '.join(ok)}"))
            continue
        if key == "cylinder" and abs(w.radius - pr.radius) > 1e-9 * pr.radius:
            out.append(("preparation.radius", f"{pr.radius:g} m, but the cylinder (boundary "
                                              f"{k}) has radius {w.radius:g} m: make them equal"))
        if key in ("compaction_plate", "loading_plate") and kind == "rigid_wall":
            base = scene.boundaries[params.base][1] if params.base < len(scene.boundaries) else None
            z0 = base.point[2] if base is not None else 0.0
            if w.point[2] < z0 + pr.height:
                out.append((key, f"parked at z = {w.point[2]:g} m, inside the specimen's "
                                 f"height (base at {z0:g} m + {pr.height:g} m): park it above, "
                                 "with room for a loose layer (about 2.5 layer heights)"))
    h = pr.height / pr.layers
    dmax = largest_size(params)
    if h < 1.5 * dmax:
        out.append(("preparation.layers", f"layers of {h:.4g} m are thinner than 1.5 x the "
                                          f"largest clast ({dmax:.4g} m): use fewer layers"))
    if dmax > pr.radius:
        out.append(("clasts", f"the largest clast ({dmax:.4g} m) is wider than the specimen's "
                              f"radius ({pr.radius:.4g} m): use smaller clasts or a wider specimen"))
    g = tuple(sc.gravity)
    for st in sc.stages:
        g = tuple(st.gravity) if st.gravity is not None else g
        if st.name in (params.consolidate_stage, params.shear_stage) and any(g):
            out.append(("consolidate_stage", f"stage {st.name!r} runs with gravity {list(g)}; "
                        "consolidation and shear run without it (the paper's section 5): give "
                        "the consolidation stage gravity: [0, 0, 0]"))
            break
    if params.boundary == "membrane":
        try:
            params.membrane_params(pr.z_bottom, pr.height)
        except ValueError as exc:
            out.append(("membrane", " ".join(str(exc).split())))
    if params.base < len(scene.boundaries):
        kind, w = scene.boundaries[params.base]
        if kind == "rigid_wall" and abs(w.point[2] - pr.z_bottom) > 1e-9:
            out.append(("preparation.z_bottom", f"{pr.z_bottom:g} m, but the base (boundary "
                                                f"{params.base}) is at z = {w.point[2]:g} m"))
    return out


def attach(sim, params: Params, boundaries=()) -> Handle:
    h = Handle(sim, params, boundaries)
    sim.add_hook("post_integrate", h.plate_hook)
    return h


class Triaxial:
    """Plugin object registered as ``triaxial`` (group ``dem_core.protocols``)."""

    name = NAME
    example = "dem_core.examples:triaxial.yaml"
    Params = Params
    attach = staticmethod(attach)
    particles = staticmethod(particles)
    check_scene = staticmethod(check_scene)
    adds_particles = True
    results_units = RESULTS
    results_curves = CURVES

    @staticmethod
    def sweep_report(out, key: str, runs: list) -> dict:
        """After a series (a sweep over the confining pressure): the Mohr-Coulomb envelope
        and the Fig. 23 plot, :mod:`dem_plugins.protocol.triaxial_report`."""
        import h5py

        from dem_plugins.protocol.triaxial_report import report

        series = []
        for _, path in runs:
            if path.exists():
                with h5py.File(path, "r") as f:
                    if "results/confining_pressure" in f:
                        series.append((float(f["results/confining_pressure"][()]), path))
        return report(out, series)
    summary = ("peak_stress_ratio", "peak_friction_angle", "final_volumetric_strain",
               "max_dilatancy_rate", "pre_shear_void_ratio")
