"""Boundary ``membrane``: the bonded-particle rubber membrane of the triaxial test (paper
sections 3.2-3.3, Fig. 9-11).

A cylinder of equal particles (diameter = the membrane thickness t) on an equilateral
triangular lattice (:mod:`.membrane_lattice`), centre spacing ``spacing_factor`` x t
(0.72 in the paper), each bonded to its six neighbours by ``parallel_bond`` (Eq. 12-15).
Centres sit at R + t/2, so the inner face is at the specimen radius R.  The end rings are
tangent to the plates (centres t/2 from them) and fixed to them: with ``bottom_plate`` /
``top_plate`` (indices of rigid walls in the scenario's boundaries) they move with the
plates, otherwise they stay where they are.  Particle density from the rubber's,
conserving mass per area: rho_p = rho_rubber 3 sqrt(3) s^2 / (pi t^2).

The confining pressure is applied every step (``post_force`` hook) as nodal forces from
the current, deformed triangles (Eq. 16-17): -sigma_c A n / 3 on each node of a triangle of
area A and outward normal n, i.e. pointing into the specimen.  The specimen volume (Eq.
18, closed by the plates and corrected to the inner face) and the lateral area are
recorded as time series (``specimen_volume`` [m^3], ``membrane_area`` [m^2]), with the
measured confining pressure (``membrane_pressure`` [Pa]: the forces of the other
particles on the membrane projected on the inward normals over the inner area).

Contacts between non-neighbouring membrane particles, and with the specimen, use the
scenario's contact models for the membrane group (the paper's linear model with E_m,
kr_m, mu_m); bonded neighbours overlap and carry the bond only.  The end rings' particles
may have a group of their own (``end_group``): fixed to the plates, they are the plates'
rims, as the membrane's ends are clamped on the cap and the pedestal in the laboratory.
With the plates' group a clast that reaches under a ring meets it with the clast-plate
law; with the membrane's soft law the plate would load that clast through the ring, and
the clast would sink into it.

Refused before any run: a lattice that opens holes once stretched by
``expected_stretch`` (a hole opens at a triangle's centre when s (1 + e) > sqrt(3)/2 t),
and membrane particles coarser than the smallest body of the specimen (a sphere's radius,
a clump's largest pebble, below t/2: it would slip between them wherever the lattice
stretches locally beyond the expected stretch; a clump's smaller pebbles only poke in).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from dem_core.contract import BoundaryHandleBase, SetupContext
from dem_core.params import BoundaryRef, Group
from dem_plugins.boundary import membrane_lattice as ml


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    radius: float = Field(..., gt=0, description="specimen (inner face) radius R [m]")
    height: float = Field(..., gt=0, description="specimen height between the plates [m]")
    z_bottom: float = Field(0.0, description="height of the bottom plate [m]")
    center: tuple[float, float] = Field((0.0, 0.0), description="axis (x, y) [m]")
    thickness: float = Field(0.0025, gt=0, description="membrane thickness = particle "
                                                       "diameter t [m] (2.5 mm in the paper)")
    spacing_factor: float = Field(0.72, gt=0, description="centre spacing / t [-]")
    rubber_density: float = Field(941.0, gt=0, description="rubber density [kg/m^3]")
    normal_stiffness: float = Field(3.4e8, gt=0, description="bond k_n bar [Pa/m] (Table 1)")
    shear_stiffness: float = Field(2.4e8, ge=0, description="bond k_t bar [Pa/m] (Table 1)")
    sheet_thickness: float | None = Field(
        None, gt=0, description="the rubber sheet's thickness [m] when the particles are "
        "coarser (a cheaper membrane): the bond stiffnesses, given for particles of this "
        "diameter, scaled by (sheet_thickness/thickness)^2 and the particles' density so "
        "that the sheet's tension per strain (E_2D) and mass per area stay its own")
    confining_pressure: float = Field(0.0, description="sigma_c [Pa], positive inwards "
                                                       "(negative: an internal pressure)")
    group: Group = Field(0, description="material group of the membrane particles (its name)")
    end_group: Group | None = Field(None, description="material group of the end rings' "
                                    "particles (default: group); the plates' group makes the "
                                    "specimen meet the rings with its plate contact law")
    bottom_plate: BoundaryRef | None = Field(None, description="boundaries index of the wall "
                                                               "the bottom ring is fixed to")
    top_plate: BoundaryRef | None = Field(None, description="boundaries index of the wall the "
                                                            "top ring is fixed to")
    expected_stretch: float = Field(0.1, ge=0, description="largest lattice stretch the run "
                                                           "is expected to reach [-]")

    @model_validator(mode="after")
    def _no_holes(self):
        s = self.spacing_factor * (1.0 + self.expected_stretch)
        if s > math.sqrt(3.0) / 2.0:
            raise ValueError(
                f"spacing_factor x (1 + expected_stretch) = {s:.3f} > sqrt(3)/2 = 0.866: "
                "holes open at the triangle centres once the membrane stretches; use a "
                f"spacing_factor below {0.866 / (1 + self.expected_stretch):.3f}")
        if self.thickness > 0.2 * self.radius:
            raise ValueError("thickness above a fifth of the radius: the membrane is not thin")
        if self.top_plate is not None and self.top_plate == self.bottom_plate:
            raise ValueError(f"top_plate and bottom_plate are both boundaries.{self.top_plate}: "
                             "the two rings need a plate each")
        for name in ("radius", "height", "thickness"):
            if getattr(self, name) > 5.0:
                raise ValueError(f"{name} = {getattr(self, name):g} m is more than 5 m: lengths "
                                 "are in metres (millimetres divided by 1000?)")
        from dem_core.limits import check_particle_count

        s = self.spacing_factor * self.thickness
        n = (2.0 * math.pi * self.radius / s) * (self.height / (s * math.sqrt(3.0) / 2.0))
        check_particle_count(n, "the membrane lattice")
        return self


class Membrane(BoundaryHandleBase):
    """Handle of a membrane in a scene: its particle range, lattice and measures (a
    :class:`dem_core.contract.PressureBoundary`)."""

    def __init__(self, sim, params: Params, first: int, lat: ml.MembraneLattice,
                 plates: tuple[int, int]):
        self.sim = sim
        self.params = params
        self.first = first
        self.lattice = lat
        self.n = lat.n_particles
        self.sl = slice(first, first + lat.n_particles)
        self.triangles = np.ascontiguousarray(lat.triangles)
        self.plates = plates  # wall indices (-1: none)
        self._z0 = (float(lat.position[:, 2].min() - lat.particle_radius),
                    float(lat.position[:, 2].max() + lat.particle_radius))
        #: the pressure applied to the triangles [Pa]: the target, unless a protocol's
        #: membrane servo corrects it so that the *measured* pressure meets the target
        #: (the membrane's own hoop stiffness carries part of the applied load)
        self.applied_pressure = float(params.confining_pressure)
        self._split = None  # race-free split of the triangles (threads > 1)
        self.work = 0.0  # of the pressure on the particles since the energy account opened [J]

    @property
    def target_pressure(self) -> float:
        """The confining pressure asked for [Pa]."""
        return float(self.params.confining_pressure)

    def surface_triangles(self) -> np.ndarray:
        """The membrane's triangles (t, 3) as indices of the scene's particles."""
        return self.triangles.astype(np.int64) + self.first

    def state(self) -> dict:
        return {"applied_pressure": self.applied_pressure, "work": self.work}

    def restore(self, d: dict) -> None:
        self.applied_pressure = float(d["applied_pressure"])
        self.work = float(d.get("work", 0.0))

    # ---------------------------------------------------------------- per step
    def apply_pressure(self, sim) -> None:
        """post_force hook: the nodal forces of Eq. 16-17 into force_buf[0]."""
        if self.applied_pressure == 0.0:
            return
        pos, out = sim.state.position[self.sl], sim.force_buf[0][self.sl]
        if sim.track_energy:  # the pressure's work at the nodes' half-step velocities
            self.work += sim.dt * ml.pressure_power(pos, sim.state.velocity[self.sl], self.triangles,
                                                    self.applied_pressure)
        if sim.threads == 1:
            ml.pressure_forces(pos, self.triangles, self.applied_pressure, out)
            return
        if self._split is None or self._split[0].shape[0] != sim.threads + 1:
            self._split = ml.thread_split(self.triangles, self.n, sim.threads)
        ml.pressure_forces_threads(pos, self.triangles, *self._split, self.applied_pressure, out)

    # ---------------------------------------------------------------- measures
    def plate_heights(self) -> tuple[float, float]:
        """Current heights of the plates [m] (the end rings move with them)."""
        zb, zt = self._z0
        sim = self.sim
        if self.plates[0] >= 0:
            zb = float(sim.wall_point[self.plates[0], 2])
        if self.plates[1] >= 0:
            zt = float(sim.wall_point[self.plates[1], 2])
        return zb, zt

    def measures(self) -> ml.SurfaceMeasures:
        zb, zt = self.plate_heights()
        return ml.surface_measures(self.sim.state.position[self.sl], self.lattice, zb, zt)

    def volume(self, m: ml.SurfaceMeasures | None = None) -> float:
        """Specimen volume inside the inner face between the plates [m^3] (Eq. 18).

        The end rings sit t/2 from their plates; the Eq. 18 surface closes that gap with a
        vertical skirt under each ring at the centre radius, so the shell between the
        centre and the inner face over the gap is taken off too: per end, gap x (e P -
        pi e^2) with P the ring's perimeter and e = t/2 (exact for a circle)."""
        m = self.measures() if m is None else m
        pos = self.sim.state.position[self.sl]
        zb, zt = self.plate_heights()
        e = self.lattice.particle_radius
        v = m.volume_inner
        for ring, z_plate in ((self.lattice.bottom, zb), (self.lattice.top, zt)):
            x = pos[ring]
            gap = abs(float(x[:, 2].mean()) - z_plate)
            perim = float(np.linalg.norm(np.roll(x[:, :2], -1, axis=0) - x[:, :2], axis=1).sum())
            v -= gap * (e * perim - math.pi * e * e)
        return v

    def mid_height_radius(self) -> float:
        """Mean radius of the centre ring nearest mid-height [m] (centre surface)."""
        pos = self.sim.state.position[self.sl]
        ring = self.lattice.ring
        mid = int(round(0.5 * ring.max()))
        c = np.asarray(self.params.center)
        return float(np.mean(np.linalg.norm(pos[ring == mid, :2] - c, axis=1)))

    def measured_pressure(self) -> float:
        """Pressure the other particles exert on the membrane [Pa] (compression positive)."""
        sim = self.sim
        from dem_core.measures import forces_from_outside

        c = sim.contact_forces()
        f = forces_from_outside(c["contact_pairs"], c["contact_force"],
                                np.arange(self.first, self.first + self.n), sim.state.n_particles)
        m = self.measures()
        # outward normals: forces pushing the membrane outwards are compression
        return ml.measured_confining_pressure(sim.state.position[self.sl], self.triangles,
                                              f, m.area_inner)

    def series(self, sim) -> dict:
        m = self.measures()
        return {"specimen_volume": (self.volume(m), "m^3"), "membrane_area": (m.area_inner, "m^2")}


