"""Boundary plugin ``rigid_wall``: planes, finite plates (disks) and cylinders.

Roles.  A wall is velocity-driven (a constant velocity; 0: fixed), servo-controlled to a
target normal stress, or driven at a constant true strain rate against another wall; a
stage switches a wall between them (``stages[].walls``, see :class:`Role`) and keeps the
wall where it is; from Python: :meth:`ServoWall.set_velocity`, :meth:`ServoWall.set_servo`,
:meth:`ServoWall.set_strain_rate`, :meth:`ServoWall.fix`.  A stage removes a wall with
``remove_boundaries``.

Stress.  ``sigma = N / A`` [Pa], N the sum of the wall's contact normal forces
(``Simulation.wall_normal_force``), A its current loaded area (``area``):

* a number [m^2];
* ``box``: a plane or disk of a cuboid: the product of the current distances between the
  two pairs of opposite plane walls perpendicular to it;
* ``cylinder``: a plate inside the scene's cylinder wall: pi R^2, R the cylinder's
  current radius;
* ``plates`` (a cylinder): 2 pi R h, h the current distance between the two plates
  perpendicular to its axis;
* by default: a disk pi R^2 of its own radius; a cylinder 2 pi R times the axial extent
  of the particles touching it; a plane has none (its stress is NaN).

Servo: proportional-integral on the stress error e = sigma_target - sigma, with the gain
derived from the wall's contact stiffness as PFC's servo derives its own::

    v_n = clip(G_n e_n + b_n, -max_speed, max_speed),   G_n = relaxation A / (k_n dt)
    b_{n+1} = b_n + integral G_n e_n    (while |e_n| <= 5 % of the target, v is not
                                         clipped and k_n > 0; b = 0 beyond 5 %)

v along the wall's inward normal (a cylinder: -dR/dt), k_n the sum of the normal
stiffnesses of its contacts [N/m].  On a stiffness that the contacts' springs give
(sigma_{n+1} = sigma_n + k v_n dt / A), the error obeys e_{n+2} - (2 - a) e_{n+1} +
(1 - a + a b) e_n = 0 with a = ``relaxation``, b = ``integral``: stable for
0 < a (1 - b) < 2, b < 1, and free of oscillation for b <= a / 4 (real roots, the slow
one about 1 - b: the integral settles in about 1 / b steps).  From an error e_0 inside
the band the stress crosses its target once, by at most b / (a - 2 b) e_0 (0.1 % of the
target at the defaults a = 0.5, b = 0.01), and never oscillates; outside the band the
servo is proportional (no overshoot on a spring).  A specimen is softer than the springs
of the wall's contacts alone, which slows the response; its inertia makes a = 1 chatter
(measured: a 1,000-sphere box did not settle in 3e5 steps), so a = 0.5 is the default.
The integral term ``b`` is the velocity the wall needs to hold its stress while the
specimen moves (a side wall under shear dilates outwards): with it the steady error is
zero, where the proportional servo alone lags by that velocity over G.  The default b
suits targets that change in steps (a larger b overshoots by up to b / (a - 2 b) of the
step: half of it at b = a / 4); to hold a wall through a shear, b = a / 4 (critically
damped on a spring) tracks the specimen three times as closely.  Measured on the box
triaxial (``scenarios/triaxial_box.yaml``, 1,000 spheres, 15 % of shear at I = 2.3e-4,
seeds 3-5, every step): with a = 0.6, b = 0.15 the side stresses' deviation has a
standard deviation of 0.010-0.013 % and stays within 0.2 % in 99.99 % of the steps (the
rest: spikes a few steps long when a single sphere strikes a wall), its
autocorrelation falls to zero within 30 steps with a negative lobe no deeper than
-0.13 (no ringing); with the defaults (a = 0.5, b = 0.01) 0.038 % and 99.94 %.  With no contacts
the wall advances at ``max_speed`` and the integral is held.  Converged: ``|sigma - target| <= tolerance x
target`` (:attr:`ServoWall.converged`).

Time series (``wallN_*``, N the boundary's index in the scenario): ``position`` [m] (the
wall's point along its normal, the normal taken with its largest component positive; a
cylinder's ``radius``), ``velocity`` [m/s] (the same axis; a cylinder's dR/dt), ``force``
[N] (N above), ``stress`` [Pa] and ``area`` [m^2].
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from dem_core.contract import BoundaryHandleBase, SetupContext
from dem_core.kernels.walls import CYLINDER, DISK, PLANE
from dem_core.params import BoundaryRef, Group

Area = float | Literal["box", "cylinder", "plates"]
#: the servo integrates its error only within this fraction of the target (a large step,
#: a new target or the first approach would wind it up and overshoot)
INTEGRAL_BAND = 0.05


class Servo(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    target_stress: float = Field(..., gt=0, description="target normal stress [Pa] (compression)")
    relaxation: float = Field(0.5, gt=0, le=1, description="proportional gain factor a [-]")
    integral: float | None = Field(None, ge=0, lt=1, description="integral gain factor b [-] "
                                   "per step (0: proportional only; at most a/4; default the "
                                   "smaller of 0.01 and a/4)")
    max_speed: float = Field(..., gt=0, description="largest wall speed [m/s]")
    tolerance: float = Field(1e-3, gt=0, description="relative stress tolerance for convergence")
    area: Area | None = Field(None, description="loaded area: [m^2], box, cylinder or plates "
                                                "(overrides the wall's 'area')")

    @model_validator(mode="after")
    def _no_oscillation(self):
        if self.integral is None:
            self.integral = min(0.01, self.relaxation / 4)
        if self.integral > self.relaxation / 4 * (1 + 1e-12):
            raise ValueError(f"integral {self.integral:g} is above relaxation / 4 = "
                             f"{self.relaxation / 4:g}: the servo would oscillate; use at most that")
        if isinstance(self.area, float) and not self.area > 0:
            raise ValueError("area must be > 0 [m^2]")
        return self


class Params(BaseModel):
    """One rigid wall."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    shape: Literal["plane", "disk", "cylinder"]
    point: tuple[float, float, float] = Field(..., description="a point on the wall / its centre [m]")
    normal: tuple[float, float, float] = Field(
        ..., description="unit normal into the specimen (plane, disk) or axis (cylinder)")
    radius: float | None = Field(None, gt=0, description="disk or cylinder radius [m]")
    half_length: float | None = Field(None, gt=0, description="cylinder half length [m]")
    outside: bool = Field(False, description="cylinder only: a solid core with the "
                                             "particles outside it (e.g. inside a membrane)")
    group: Group = Field(0, description="material group of the wall (its name)")
    velocity: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="[m/s]")
    area: Area | None = Field(None, description="loaded area for its stress: [m^2], box, "
                                                "cylinder or plates (see the module)")
    servo: Servo | None = None

    @model_validator(mode="after")
    def _shape_fields(self):
        from dem_core.limits import COORDINATE_LIMIT, SPEED_LIMIT

        far = max(abs(x) for x in self.point)
        size = max(self.radius or 0.0, self.half_length or 0.0)
        if far > COORDINATE_LIMIT or size > COORDINATE_LIMIT:
            raise ValueError(f"the wall is {max(far, size):g} m from the origin or across, more "
                             f"than {COORDINATE_LIMIT:g} m: lengths are in metres (millimetres "
                             "divided by 1000?)")
        speed = math.sqrt(sum(v * v for v in self.velocity))
        if speed > SPEED_LIMIT or (self.servo is not None and self.servo.max_speed > SPEED_LIMIT):
            raise ValueError(f"a wall speed of {max(speed, self.servo.max_speed if self.servo else 0):g}"
                             f" m/s, more than {SPEED_LIMIT:g} m/s: velocities are in m/s")
        if self.shape in ("disk", "cylinder") and self.radius is None:
            raise ValueError(f"a {self.shape} wall needs 'radius' [m]")
        if self.shape == "plane" and self.radius is not None:
            raise ValueError("'radius' is for disks and cylinders: a plane is unbounded")
        if self.shape != "cylinder" and self.half_length is not None:
            raise ValueError(f"'half_length' is for cylinders, not a {self.shape}")
        for where, area in (("area", self.area),
                            ("servo.area", self.servo.area if self.servo else None)):
            msg = area_problem(self.shape, area, self.radius)
            if msg:
                raise ValueError(f"{where}: {msg}")
        if self.shape == "plane" and self.servo is not None and self.loaded_area() is None:
            raise ValueError("a servo-controlled plane needs its loaded area: 'area' [m^2] or "
                             "'area: box' (from the walls around it)")
        big = max(abs(x) for x in self.normal)
        if big == 0.0 or math.sqrt(sum((x / big) ** 2 for x in self.normal)) * big < 1e-9:
            raise ValueError(f"'normal' {list(self.normal)} must be a non-zero vector (a "
                             "direction; it is normalised)")
        if self.outside and self.shape != "cylinder":
            raise ValueError("'outside' is for cylinder walls (a solid core)")
        if self.outside and self.servo is not None:
            raise ValueError("a solid core (outside: true) cannot be servo-controlled; "
                             "servo the plates or the container cylinder instead")
        return self

    def loaded_area(self) -> Area | None:
        """The area spec in force: the servo's, else the wall's."""
        if self.servo is not None and self.servo.area is not None:
            return self.servo.area
        return self.area


