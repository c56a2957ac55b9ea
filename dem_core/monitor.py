"""The numerical monitor of :class:`dem_core.Simulation`: a non-finite state, an overlap
or a step too large for the time step (every step, from the step's statistics), and the
energy balance of a passive scene (every :data:`ENERGY_CHECK_EVERY` steps and at the end
of a ``step(n)`` call, at most every :data:`ENERGY_CHECK_MIN` steps).  Each raises
:class:`NumericalBlowUp` naming the step, the body and the quantity."""

from __future__ import annotations

import math

import numpy as np

from dem_core.kernels import integrate as ki
from dem_core.kernels.walls import pair_gaps

#: steps between two checks of the energy monitor
ENERGY_CHECK_EVERY = 100
#: the check at the end of a ``step(n)`` call is skipped when the last one is fewer steps
#: ago than this (a run in calls of one step checks every 10 steps, not every step: the
#: check costs a few hundred microseconds, tens of steps of a small scene)
ENERGY_CHECK_MIN = 10


class NumericalBlowUp(RuntimeError):
    """The monitor stopped the run; ``step``, ``body``, ``quantity`` and ``value`` say where."""

    def __init__(self, message: str, step: int, body: int, quantity: str, value: float):
        super().__init__(message)
        self.step, self.body, self.quantity, self.value = step, body, quantity, value


class Monitor:
    """The energy reference a simulation's monitor keeps between checks (taken again
    whenever the scene stops being passive, gravity or the contact parameters change)."""

    def __init__(self):
        self.reference = None
        self.checked_step = None  # the step of the last energy check

    def check_step(self, sim) -> None:
        """After each step: the step's statistics against the limits."""
        s = sim.summary
        if (s[ki.S_N_BAD] > 0.0 or s[ki.S_MAX_OVERLAP] > sim.max_overlap_ratio
                or s[ki.S_MAX_STEP] > sim.max_step_ratio):
            blow_up(sim)

    def check_energy(self, sim, trailing: bool = False) -> None:
        """The energy check (:func:`check_energy`); ``trailing`` (the end of a ``step(n)``
        call): skipped when the last check is fewer than :data:`ENERGY_CHECK_MIN` steps
        ago."""
        last = self.checked_step
        if trailing and last is not None and 0 <= sim.step_count - last < ENERGY_CHECK_MIN:
            return
        self.checked_step = sim.step_count
        check_energy(sim)


def blow_up(sim):
    st = sim.state
    s = sim.summary
    where = f"step {sim.step_count} (t = {sim.time:.6g} s)"
    hint = (f"time step {sim.dt:.4g} s, critical estimate {sim.dt_critical:.4g} s "
            f"(ratio {sim.dt / sim.dt_critical:.3g})")
    if s[ki.S_N_BAD] > 0:
        bad = ~np.isfinite(st.body_position).all(1) | ~np.isfinite(st.body_velocity).all(1) \
            | ~np.isfinite(st.body_angular_momentum).all(1)
        b = int(np.flatnonzero(bad)[0])
        q = "position" if not np.isfinite(st.body_position[b]).all() else (
            "velocity" if not np.isfinite(st.body_velocity[b]).all() else "angular momentum")
        raise NumericalBlowUp(f"numerical blow-up at {where}: body {b} has a non-finite "
                              f"{q}; {hint}", sim.step_count, b, q, float("nan"))
    if s[ki.S_MAX_OVERLAP] > sim.max_overlap_ratio:
        b, val = worst_overlap(sim)
        raise NumericalBlowUp(
            f"numerical blow-up at {where}: body {b} has an overlap of {val:.3g} x its "
            f"radius (limit max_overlap_ratio = {sim.max_overlap_ratio}); {hint}",
            sim.step_count, b, "overlap", val)
    speed = np.linalg.norm(st.velocity, axis=1) * sim.dt / st.radius
    p = int(np.argmax(speed))
    b = int(st.body[p])
    raise NumericalBlowUp(
        f"numerical blow-up at {where}: body {b} moved {speed[p]:.3g} x its radius in one "
        f"step (speed {np.linalg.norm(st.velocity[p]):.4g} m/s; limit max_step_ratio = "
        f"{sim.max_step_ratio}); {hint}", sim.step_count, b, "speed", float(speed[p]))


def passive(sim) -> bool:
    """True when nothing does work on the scene: no pre/post-force hooks (membrane
    pressure, applied loads), no moving wall, no body moved by a prescribed velocity.
    Gravity is conservative, contacts and bonds are passive (they store or dissipate)."""
    if sim.hooks["pre_force"] or sim.hooks["post_force"]:
        return False
    if np.any(sim.wall_velocity[sim.wall_kind >= 0]) or np.any(sim.wall_radius_rate):
        return False
    st = sim.state
    held = st.fixed_dof != 0
    if np.any(held) and (np.any(st.prescribed_velocity[held])
                         or np.any(st.prescribed_angular_velocity[held])):
        return False
    return True

def energy(sim) -> tuple[float, float]:
    """(kinetic + gravitational energy [J], gravitational scale [J]): the potential of
    the free bodies, -sum m g.x, and the work gravity does lifting them one median
    radius, sum m |g| r."""
    st = sim.state
    free = (st.fixed_dof & 0b000111) == 0
    m = st.body_mass[free]
    pe = -float(np.sum(m * (st.body_position[free] @ sim.gravity)))
    scale = float(np.sum(m)) * float(np.linalg.norm(sim.gravity)) * float(np.median(st.radius))
    return st.kinetic_energy() + pe, scale