def _lattice(p: Params) -> ml.MembraneLattice:
    r = 0.5 * p.thickness
    return ml.lattice(p.radius, p.height - p.thickness, p.thickness,
                      spacing_factor=p.spacing_factor, z0=p.z_bottom + r, center=p.center)


def with_particle_count(params: Params, n: int) -> Params:
    """``params`` with the height whose lattice has ``n`` particles (as many rings as
    ``n`` makes): for a membrane whose particles a restart brings back, deformed, from a
    checkpoint (the topology depends on the ring count only)."""
    guess = _lattice(params)
    rings, rest = divmod(int(n), guess.per_ring)
    if rest or rings < 2:
        raise ValueError(f"{n} particles are not whole rings of {guess.per_ring}")
    dz = guess.spacing_axial
    out = params.model_copy(update={"height": (rings - 1) * dz + params.thickness})
    if _lattice(out).n_particles != n:
        raise ValueError(f"no lattice of this membrane has {n} particles")
    return out


def particles_of(params: Params, lat: ml.MembraneLattice) -> dict:
    rho = ml.particle_density(params.rubber_density, lat.spacing_circumferential,
                              params.thickness, params.sheet_thickness)
    group = np.full(lat.n_particles, int(params.group), dtype=np.int32)
    if params.end_group is not None:
        group[np.concatenate([lat.bottom, lat.top])] = int(params.end_group)
    return {"position": lat.position, "radius": lat.particle_radius, "density": rho,
            "group": group}


