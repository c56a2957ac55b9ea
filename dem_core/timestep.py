"""Time-step selection of :class:`dem_core.Simulation`: the critical step of the
stiffest contact the scene can form, and the step a scene runs with."""

from __future__ import annotations

import math
import warnings

import numpy as np


class TimeStepTooLarge(ValueError):
    """An explicit time step exceeds the critical estimate."""


def damping_factor(model, row) -> float:
    """sqrt(1 + zeta^2) - zeta of a contact model's dashpot (1 without one)."""
    fn = getattr(model, "damping_ratio", None)
    zeta = float(fn(row)) if fn is not None else 0.0
    return math.sqrt(1.0 + zeta * zeta) - zeta if zeta > 0.0 else 1.0


def accuracy_fraction(model, row) -> float:
    """A contact model's requested accuracy as a largest fraction of 2/omega_n (inf)."""
    fn = getattr(model, "accuracy_fraction", None)
    return float(fn(row)) if fn is not None else math.inf


def critical_time_step(sim) -> float:
    """See :func:`time_step_limits` (its first value)."""
    return time_step_limits(sim)[0]


def time_step_limits(sim) -> tuple[float, float]:
    """Critical time step 2/omega_max [s] of the stiffest single contact the scene can
    form, from masses, inertias and each model's normal, tangential and moment
    stiffness.  The modes: normal ``k_n (1/m_i + 1/m_j)``; sticking tangential with
    rotation ``k_t (1/m_i + 1/m_j + l_i^2/I_i + l_j^2/I_j)`` (for a sphere on a wall
    this is 3.5 k_t/m, faster than the normal mode when kr < 3.5); bending/twisting
    ``k_bend (1/I_i + 1/I_j)``.  A viscous dashpot of critical-damping ratio zeta
    (a model's optional ``damping_ratio(row)``) lowers the stability limit of the
    explicit step to ``2/omega (sqrt(1 + zeta^2) - zeta)`` (the central-difference
    bound with damping): 0.70 x at zeta = 0.36, 0.62 x at zeta = 0.50 (restitution 0.3
    of a full and of a no-tension linear dashpot), 0.10 x at zeta = 4.8 (restitution 0.01,
    no tension: an overdamped contact).  A dense packing has several contacts per body: choose
    ``safety_factor`` accordingly (0.25 by default).

    Returns (critical [s], accuracy [s]): the second is the largest step that keeps the
    accuracy a contact law was asked for (``accuracy_fraction(row)`` x 2/omega_n of its
    stiffest normal mode; inf when none was asked), which an automatic step respects."""
    st = sim.state
    inv_m = st.inv_mass
    body = st.body
    I_min = st.body_inertia.min(axis=1)[body]
    rot_free = (st.fixed_dof[body] & 0b111000) == 0
    inv_I = np.where(rot_free, 1.0 / I_min, 0.0)
    arm = np.linalg.norm(st.offset, axis=1) + st.radius
    omega2 = 0.0
    accuracy = math.inf
    groups_present = np.unique(st.group)
    for b in sim.interactions.bindings:
        for g1 in groups_present:
            sel = np.flatnonzero(st.group == g1)
            for g2 in range(sim.n_groups):
                if sim.model_of[g1, g2] != b.model_id:
                    continue
                row = b.table[g1, g2]
                partner_sel = np.flatnonzero(st.group == g2)
                # a particle pair needs two different bodies
                if len(np.unique(body[partner_sel])) > (1 if g1 == g2 else 0):
                    q = partner_sel[np.argmax(inv_m[partner_sel] + arm[partner_sel]**2 * inv_I[partner_sel])]
                    partners = [(st.radius[q], inv_m[q], arm[q] ** 2 * inv_I[q], inv_I[q])]
                else:
                    partners = []
                if np.any((sim.wall_group == g2) & (sim.wall_kind >= 0)):
                    partners.append((None, 0.0, 0.0, 0.0))
                damp = damping_factor(b.model, row) ** 2
                frac = accuracy_fraction(b.model, row)
                # the law's stiffness once per distinct radius of g1, the modes vectorised
                # over its particles (a clump specimen has about one radius per pebble)
                r_u, idx = np.unique(st.radius[sel], return_inverse=True)
                for rj, imj, lj2, iIj in partners:
                    rj_ = None if rj is None else float(rj)
                    k = np.array([b.model.stiffness(row, float(ri), rj_) for ri in r_u],
                                 dtype=np.float64)[idx]
                    w_n = k[:, 0] * (inv_m[sel] + imj)
                    w_t = k[:, 1] * (inv_m[sel] + imj + arm[sel] ** 2 * inv_I[sel] + lj2)
                    w_r = np.maximum(k[:, 2], k[:, 3]) * (inv_I[sel] + iIj)
                    omega2 = max(omega2, float(np.max(np.maximum(np.maximum(w_n, w_t), w_r)))
                                 / damp)
                    if math.isfinite(frac) and w_n.size and float(w_n.max()) > 0.0:
                        accuracy = min(accuracy, frac * 2.0 / math.sqrt(float(w_n.max())))
    for bs in sim.interactions.bonds:
        row = bs.row
        i, j = bs.pairs[:, 0], bs.pairs[:, 1]
        damp = damping_factor(bs.model, row) ** 2
        for ri in np.unique(st.radius[i]):
            kn_, ks_, kb_, kt_ = bs.model.stiffness(row, float(ri), float(ri))
            w = np.maximum(kn_ * (inv_m[i] + inv_m[j]),
                           ks_ * (inv_m[i] + inv_m[j] + arm[i] ** 2 * inv_I[i] + arm[j] ** 2 * inv_I[j]))
            w = np.maximum(w, max(kb_, kt_) * (inv_I[i] + inv_I[j]))
            omega2 = max(omega2, float(w.max()) / damp)
    return (2.0 / math.sqrt(omega2) if omega2 > 0 else math.inf), accuracy


