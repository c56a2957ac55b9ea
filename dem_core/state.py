"""Scene state as flat arrays (structure of arrays), SI units throughout.

Two levels, both flat:

* **particles** (spheres, "pebbles"): what contacts see.  ``position``, ``velocity`` and
  ``angular_velocity`` of a particle are *derived* every step from its body, so the contact
  kernels read one contiguous record per sphere.
* **bodies** (rigid bodies): what is integrated.  A free sphere is a one-pebble body, a
  clump a many-pebble body.  The particles of body ``b`` are
  ``body_start[b]:body_start[b + 1]`` (particles are stored grouped by body).

Per-body constraints are a bit mask of fixed degrees of freedom, ``fixed_dof``
(bits 0-2: translation x, y, z; bits 3-5: rotation about x, y, z).  A fixed degree of
freedom takes its velocity from ``prescribed_velocity`` / ``prescribed_angular_velocity``
or, if ``attached_wall >= 0``, from that wall's velocity (membrane end rows, clamps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: bit masks of :attr:`BodyArrays.fixed_dof`
DOF_TRANSLATION = 0b000111
DOF_ROTATION = 0b111000
DOF_ALL = 0b111111


def _finite(name: str, a: np.ndarray) -> None:
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(np.atleast_1d(a)))[0]
        raise ValueError(f"{name} must be finite; entry {tuple(int(x) for x in bad)} is "
                         f"{np.atleast_1d(a)[tuple(bad)]}")


def _f64(a, shape) -> np.ndarray:
    out = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    return np.broadcast_to(out, shape).copy() if out.shape != shape else out


@dataclass
class SceneBuilder:
    """Accumulates bodies chunk by chunk (numpy arrays, never one object per particle)
    and freezes them into a :class:`State`."""

    _chunks: list = field(default_factory=list)
    _n_bodies: int = 0

    def add_spheres(
        self,
        position,
        radius,
        density: float | None = None,
        mass=None,
        group=0,
        velocity=None,
        angular_velocity=None,
        fixed_dof=0,
    ) -> np.ndarray:
        """Add free spheres, each a one-pebble body.

        position: (n, 3) [m]; radius: scalar or (n,) [m]; density [kg/m^3] or mass (n,) [kg];
        group: material/group id; fixed_dof: bit mask of fixed degrees of freedom (each
        one value, or one per sphere). Returns the body indices of the new spheres.
        """
        position = np.atleast_2d(np.asarray(position, dtype=np.float64))
        n = position.shape[0]
        if position.shape != (n, 3):
            raise ValueError(f"position must have shape (n, 3), got {position.shape}")
        _finite("position", position)
        radius = _f64(radius, (n,))
        if np.any(~np.isfinite(radius)) or np.any(radius <= 0.0):
            raise ValueError("radius must be finite and > 0 [m]")
        if mass is None:
            if density is None or not density > 0.0:
                raise ValueError("give density > 0 [kg/m^3] or mass > 0 [kg]")
            mass = density * 4.0 / 3.0 * np.pi * radius**3
        mass = _f64(mass, (n,))
        if np.any(~np.isfinite(mass)) or np.any(mass <= 0.0):
            raise ValueError("mass must be finite and > 0 [kg]")
        inertia = np.repeat((0.4 * mass * radius**2)[:, None], 3, axis=1)
        chunk = dict(
            body_position=position.copy(),
            body_mass=mass,
            body_volume=4.0 / 3.0 * np.pi * radius**3,
            body_inertia=inertia,
            body_orientation=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
            body_velocity=_f64(0.0 if velocity is None else velocity, (n, 3)),
            body_angular_velocity=_f64(0.0 if angular_velocity is None else angular_velocity, (n, 3)),
            fixed_dof=np.broadcast_to(np.asarray(fixed_dof, dtype=np.uint8), (n,)).copy(),
            n_pebbles=np.ones(n, dtype=np.int64),
            pebble_offset=np.zeros((n, 3)),
            pebble_radius=radius,
            pebble_group=np.broadcast_to(np.asarray(group, dtype=np.int32), (n,)).copy(),
        )
        return self._append(chunk, n)

    def add_bodies(
        self,
        position,
        orientation,
        template_offset,
        template_radius,
        mass: float,
        principal_inertia,
        group: int = 0,
        velocity=None,
        angular_velocity=None,
        fixed_dof: int = 0,
        volume: float | None = None,
    ) -> np.ndarray:
        """Add rigid multi-pebble bodies (clumps) that share one template.

        position: (nb, 3) centre of mass [m]; orientation: (nb, 4) unit quaternions
        (w, x, y, z), body frame -> world; template_offset: (np, 3) pebble centres in the
        principal body frame [m]; template_radius: (np,) [m]; mass [kg];
        principal_inertia: (3,) [kg m^2]; volume: the body's solid volume [m^3] (a clast's
        mesh volume, what its mass was computed from; the particle stress of Eq. 27 divides
        by it); default: the volume of the union of the pebbles (:func:`union_volume`).
        """
        position = np.atleast_2d(np.asarray(position, dtype=np.float64))
        nb = position.shape[0]
        off = np.atleast_2d(np.asarray(template_offset, dtype=np.float64))
        rad = np.asarray(template_radius, dtype=np.float64).ravel()
        npb = rad.shape[0]
        if off.shape != (npb, 3):
            raise ValueError("template_offset must be (n_pebbles, 3) matching template_radius")
        _finite("position", position)
        _finite("template_offset", off)
        if np.any(~np.isfinite(rad)) or np.any(rad <= 0.0):
            raise ValueError("template_radius must be finite and > 0 [m]")
        if not (math.isfinite(mass) and mass > 0.0):
            raise ValueError(f"mass must be finite and > 0 [kg], got {mass}")
        pi = np.asarray(principal_inertia, dtype=np.float64)
        if pi.shape != (3,) or np.any(~np.isfinite(pi)) or np.any(pi <= 0.0):
            raise ValueError(f"principal_inertia must be 3 finite values > 0 [kg m^2], got {pi}")
        q = _f64(orientation, (nb, 4))
        _finite("orientation", q)
        big = np.abs(q).max(axis=1)
        q = q / np.where(big > 0.0, big, 1.0)[:, None]  # scaled first (no overflow in the norm)
        qn = np.linalg.norm(q, axis=1)
        if np.any(qn < 1e-12):
            raise ValueError(f"orientation {q[int(np.argmin(qn))].tolist()} is not a rotation: a "
                             "quaternion (w, x, y, z) must be non-zero, e.g. [1, 0, 0, 0]")
        q /= qn[:, None]
        if volume is None:
            volume = union_volume(off, rad)
        if not (math.isfinite(volume) and volume > 0.0):
            raise ValueError(f"volume must be finite and > 0 [m^3], got {volume}")
        chunk = dict(
            body_position=position.copy(),
            body_mass=np.full(nb, float(mass)),
            body_volume=np.full(nb, float(volume)),
            body_inertia=np.tile(np.asarray(principal_inertia, dtype=np.float64), (nb, 1)),
            body_orientation=q,
            body_velocity=_f64(0.0 if velocity is None else velocity, (nb, 3)),
            body_angular_velocity=_f64(0.0 if angular_velocity is None else angular_velocity, (nb, 3)),
            fixed_dof=np.full(nb, fixed_dof, dtype=np.uint8),
            n_pebbles=np.full(nb, npb, dtype=np.int64),
            pebble_offset=np.tile(off, (nb, 1)),
            pebble_radius=np.tile(rad, nb),
            pebble_group=np.full(nb * npb, group, dtype=np.int32),
        )
        return self._append(chunk, nb)

    def _append(self, chunk: dict, n: int) -> np.ndarray:
        self._chunks.append(chunk)
        ids = np.arange(self._n_bodies, self._n_bodies + n)
        self._n_bodies += n
        return ids

    def build(self) -> State:
        if not self._chunks:
            raise ValueError("the scene has no particles")
        cat = {k: np.concatenate([c[k] for c in self._chunks]) for k in self._chunks[0]}
        return State.from_arrays(**cat)


def union_volume(offset, radius, cells: int = 48) -> float:
    """Volume of the union of spheres (centres ``offset`` (n, 3) [m], ``radius`` (n,) [m])
    [m^3], counted on a grid of ``cells`` per side of the bounding box (relative error
    about 1 % at the default; exact for one sphere)."""
    off = np.atleast_2d(np.asarray(offset, dtype=float))
    rad = np.asarray(radius, dtype=float).ravel()
    if len(rad) == 1:
        return float(4.0 / 3.0 * np.pi * rad[0] ** 3)
    lo, hi = (off - rad[:, None]).min(axis=0), (off + rad[:, None]).max(axis=0)
    h = (hi - lo) / cells
    axes = [lo[d] + h[d] * (np.arange(cells) + 0.5) for d in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = np.zeros(len(g), dtype=bool)
    for c, r in zip(off, rad, strict=True):
        inside |= np.einsum("ij,ij->i", g - c, g - c) <= r * r
    return float(inside.sum() * np.prod(h))


#: the per-particle arrays of :class:`State` (the others are per body, and ``body_start``)
_PARTICLE_FIELDS = ("position", "velocity", "angular_velocity", "radius", "group", "body",
                    "offset", "inv_mass", "reference_position")


@dataclass
class State:
    """All per-particle and per-body arrays of a scene (see module docstring)."""

    # --- particles (n) ---
    position: np.ndarray  # (n, 3) [m]
    velocity: np.ndarray  # (n, 3) [m/s] (derived from the body)
    angular_velocity: np.ndarray  # (n, 3) [rad/s] (derived from the body)
    radius: np.ndarray  # (n,) [m]
    group: np.ndarray  # (n,) int32 material/group id
    body: np.ndarray  # (n,) int32 owning body
    offset: np.ndarray  # (n, 3) [m] centre in the body's principal frame
    inv_mass: np.ndarray  # (n,) [1/kg] inverse mass of the owning body (0: not free)
    # --- bodies (nb) ---
    body_start: np.ndarray  # (nb + 1,) int64
    body_position: np.ndarray  # (nb, 3) [m] centre of mass
    body_velocity: np.ndarray  # (nb, 3) [m/s] (at the half step)
    body_angular_momentum: np.ndarray  # (nb, 3) [kg m^2/s] world frame (half step)
    body_angular_velocity: np.ndarray  # (nb, 3) [rad/s] world frame (half step)
    body_orientation: np.ndarray  # (nb, 4) quaternion (w, x, y, z), body -> world
    body_mass: np.ndarray  # (nb,) [kg]
    body_volume: np.ndarray  # (nb,) [m^3] solid volume (a clast's mesh volume)
    body_inertia: np.ndarray  # (nb, 3) [kg m^2] principal moments
    body_mass_scale: np.ndarray  # (nb,) [-] factor on the real mass and inertia (mass scaling; 1: real)
    fixed_dof: np.ndarray  # (nb,) uint8 bit mask
    prescribed_velocity: np.ndarray  # (nb, 3) [m/s]
    prescribed_angular_velocity: np.ndarray  # (nb, 3) [rad/s]
    attached_wall: np.ndarray  # (nb,) int32, -1 if none
    body_force: np.ndarray  # (nb, 3) [N] last net force (contacts + gravity, before damping),
    #                         kept when Simulation(record_body_forces=True)
    body_torque: np.ndarray  # (nb, 3) [N m]
    # --- per particle, since the last neighbour-list build ---
    reference_position: np.ndarray  # (n, 3) [m]

    @property
    def n_particles(self) -> int:
        return int(self.radius.shape[0])

    @property
    def n_bodies(self) -> int:
        return int(self.body_mass.shape[0])

    @classmethod
    def from_arrays(
        cls,
        body_position,
        body_mass,
        body_volume,
        body_inertia,
        body_orientation,
        body_velocity,
        body_angular_velocity,
        fixed_dof,
        n_pebbles,
        pebble_offset,
        pebble_radius,
        pebble_group,
    ) -> State:
        nb = body_mass.shape[0]
        n = pebble_radius.shape[0]
        body_start = np.zeros(nb + 1, dtype=np.int64)
        np.cumsum(n_pebbles, out=body_start[1:])
        body = np.repeat(np.arange(nb, dtype=np.int32), n_pebbles)
        q = np.ascontiguousarray(body_orientation, dtype=np.float64)
        from dem_core.kernels.rotation import world_inertia_apply_many

        angular_momentum = world_inertia_apply_many(q, body_inertia, body_angular_velocity)
        st = cls(
            position=np.zeros((n, 3)),
            velocity=np.zeros((n, 3)),
            angular_velocity=np.zeros((n, 3)),
            radius=np.ascontiguousarray(pebble_radius, dtype=np.float64),
            group=np.ascontiguousarray(pebble_group, dtype=np.int32),
            body=body,
            offset=np.ascontiguousarray(pebble_offset, dtype=np.float64),
            inv_mass=np.zeros(n),
            body_start=body_start,
            body_position=np.ascontiguousarray(body_position, dtype=np.float64),
            body_velocity=np.ascontiguousarray(body_velocity, dtype=np.float64),
            body_angular_momentum=angular_momentum,
            body_angular_velocity=np.ascontiguousarray(body_angular_velocity, dtype=np.float64),
            body_orientation=q,
            body_mass=np.ascontiguousarray(body_mass, dtype=np.float64),
            body_volume=np.ascontiguousarray(body_volume, dtype=np.float64),
            body_inertia=np.ascontiguousarray(body_inertia, dtype=np.float64),
            body_mass_scale=np.ones(nb),
            fixed_dof=np.ascontiguousarray(fixed_dof, dtype=np.uint8),
            prescribed_velocity=np.zeros((nb, 3)),
            prescribed_angular_velocity=np.zeros((nb, 3)),
            attached_wall=np.full(nb, -1, dtype=np.int32),
            body_force=np.zeros((nb, 3)),
            body_torque=np.zeros((nb, 3)),
            reference_position=np.zeros((n, 3)),
        )
        if np.all(n_pebbles == 1) and not np.any(st.offset):
            # every body is one sphere: particle and body kinematics share memory
            st.position = st.body_position
            st.velocity = st.body_velocity
            st.angular_velocity = st.body_angular_velocity
        st.refresh_particles()
        return st

    @classmethod
    def concatenate(cls, a: State, b: State) -> State:
        """The bodies of ``b`` appended after those of ``a`` (indices of ``a`` unchanged;
        every array of ``a``, the angular momenta included, copied exactly)."""
        from dataclasses import fields

        n_a, nb_a = a.n_particles, a.n_bodies
        out = {}
        for f in fields(cls):
            x, y = getattr(a, f.name), getattr(b, f.name)
            if f.name == "body_start":
                out[f.name] = np.concatenate([x, y[1:] + x[-1]])
            elif f.name == "body":
                out[f.name] = np.concatenate([x, y + nb_a]).astype(np.int32)
            else:
                out[f.name] = np.concatenate([x, y])
        st = cls(**out)
        if a.spheres_only and b.spheres_only:
            st.position = st.body_position
            st.velocity = st.body_velocity
            st.angular_velocity = st.body_angular_velocity
        assert st.n_particles == n_a + b.n_particles
        return st

    def head(self, n_bodies: int) -> State:
        """The first ``n_bodies`` bodies and their particles (copies)."""
        from dataclasses import fields

        nb, n = int(n_bodies), int(self.body_start[n_bodies])
        out = {}
        for f in fields(type(self)):
            k = nb + 1 if f.name == "body_start" else n if f.name in _PARTICLE_FIELDS else nb
            out[f.name] = getattr(self, f.name)[:k].copy()
        st = type(self)(**out)
        if self.spheres_only:
            st.position, st.velocity = st.body_position, st.body_velocity
            st.angular_velocity = st.body_angular_velocity
        return st

    def fields_dict(self) -> dict[str, np.ndarray]:
        """Every field by name (what :meth:`from_fields` takes back)."""
        from dataclasses import fields

        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_fields(cls, arrays) -> State:
        """A State from its fields by name (:meth:`fields_dict`, a checkpoint's ``state``
        group read into arrays); a state of single spheres shares particle and body
        kinematics again, as one built by :class:`SceneBuilder` does."""
        from dataclasses import fields

        arrays = dict(arrays)
        if "body_volume" not in arrays:  # stored before bodies had volumes: unknown
            arrays["body_volume"] = np.full(len(arrays["body_mass"]), np.nan)
        if "body_mass_scale" not in arrays:  # stored before mass scaling: real masses
            arrays["body_mass_scale"] = np.ones(len(arrays["body_mass"]))
        st = cls(**{f.name: arrays[f.name] for f in fields(cls)})
        if st.n_particles == st.n_bodies and not np.any(st.offset):
            st.position, st.velocity = st.body_position, st.body_velocity
            st.angular_velocity = st.body_angular_velocity
        return st

    @property
    def spheres_only(self) -> bool:
        """True when every body is a single sphere (arrays shared, fast integrator)."""
        return self.position is self.body_position

    def refresh_particles(self) -> None:
        """Recompute particle position/velocity and per-particle inverse mass from bodies
        (call after editing body arrays or constraints from Python)."""
        from dem_core.kernels.integrate import update_particles

        self.refresh_inverse_masses()
        update_particles(
            self.body_start, self.body_position, self.body_velocity, self.body_angular_velocity,
            self.body_orientation, self.offset, self.position, self.velocity, self.angular_velocity,
        )

    def refresh_inverse_masses(self) -> None:
        """Per-particle inverse mass from the bodies' masses and constraints: a body whose
        translation is free moves under contact forces (even with its rotation fixed); one
        with fixed translation acts as infinitely heavy."""
        inv_body = np.where((self.fixed_dof & DOF_TRANSLATION) == 0, 1.0 / self.body_mass, 0.0)
        self.inv_mass[:] = inv_body[self.body]

    def set_fixed(self, bodies, dof: int = DOF_ALL, velocity=None, angular_velocity=None,
                  wall: int = -1) -> None:
        """Constrain bodies: ``dof`` bits are fixed; their velocity is prescribed
        (``velocity`` [m/s], ``angular_velocity`` [rad/s]) or follows ``wall``."""
        bodies = np.asarray(bodies, dtype=np.int64)
        self.fixed_dof[bodies] = dof
        self.attached_wall[bodies] = wall
        if velocity is not None:
            self.prescribed_velocity[bodies] = velocity
        if angular_velocity is not None:
            self.prescribed_angular_velocity[bodies] = angular_velocity
        self.refresh_particles()

    def check_finite(self) -> None:
        """ValueError naming the first array and body with a non-finite value (positions,
        velocities, orientations, masses, inertias, radii): no kernel sees one."""
        for name in ("body_position", "body_velocity", "body_angular_momentum",
                     "body_orientation", "body_mass", "body_inertia", "radius", "offset",
                     "prescribed_velocity", "prescribed_angular_velocity"):
            a = getattr(self, name)
            if not np.all(np.isfinite(a)):
                k = int(np.argwhere(~np.isfinite(a.reshape(a.shape[0], -1)))[0][0])
                raise ValueError(f"{name} of {'particle' if name in ('radius', 'offset') else 'body'} "
                                 f"{k} is not finite ({a[k]})")

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy of all bodies [J] (half-step velocities)."""
        et = 0.5 * float(np.sum(self.body_mass * np.sum(self.body_velocity**2, axis=1)))
        er = 0.5 * float(np.sum(self.body_angular_momentum * self.body_angular_velocity))
        return et + er

    def nbytes(self) -> int:
        seen, total = set(), 0
        for v in vars(self).values():
            if isinstance(v, np.ndarray) and id(v) not in seen:
                seen.add(id(v))
                total += v.nbytes
        return int(total)