def particles(params: Params) -> dict:
    """The membrane's particles, added to the scene before it is built (called by the
    scenario builder): position [m], radius [m], density [kg/m^3], group."""
    return particles_of(params, _lattice(params))


def check_scene(params: Params, scene) -> list[tuple[str, str]]:
    """The plates a membrane is fixed to are rigid walls across its axis, at its two ends
    (within two membrane thicknesses)."""
    out = []
    p = params
    for field, idx, z in (("bottom_plate", p.bottom_plate, p.z_bottom),
                          ("top_plate", p.top_plate, p.z_bottom + p.height)):
        if idx is None or idx >= len(scene.boundaries):
            continue
        kind, wall = scene.boundaries[idx]
        if kind != "rigid_wall":
            out.append((field, f"boundaries.{idx} is a {kind}, not a rigid_wall plate"))
            continue
        n = np.asarray(wall.normal, float)
        if wall.shape == "cylinder" or abs(n[2]) < 0.999 * np.linalg.norm(n):
            out.append((field, f"boundaries.{idx} is not a plate across the membrane's axis "
                               "(a plane or disk with its normal along z)"))
        elif abs(wall.point[2] - z) > 2.0 * p.thickness:
            out.append((field, f"boundaries.{idx} is at z = {wall.point[2]:g} m, but the "
                               f"membrane's {field.split('_')[0]} ring is at z = {z:g} m "
                               "(z_bottom, z_bottom + height): they must meet"))
    return out