def area_problem(shape: str, area, radius: float | None) -> str | None:
    """Why ``area`` does not suit a wall of ``shape`` (None when it does)."""
    if area is None:
        return None
    if isinstance(area, float | int):
        if shape == "cylinder":
            return ("a cylinder's loaded area follows from its radius and height: give 'plates' "
                    "or nothing")
        if shape == "disk" and area > math.pi * radius**2 * (1 + 1e-9):
            return (f"{area:g} m^2 is larger than the disk itself (pi R^2 = "
                    f"{math.pi * radius**2:.4g} m^2): give the loaded area (the specimen's "
                    "cross-section) in m^2")
        return None
    allowed = {"plane": ("box",), "disk": ("box", "cylinder"), "cylinder": ("plates",)}[shape]
    if area not in allowed:
        return f"'{area}' is not an area of a {shape}; allowed: a number [m^2] or " + \
            " or ".join(allowed)
    return None


class Role(BaseModel):
    """What a stage makes of a wall (``stages[].walls``, keyed by boundary index): exactly
    one of ``servo``, ``velocity``, ``strain_rate`` (with ``against``) or ``fixed``."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    servo: Servo | None = Field(None, description="hold a normal stress (see the module)")
    velocity: tuple[float, float, float] | None = Field(None, description="a constant velocity [m/s]")
    strain_rate: float | None = Field(
        None, description="true strain rate [1/s] between this wall and 'against' (> 0: they "
                          "approach); the wall moves along its normal at strain_rate x their "
                          "distance (drive both plates: give each half the rate)")
    against: BoundaryRef | None = Field(None, description="the opposite wall of strain_rate")
    fixed: bool = Field(False, description="true: hold the wall still")

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("servo", "velocity", "strain_rate") if getattr(self, k) is not None]
        given += ["fixed"] if self.fixed else []
        if len(given) != 1:
            raise ValueError("give exactly one of servo, velocity, strain_rate (with against) or "
                             f"fixed: true{'; got ' + ', '.join(given) if given else ''}")
        if (self.strain_rate is None) != (self.against is None):
            raise ValueError("strain_rate and against go together: the rate [1/s] and the "
                             "boundary index of the opposite wall")
        if self.strain_rate is not None:
            from dem_core.limits import SPEED_LIMIT

            if not 0 < abs(self.strain_rate) < SPEED_LIMIT:
                raise ValueError(f"strain_rate {self.strain_rate:g} 1/s must be non-zero and "
                                 f"below {SPEED_LIMIT:g} 1/s in size")
        return self


def _unsigned(axis) -> np.ndarray:
    """The axis with its largest component positive."""
    a = np.asarray(axis, dtype=float)
    return a if a[int(np.argmax(np.abs(a)))] >= 0 else -a


def _gap(point, axis, a: int, b: int) -> float:
    """(point[b] - point[a]) . axis[a] [m], in scalars (the servo hook runs every step)."""
    return ((point[b, 0] - point[a, 0]) * axis[a, 0] + (point[b, 1] - point[a, 1]) * axis[a, 1]
            + (point[b, 2] - point[a, 2]) * axis[a, 2])


class ServoWall(BoundaryHandleBase):
    """Handle returned by :func:`setup`: the wall index, its role, stress measure and servo
    state (a :class:`dem_core.contract.ServoBoundary`)."""

    def __init__(self, sim, index: int, params: Params, number: int):
        self.sim = sim
        self.index = index
        self.number = number  # the boundary's index in the scenario (its column names)
        self.params = params
        self.servo: Servo | None = None
        self.sigma = 0.0
        self.bias = 0.0  # the servo's integral term [m/s]
        self.rate: tuple[float, int] | None = None  # (strain rate [1/s], opposite wall)
        self._height = (0.0, -1)  # (contact height [m], neighbour build it was taken at)
        self._partners: tuple | None = None  # (key, wall indices) of the area spec

    # ------------------------------------------------------------------ roles
    def set_velocity(self, velocity) -> None:
        """Drive the wall at a constant velocity [m/s] (a cylinder: its axial part moves
        it, its radius stays)."""
        self._stop()
        self.sim.wall_velocity[self.index] = np.asarray(velocity, dtype=float).reshape(3)

    def fix(self) -> None:
        """Hold the wall where it is."""
        self.set_velocity((0.0, 0.0, 0.0))

    def set_servo(self, servo: Servo) -> None:
        """Hold a normal stress; the integral term starts from the wall's present speed
        along its normal, so that a wall that moves on keeps moving."""
        msg = area_problem(self.params.shape, servo.area, self.params.radius)
        if msg or (self.params.shape == "plane" and (servo.area or self.params.area) is None):
            raise ValueError(f"servo of wall {self.number}: {msg or 'a plane needs an area'}")
        w, sim = self.index, self.sim
        moving = -sim.wall_radius_rate[w] if self.params.shape == "cylinder" else \
            float(sim.wall_velocity[w] @ sim.wall_axis[w])
        self._stop()
        self.servo = servo
        self.bias = float(moving)
        self._partners = None
        self.sim.add_hook("post_integrate", self.update)

    def set_strain_rate(self, rate: float, against: int) -> None:
        """Move along the normal at ``rate`` [1/s] x the current distance to wall index
        ``against`` (a plane or disk facing this one)."""
        sim, w = self.sim, self.index
        if self.params.shape == "cylinder":
            raise ValueError(f"wall {self.number}: a cylinder has no strain-rate role")
        if against == w or abs(float(sim.wall_axis[w] @ sim.wall_axis[against]) + 1.0) > 1e-6:
            raise ValueError(f"wall {self.number}: strain_rate needs the opposite wall (normals "
                             "facing each other)")
        self._stop()
        self.rate = (float(rate), int(against))
        self.sim.add_hook("post_integrate", self.update)

    def set_role(self, sim, role: Role, boundaries) -> None:
        """Apply a stage's :class:`Role` (``boundaries``: every handle of the run)."""
        if role.servo is not None:
            self.set_servo(role.servo)
        elif role.velocity is not None:
            self.set_velocity(role.velocity)
        elif role.strain_rate is not None:
            other = boundaries[role.against]
            if getattr(other, "index", None) is None or other.removed:
                raise ValueError(f"wall {self.number}: boundary {role.against} is no wall now")
            self.set_strain_rate(role.strain_rate, int(other.index))
        else:
            self.fix()

    def _stop(self) -> None:
        self.sim.remove_hooks_of(self)
        self.servo, self.rate, self.bias = None, None, 0.0
        self.sim.wall_velocity[self.index] = 0.0
        self.sim.wall_radius_rate[self.index] = 0.0

    # ------------------------------------------------------------------ area
    def area(self) -> float:
        """The current loaded area [m^2] (NaN for a plane without one)."""
        sim, w, p = self.sim, self.index, self.params
        spec = self.servo.area if self.servo is not None and self.servo.area is not None else p.area
        if isinstance(spec, float | int):
            return float(spec)
        if spec is None:
            if p.shape == "disk":
                return math.pi * sim.wall_extent[w] ** 2
            if p.shape == "cylinder":
                h = 2.0 * p.half_length if p.half_length else self._contact_height()
                return 2.0 * math.pi * sim.wall_radius[w] * h
            return math.nan
        walls = self._find_partners(spec)
        pt, ax = sim.wall_point, sim.wall_axis
        if spec == "cylinder":
            return math.pi * float(sim.wall_radius[walls[0]]) ** 2
        if spec == "plates":
            a, b = walls
            return 2.0 * math.pi * float(sim.wall_radius[w]) * abs(_gap(pt, ax, w, b) - _gap(pt, ax, w, a))
        (a1, b1), (a2, b2), sin = walls  # box: two pairs of opposite walls, their angle
        return abs(_gap(pt, ax, a1, b1)) * abs(_gap(pt, ax, a2, b2)) / sin

    def _find_partners(self, spec: str):
        """The walls an area spec reads, found once per change of the wall set."""
        walls = self.sim.walls
        key = walls.revision
        if self._partners is not None and self._partners[0] == key:
            return self._partners[1]
        w, ax = self.index, walls.axis
        live = [j for j in range(walls.n) if j != w and walls.kind[j] >= 0]
        flat = [j for j in live if walls.kind[j] in (PLANE, DISK)]
        what = {"box": "two pairs of opposite plane walls perpendicular to it",
                "cylinder": "one cylinder wall", "plates": "two plates perpendicular to its axis"}
        found = None
        if spec == "cylinder":
            cyl = [j for j in live if walls.kind[j] == CYLINDER and walls.radius[j] > 0]
            found = cyl[:1] if len(cyl) == 1 else None
        elif spec == "plates":
            par = [j for j in flat if abs(abs(float(ax[j] @ ax[w])) - 1.0) < 1e-6]
            found = par if len(par) == 2 and float(ax[par[0]] @ ax[par[1]]) < 0 else None
        else:
            perp = [j for j in flat if walls.kind[j] == PLANE and abs(float(ax[j] @ ax[w])) < 1e-6]
            pairs = [(a, b) for i, a in enumerate(perp) for b in perp[i + 1:]
                     if float(ax[a] @ ax[b]) < -1 + 1e-6]
            if len(pairs) == 2:
                c = float(ax[pairs[0][0]] @ ax[pairs[1][0]])
                found = (*pairs, math.sqrt(max(0.0, 1.0 - c * c)))
        if found is None:
            raise ValueError(f"wall {self.number}: area '{spec}' needs {what[spec]}; the scene "
                             "has none such now: give the area in m^2")
        self._partners = (key, found)
        return found

    def _contact_height(self) -> float:
        """Axial extent of the particles near the cylinder [m], taken once per neighbour
        build (not every step)."""
        sim, w = self.sim, self.index
        if self._height[1] == sim.n_rebuilds:
            return self._height[0]
        walls, parts, _ = sim.wall_pairs()
        sel = parts[walls == w]
        if len(sel) == 0:
            h = 1.0
        else:
            z = sim.state.position[sel] @ sim.wall_axis[w]
            h = max(float(z.max() - z.min()), float(2 * sim.state.radius[sel].max()))
        self._height = (h, sim.n_rebuilds)
        return h

    # ------------------------------------------------------------------ measures
    def stress(self) -> float:
        """Normal stress on the wall [Pa] (compression positive)."""
        return float(self.sim.wall_normal_force[self.index]) / self.area()

    @property
    def converged(self) -> bool:
        s = self.servo
        return s is not None and abs(self.sigma - s.target_stress) <= s.tolerance * s.target_stress

    def series(self, sim) -> dict:
        """Time-series columns of the wall (see the module)."""
        w, n = self.index, f"wall{self.number}"
        force = float(sim.wall_normal_force[w])
        area = self.area()
        if self.params.shape == "cylinder":
            pos, vel, what = float(sim.wall_radius[w]), float(sim.wall_radius_rate[w]), "radius"
        else:
            axis = _unsigned(sim.wall_axis[w])
            pos, vel = float(sim.wall_point[w] @ axis), float(sim.wall_velocity[w] @ axis)
            what = "position"
        return {f"{n}_{what}": (pos, "m"), f"{n}_velocity": (vel, "m/s"),
                f"{n}_force": (force, "N"), f"{n}_stress": (force / area, "Pa"),
                f"{n}_area": (area, "m^2")}

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict:
        """What a checkpoint keeps: the role, the servo's state, the cached height."""
        return {"sigma": self.sigma, "height": list(self._height), "bias": self.bias,
                "servo": None if self.servo is None else self.servo.model_dump(),
                "rate": None if self.rate is None else list(self.rate)}

    def restore(self, d: dict) -> None:
        self.sim.remove_hooks_of(self)
        self.sigma = float(d["sigma"])
        self._height = (float(d["height"][0]), int(d["height"][1]))
        self.bias = float(d.get("bias", 0.0))
        self.servo = None if d.get("servo") is None else Servo(**d["servo"])
        self.rate = None if d.get("rate") is None else (float(d["rate"][0]), int(d["rate"][1]))
        if self.servo is not None or self.rate is not None:
            self.sim.add_hook("post_integrate", self.update)

    # ------------------------------------------------------------------ the hook
    def update(self, sim) -> None:
        """post_integrate hook: the wall's next velocity (servo or strain rate)."""
        w = self.index
        if self.rate is not None:
            rate, other = self.rate
            ax, v = sim.wall_axis, rate * _gap(sim.wall_point, sim.wall_axis, w, other)
            sim.wall_velocity[w, 0], sim.wall_velocity[w, 1], sim.wall_velocity[w, 2] = \
                v * ax[w, 0], v * ax[w, 1], v * ax[w, 2]
            return
        s = self.servo
        area = self.area()
        self.sigma = float(sim.wall_normal_force[w]) / area
        k = float(sim.wall_stiffness[w])
        f = sim.wall_force[w]
        if k == 0.0 and (f[0] != 0.0 or f[1] != 0.0 or f[2] != 0.0):  # no array per step
            raise ValueError(
                f"servo wall {w}: it carries {float(np.linalg.norm(sim.wall_force[w])):.4g} N but its "
                "contacts report no stiffness (a contact law whose wall kernel does not fill "
                "out.wall_stiffness): the servo has no gain; use a law that provides it "
                "(provides_wall_stiffness, dem_core.contract)")
        err = s.target_stress - self.sigma
        if k > 0.0:
            p = s.relaxation * area * err / (k * sim.dt)
            if abs(err) > INTEGRAL_BAND * s.target_stress:
                # far from the target: proportional only, and the integral starts afresh
                # (a bias kept from before would hold the wall short of its target)
                self.bias = 0.0
                v = max(-s.max_speed, min(s.max_speed, p))
            else:
                v = p + self.bias
                if -s.max_speed < v < s.max_speed:
                    self.bias += s.integral * p
                else:  # saturated: the integral is held (no wind-up)
                    v = max(-s.max_speed, min(s.max_speed, v))
        else:
            v = s.max_speed if err > 0 else 0.0
        if self.params.shape == "cylinder":
            sim.wall_radius_rate[w] = -v
        else:
            ax = sim.wall_axis
            sim.wall_velocity[w, 0], sim.wall_velocity[w, 1], sim.wall_velocity[w, 2] = \
                v * ax[w, 0], v * ax[w, 1], v * ax[w, 2]