def elastic_bound(sim) -> float:
    """An upper bound of the elastic energy stored now [J]: in the contacts, the
    stiffest normal stiffness of the scene times the sum of the squared overlaps (half
    of it for the normal springs, as much again for the tangential ones, whose energy
    friction keeps below the normal one's); in the bonds, each bond model's own
    ``elastic_energy`` (infinite for a model without it: the monitor then cannot tell
    released elastic energy from a numerical gain, and holds back)."""
    st = sim.state
    i, j, _ = sim.particle_pairs()
    ov2 = 0.0
    if len(i):
        d = np.linalg.norm(st.position[j] - st.position[i], axis=1)
        ov = np.maximum(st.radius[i] + st.radius[j] - d, 0.0)
        ov2 += float(ov @ ov)
    ww, wp, _ = sim.wall_pairs()
    if len(wp):
        gaps = pair_gaps(ww, wp, len(wp), sim.wall_kind, sim.wall_point, sim.wall_axis,
                         sim.wall_radius, sim.wall_extent, st.position, st.radius)
        ov = np.maximum(-gaps, 0.0)
        ov2 += float(ov @ ov)
    energy = 0.0
    if ov2 > 0.0:
        r = float(st.radius.max())
        k = max([b.model.stiffness(row, r, r)[0] for b in sim.interactions.bindings
                 for _, row, _ in b.pairs] + [0.0])
        energy += k * ov2
    for bs in sim.interactions.bonds:
        fn = getattr(bs.model, "elastic_energy", None)
        if fn is None:
            return math.inf
        energy += float(fn(bs.pairs, bs.hist, bs.row, st.radius))
    return energy

def check_energy(sim) -> None:
    """The energy monitor.  In a passive scene (:func:`passive`) the kinetic plus
    gravitational energy E can only grow by releasing elastic energy that was stored
    when the reference was taken, E - E_0 <= U_0.  A growth beyond U_0 plus
    ``max_energy_gain`` x S, S the scale of the scene's energy (the largest kinetic
    energy since the reference, U_0, and the gravitational scale of :func:`energy`),
    is numerical: an explicit step integrated above its critical time step gains
    energy at every contact.  The leapfrog's kinetic energy is that of the half-step
    velocities, which may exceed the conserved (shadow) energy by as much as the
    elastic energy stored at the moment, so that is allowed too (it is 0 in free flight,
    where a gain is plain).  The reference is taken again whenever the scene stops
    being passive, gravity changes, contact parameters change, or bodies or walls are
    added or taken out."""
    if not passive(sim):
        sim.monitor.reference = None
        return
    e, g_scale = energy(sim)
    ke = sim.state.kinetic_energy()
    ref = sim.monitor.reference
    key = (tuple(sim.gravity), len(sim.interactions.bindings),
           sum(len(b.pairs) for b in sim.interactions.bindings), len(sim.interactions.bonds),
           sim.state.n_bodies, sim.walls.revision)
    if ref is None or ref[0] != key:
        sim.monitor.reference = (key, e, elastic_bound(sim), ke, sim.step_count)
        return
    _, e0, u0, ke_max, step0 = ref
    ke_max = max(ke_max, ke)
    sim.monitor.reference = (key, e0, u0, ke_max, step0)
    scale = ke_max + u0 + g_scale
    if not math.isfinite(u0) or not e - e0 > u0 + sim.max_energy_gain * scale:
        return
    # the leapfrog's kinetic energy (half-step velocities) exceeds its conserved
    # energy by up to the elastic energy stored now: only a gain beyond that counts
    u_now = elastic_bound(sim)
    if e - e0 > u0 + u_now + sim.max_energy_gain * (scale + u_now):
        st = sim.state
        speed = np.linalg.norm(st.body_velocity, axis=1)
        b = int(np.argmax(st.body_mass * speed**2))
        hint = (f"time step {sim.dt:.4g} s, critical estimate {sim.dt_critical:.4g} s "
                f"(ratio {sim.dt / sim.dt_critical:.3g})")
        raise NumericalBlowUp(
            f"numerical instability at step {sim.step_count} (t = {sim.time:.6g} s): the "
            f"kinetic and gravitational energy grew by {e - e0:.4g} J since step {step0} "
            f"(more than the {u0:.3g} J stored in the contacts then plus "
            f"{100 * sim.max_energy_gain:g} % of the scene's energy scale {scale:.4g} J) "
            f"although nothing does work on the scene; most energetic: body {b} at "
            f"{speed[b]:.4g} m/s; {hint}", sim.step_count, b, "energy", e - e0)

def worst_overlap(sim):
    st = sim.state
    i, j, _ = sim.particle_pairs()
    best, who = 0.0, 0
    if len(i):
        d = np.linalg.norm(st.position[j] - st.position[i], axis=1)
        ov = (st.radius[i] + st.radius[j] - d) / np.minimum(st.radius[i], st.radius[j])
        k = int(np.argmax(ov))
        best, who = float(ov[k]), int(st.body[i[k]])
    ww, wp, _ = sim.wall_pairs()
    if len(wp):
        gaps = pair_gaps(ww, wp, len(wp), sim.wall_kind, sim.wall_point, sim.wall_axis,
                         sim.wall_radius, sim.wall_extent, st.position, st.radius)
        ov = -gaps / st.radius[wp]
        k = int(np.argmax(ov))
        if ov[k] > best:
            best, who = float(ov[k]), int(st.body[wp[k]])
    return who, best