def choose_time_step(sim) -> float:
    """The time step of a scene being prepared: ``safety_factor`` x critical (and no
    more than a contact law's accuracy asks), or the requested one, refused above the
    critical step unless forced and warned of above the accuracy limit."""
    crit, accuracy = time_step_limits(sim)
    sim.dt_critical = crit
    if sim.requested_dt is None:
        if not math.isfinite(crit):
            raise TimeStepTooLarge("no stiffness in the scene to derive a time step from: give dt [s]")
        return min(sim.safety_factor * crit, accuracy)
    dt = float(sim.requested_dt)
    if dt > accuracy:
        warnings.warn(f"time step {dt:.4g} s is above {accuracy:.4g} s, the step that keeps the "
                      "accuracy a contact law was asked for (restitution_tolerance); the "
                      "automatic time step (dt: auto) respects it", stacklevel=2)
    if not dt > 0:
        raise TimeStepTooLarge(f"time step must be > 0 [s], got {dt}")
    if dt > crit and not sim.force_time_step:
        raise TimeStepTooLarge(
            f"time step {dt:.4g} s is above the critical time step {crit:.4g} s "
            f"(2/omega_max of the stiffest contact; ratio {dt / crit:.3g}); use dt <= "
            f"{sim.safety_factor * crit:.4g} s (safety factor {sim.safety_factor}), "
            f"or force it (force_time_step=True) to study instability")
    return dt


def recheck_time_step(sim) -> None:
    """After the scene changed (particles, bonds or stiffer contacts added): a new
    critical step; an automatic time step follows it down, an explicit one above it is
    refused (:class:`TimeStepTooLarge`)."""
    crit, accuracy = time_step_limits(sim)
    sim.dt_critical = crit
    if sim.requested_dt is None:
        sim.dt = min(sim.dt, sim.safety_factor * crit, accuracy)
    elif sim.dt > crit and not sim.force_time_step:
        raise TimeStepTooLarge(
            f"time step {sim.dt:.4g} s is above the critical time step {crit:.4g} s of the "
            "scene with what was added; use a smaller dt")
