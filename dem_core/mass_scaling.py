"""Selective mass scaling: the bodies that hold the time step down are made heavier.

In a quasi-static run (a triaxial's consolidation and shear) the critical time step is
set by the lightest, stiffest bodies: at the paper's scale by the few smallest clasts of
the gradation, whose mass goes with d^3 and contact stiffness with d, so the step goes
with d.  Raising their mass (and their moments of inertia by the same factor) lengthens
the step at the price of their inertia, as explicit finite-element codes do (selective
mass scaling) and as PFC's and YADE's density scaling do for static solutions.

``MassScaling(time_step_gain=g, groups=...)`` on ``sim.mass_scaling`` (a scenario's
``mass_scaling: {time_step_gain: g, groups: [...]}``): every time the step is chosen or
re-checked (the scene prepared, bodies or bonds added), the critical step of the scene
with its real masses, dt_c, is computed, and each body of the named groups whose own
stiffest contact mode (:func:`dem_core.timestep.particle_modes`) is faster than
``2 / (g dt_c)`` gets its mass and inertia multiplied by the factor that brings it
there (the square of the ratio of the steps).  Bodies of other groups, and bonds, keep
their limits: where they hold the step below ``g dt_c``, the scaled bodies are made only
as heavy as brings them to that limit (no heavier than lengthens the step), and the gain
reached is reported (:func:`report`).  A pair's mode holds both ends: the end whose own
compliance is the larger share is scaled (a clast beside a light membrane particle is
left to the membrane particle), and no body gets a factor above g^2 (its own modes need
no more).

What it changes, measured by :func:`report` and the scenario's results
(``mass_scaling_*``): the added mass as a fraction of the scaled groups' real mass, the
number of bodies scaled and the largest factor.  Gravity acts on the scaled mass (a
scaled body weighs more by its factor): use it where gravity is off or where the added
weight is small against the loads (the report says how small).  The kinetic energy of
a body scaled while it moves grows by its factor (the velocity is kept): the energy
account shows it as a change outside the dynamics.  The real masses are
``state.body_mass / state.body_mass_scale``.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from dem_core.timestep import particle_modes

#: a scaled body's step is set this much above the target, so round-off never leaves it
#: just below
MARGIN = 1.0 + 1e-9
#: rounds of scaling (a pair's mode holds both bodies: scaling one lowers its partner's)
ROUNDS = 8


@dataclass(frozen=True)
class MassScaling:
    """time_step_gain: the critical time step sought, as a multiple (>= 1) of the scene's
    with real masses [-]; groups: the group ids whose bodies may be scaled (None: all)."""

    time_step_gain: float
    groups: tuple[int, ...] | None = None

    def __post_init__(self):
        g = self.time_step_gain
        if not (isinstance(g, (int, float)) and math.isfinite(g) and g >= 1.0):
            raise ValueError(f"mass_scaling.time_step_gain must be a finite number >= 1 (1: "
                             f"no scaling), got {g!r}")

    def apply(self, sim) -> None:
        """See :func:`apply` (the time step's selection calls it)."""
        apply(sim)


def _body_modes(sim, own: bool = False, cache: dict | None = None) -> np.ndarray:
    st = sim.state
    w2, _ = particle_modes(sim, own, cache)
    out = np.zeros(st.n_bodies)
    np.maximum.at(out, st.body, w2)
    return out


def _rescale(st, bodies: np.ndarray, factor: np.ndarray) -> None:
    """Mass and inertia of ``bodies`` times ``factor``; velocities kept."""
    st.body_mass[bodies] *= factor
    st.body_inertia[bodies] *= factor[:, None]
    st.body_angular_momentum[bodies] *= factor[:, None]
    st.body_mass_scale[bodies] *= factor
    st.refresh_inverse_masses()


@contextmanager
def _masses_times(st, bodies, factor):
    """Inside the block the masses and inertias of ``bodies`` times ``factor``; the arrays
    restored bit for bit (by copy) after it."""
    saved = st.body_mass.copy(), st.body_inertia.copy(), st.inv_mass.copy()
    try:
        st.body_mass[bodies] *= factor
        st.body_inertia[bodies] *= np.reshape(factor, (-1, 1)) if np.ndim(factor) else factor
        st.refresh_inverse_masses()
        yield st
    finally:
        st.body_mass[...], st.body_inertia[...], st.inv_mass[...] = saved


def real_masses(st):
    """The state with its real masses and inertias inside the block (a context manager);
    the scaled arrays restored bit for bit after it."""
    return _masses_times(st, slice(None), 1.0 / st.body_mass_scale)


def _held_by_others(sim, allowed: np.ndarray, cache: dict) -> float:
    """The largest omega^2 of the scene with the ``allowed`` bodies (as good as)
    immovable: the limit that scaling them cannot lift."""
    with _masses_times(sim.state, allowed, 1e12):
        w = _body_modes(sim, cache=cache)
    return float(w.max()) if w.size else 0.0


def apply(sim) -> None:
    """Scale the bodies of ``sim.mass_scaling.groups`` that are faster than the target
    (module doc).  A body's factor only grows: one scaled for an earlier target keeps
    its factor, and a restored checkpoint's factors stay as they were."""
    ms = sim.mass_scaling
    st = sim.state
    cache: dict = {}  # the laws' stiffnesses: the radii stay, only masses change here
    with real_masses(st):
        w_real = _body_modes(sim, cache=cache)
    top = float(w_real.max()) if w_real.size else 0.0
    if not top > 0.0 or ms.time_step_gain == 1.0:
        return
    lead = st.body_start[:-1]
    free = (st.fixed_dof & 0b000111) == 0
    allowed = free & (np.isin(st.group[lead], ms.groups) if ms.groups is not None else True)
    # omega^2 that the scaled bodies may keep: the gain's, or what the bodies that may not
    # be scaled (and the bonds between them) hold anyway, whichever is higher: a body is
    # never made heavier than lengthens the step
    g2 = ms.time_step_gain**2
    target = max(top / g2, _held_by_others(sim, np.flatnonzero(allowed), cache))
    for _ in range(ROUNDS):
        w, o = _body_modes(sim, cache=cache), _body_modes(sim, True, cache)
        room = g2 / st.body_mass_scale  # a body is never made more than g^2 times heavier
        # a body whose own share is at least half its mode (a wall, an equal partner):
        # scaled by w / target (exact for both); one whose partner dominates waits for the
        # partner (scaling it would barely move the mode)
        lead_share = allowed & (w > target) & (o >= 0.5 * w) & (room > 1.0 + 1e-12)
        fast = np.flatnonzero(lead_share)
        if not len(fast):
            # what is left is held by partners that may not be scaled: each body's own
            # share brought under what they leave, w' = o / f + (w - o) <= target
            rest = np.flatnonzero(allowed & (w > target * MARGIN) & (room > 1.0 + 1e-12))
            spare = target - (w[rest] - o[rest])
            f = np.where(spare > 0.0, o[rest] / np.where(spare > 0.0, spare, 1.0), np.inf)
            f = np.minimum(f * MARGIN, room[rest])
            if len(rest):
                _rescale(st, rest, np.maximum(f, 1.0))
            break
        _rescale(st, fast, np.minimum(w[fast] / target * MARGIN, room[fast]))


def report(sim) -> dict[str, float]:
    """What the scaling did: ``added_mass_fraction`` (added mass over the real mass of
    the scaled groups), ``bodies`` scaled, ``max_factor``, ``time_step_gain`` reached
    (the critical step now over the one with real masses) [-]."""
    ms = sim.mass_scaling
    st = sim.state
    if ms is None:
        return {}
    lead = st.body_start[:-1]
    sel = np.isin(st.group[lead], ms.groups) if ms.groups is not None else np.ones(st.n_bodies, bool)
    real = st.body_mass / st.body_mass_scale
    added = float(np.sum(st.body_mass[sel] - real[sel]))
    cache: dict = {}
    w_now = float(_body_modes(sim, cache=cache).max())
    with real_masses(st):
        w_real = float(_body_modes(sim, cache=cache).max())
    return {"added_mass_fraction": added / float(np.sum(real[sel])) if sel.any() else 0.0,
            "bodies": float(np.sum(st.body_mass_scale != 1.0)),
            "max_factor": float(st.body_mass_scale.max()),
            "time_step_gain": math.sqrt(w_real / w_now) if w_now > 0 else 1.0}