def setup(sim, params: Params, context: SetupContext | None = None) -> ServoWall:
    """Add the wall to ``sim`` (and its servo hook); returns its :class:`ServoWall`."""
    p = params
    n = np.asarray(p.normal, dtype=float)
    if p.shape == "plane":
        w = sim.add_wall("plane", p.point, n, group=p.group, velocity=p.velocity)
    elif p.shape == "disk":
        w = sim.add_wall("disk", p.point, n, extent=p.radius, group=p.group, velocity=p.velocity)
    else:
        w = sim.add_wall("cylinder", p.point, n, radius=p.radius,
                         extent=p.half_length if p.half_length else math.inf,
                         group=p.group, velocity=p.velocity, outside=p.outside)
    handle = ServoWall(sim, w, p, len(context.boundaries) if context is not None else 0)
    if p.servo is not None:
        handle.servo = p.servo
        sim.add_hook("post_integrate", handle.update)
    return handle


def check_scene(params: Params, scene) -> list[tuple[str, str]]:
    """A servo wall needs the contact stiffness of the laws that touch it."""
    if params.servo is None:
        return []
    return [(key, msg) for key, msg in _stiffness_problems(params, scene)]


def _stiffness_problems(params: Params, scene) -> list[tuple[tuple, str]]:
    from dem_core import registry

    sc = scene.scenario
    group = sc.groups[params.group] if isinstance(params.group, int) else params.group
    out = []
    for k, c in enumerate(sc.contacts):
        touches = c.between == "all" or any(group in pair for pair in c.between)
        law = registry.load("contact_model", c.type)
        if touches and law.wall_kernel is not None and not getattr(law, "provides_wall_stiffness",
                                                                   False):
            out.append((("contacts", k, "type"),
                        f"contact law {c.type!r} does not report its wall-contact stiffness "
                        "(provides_wall_stiffness), which the servo wall in group "
                        f"{group!r} needs for its gain; use a law that provides it"))
    return out