def smallest_body_radius(st, mask: np.ndarray) -> float:
    """The smallest, over the bodies with a particle in ``mask``, of the body's largest
    particle radius [m] (a sphere's radius; a clump's largest pebble)."""
    body = np.repeat(np.arange(st.n_bodies), np.diff(st.body_start))
    largest = np.zeros(st.n_bodies)
    np.maximum.at(largest, body[mask], st.radius[mask])
    return float(largest[np.unique(body[mask])].min())


def setup(sim, params: Params, context: SetupContext) -> Membrane:
    """Bond the membrane particles (``context.particles``: their index range in the
    scene), fix the end rings to the plates (``context.boundaries``), hook the pressure."""
    particles, boundaries = context.particles, context.boundaries
    lat = _lattice(params)
    if particles is None:  # a running scene (e.g. replacing a rigid cylinder): add them now,
        # the rings fixed already (the time step follows the free particles only)
        from dem_core.state import DOF_ALL

        blk = particles_of(params, lat)
        fixed = np.zeros(lat.n_particles, dtype=np.uint8)
        fixed[np.concatenate([lat.bottom, lat.top])] = DOF_ALL
        particles = sim.add_spheres(blk["position"], blk["radius"], density=blk["density"],
                                    group=blk["group"], fixed_dof=fixed)
    first = particles.start
    st = sim.state
    if len(particles) != lat.n_particles:
        raise ValueError("membrane particle range does not match its lattice")
    # the smallest body of the specimen must not pass the stretched lattice; a clump
    # passes no opening smaller than its largest pebble
    others = np.ones(st.n_particles, dtype=bool)
    others[first:first + lat.n_particles] = False
    if others.any():
        r_min = smallest_body_radius(st, others)
        s = lat.spacing_circumferential * (1.0 + params.expected_stretch)
        hole = s / math.sqrt(3.0) - 0.5 * params.thickness
        if hole > 0.0 and r_min <= hole:
            raise ValueError(f"the smallest specimen particle (radius {r_min:.4g} m) passes the "
                             f"holes of the stretched lattice (radius {hole:.4g} m): use a "
                             "smaller spacing_factor or a thinner membrane spacing")
        if r_min < 0.5 * params.thickness:
            raise ValueError(
                f"the membrane particles (diameter {params.thickness:.4g} m) are coarser than "
                f"the smallest specimen particle (radius {r_min:.4g} m; of a clump: its "
                "largest pebble): it would slip between them where the lattice stretches "
                "locally; use a thinner membrane (smaller thickness) or larger specimen "
                "particles")
    fresh = np.allclose(st.position[first:first + lat.n_particles], lat.position,
                        rtol=0.0, atol=1e-6 * params.thickness)
    if others.any() and fresh:  # the specimen must be inside the membrane (as it is made;
        # a restart's membrane comes deformed, as the run left it)
        x, y, z = st.position[others].T
        beside = (z >= params.z_bottom) & (z <= params.z_bottom + params.height)
        rr = np.hypot(x - params.center[0], y - params.center[1]) + st.radius[others]
        outside = int(np.count_nonzero(beside & (rr > params.radius + params.thickness)))
        if outside:
            raise ValueError(f"{outside} of {int(np.count_nonzero(beside))} specimen particles "
                             f"between its ends lie outside the membrane (radius {params.radius:g} "
                             f"m about center {list(params.center)}): move the membrane or the "
                             "specimen")
    bonds = lat.bonds.astype(np.int64) + first
    kn, kt = ml.sheet_bonds(params.normal_stiffness, params.shear_stiffness,
                            params.thickness, params.sheet_thickness)
    sim.add_bonds("parallel_bond", dict(normal_stiffness=kn, shear_stiffness=kt), bonds)
    plates = []
    for name, ring, idx in (("bottom_plate", lat.bottom, params.bottom_plate),
                            ("top_plate", lat.top, params.top_plate)):
        wall = -1
        if idx is not None:
            if idx >= len(boundaries) or getattr(boundaries[idx], "index", None) is None:
                raise ValueError(f"{name} = {idx}: there is no rigid wall at boundaries.{idx} "
                                 "(the plates must come before the membrane)")
            wall = int(boundaries[idx].index)
        plates.append(wall)
        bodies = st.body[ring + first]
        from dem_core.state import DOF_ALL

        st.set_fixed(bodies, dof=DOF_ALL, velocity=(0.0, 0.0, 0.0), wall=wall)
    handle = Membrane(sim, params, first, lat, (plates[0], plates[1]))
    sim.add_hook("post_force", handle.apply_pressure)
    sim.add_energy_source(handle)
    return handle


class MembraneBoundary:
    """Plugin object registered as ``membrane`` (group ``dem_core.boundaries``)."""

    name = "membrane"
    example = "dem_core.examples:membrane_consolidation.yaml"  # the contract test's tiny scene
    Params = Params
    setup = staticmethod(setup)
    particles = staticmethod(particles)
    check_scene = staticmethod(check_scene)