def check_role(params: Params, role: Role, scene) -> list[tuple]:
    """Why a stage's ``role`` does not suit this wall, as (field of the role or a
    scenario key, message) (checked before any run)."""
    out = []
    if role.servo is not None:
        out += _stiffness_problems(params, scene)
        msg = area_problem(params.shape, role.servo.area, params.radius)
        if msg:
            out.append(("servo.area", msg))
        elif params.shape == "plane" and (role.servo.area or params.area) is None:
            out.append(("servo", "a servo-controlled plane needs its loaded area: 'servo.area' "
                                 "or the wall's 'area' ([m^2] or box)"))
        if params.outside:
            out.append(("servo", "a solid core (outside: true) cannot be servo-controlled"))
    if role.strain_rate is not None and params.shape == "cylinder":
        out.append(("strain_rate", "a cylinder has no strain-rate role (give its plates one)"))
    elif role.against is not None and role.against < len(scene.boundaries):
        kind, other = scene.boundaries[role.against]
        n1, n2 = np.asarray(params.normal, float), np.asarray(getattr(other, "normal", (0, 0, 0)), float)
        facing = kind == "rigid_wall" and other.shape != "cylinder" and \
            float(n1 @ n2) < -(1 - 1e-6) * float(np.linalg.norm(n1) * np.linalg.norm(n2))
        if not facing:
            out.append(("against", f"boundary {role.against} is not a plane or disk facing this "
                                   "wall (normals opposite): strain_rate needs the opposite wall"))
    return out


class RigidWall:
    """Plugin object registered as ``rigid_wall`` (group ``dem_core.boundaries``)."""

    name = "rigid_wall"
    example = "dem_core.examples:gravity_deposition.yaml"  # the contract test's tiny scene
    removable = True  # a stage may remove it (remove_boundaries)
    Params = Params
    Role = Role  # what stages[].walls may make of it
    setup = staticmethod(setup)
    check_scene = staticmethod(check_scene)
    check_role = staticmethod(check_role)
