"""Restitution of normal dashpots: the damping that gives a requested coefficient of
restitution e, for a linear spring (``linear_elastic``) and a Hertzian one
(``hertz_mindlin``), with the normal force either free to pull as an impact ends
(``full``) or held at or above zero (``no_tension``: the bodies part when the force
reaches zero, before the overlap does).  Contact laws call these once, at set-up.
"""

from __future__ import annotations

import math
from functools import lru_cache


def _invert(e_of, e: float, lo: float) -> float:
    """The damping x with e_of(x) = e, for e_of falling towards 0 and above e at ``lo``
    (the full dashpot's damping: holding the force at or above zero needs more)."""
    from scipy.optimize import brentq

    hi = 2.0 * lo
    while e_of(hi) > e:
        hi *= 2.0
    return float(brentq(lambda x: e_of(x) - e, lo, hi, xtol=1e-15, rtol=1e-12))


def linear_damping_ratio(restitution: float, dashpot: str) -> float:
    """zeta [-] of a linear spring-dashpot (``c = 2 zeta sqrt(k m*)``) whose impact
    rebounds at ``restitution`` e; ``dashpot`` ``full`` or ``no_tension``."""
    if restitution >= 1.0:
        return 0.0
    le = math.log(restitution)
    full = -le / math.sqrt(math.pi**2 + le * le)
    return full if dashpot == "full" else _invert(no_tension_restitution, restitution, full)


def no_tension_restitution(zeta: float) -> float:
    """Restitution e [-] of a linear spring-dashpot impact whose normal force is held
    at or above zero, for the damping ratio ``zeta`` [-] (the bodies part when
    ``k u + c du/dt`` reaches zero; time in units of 1/omega)::

        zeta < 1: s = sqrt(1 - zeta^2), phi = atan2(2 zeta s, 2 zeta^2 - 1),
                  e = exp(-zeta phi / s)
        zeta = 1: e = exp(-2)
        zeta > 1: b = sqrt(zeta^2 - 1), r_1,2 = -zeta +- b, a = 2 zeta^2 - 1,
                  t* = ln((a + 2 zeta b) / (a - 2 zeta b)) / (2 b),
                  e = -(r_1 exp(r_1 t*) - r_2 exp(r_2 t*)) / (r_1 - r_2)

    e falls from 1 to 0 (e ~ 1 / (4 zeta^2) as zeta grows): every e in (0, 1] has a zeta.
    """
    z = float(zeta)
    if z <= 0.0:
        return 1.0
    if abs(z - 1.0) < 1e-9:
        return math.exp(-2.0)
    if z < 1.0:
        s = math.sqrt(1.0 - z * z)
        return math.exp(-z * math.atan2(2.0 * z * s, 2.0 * z * z - 1.0) / s)
    b = math.sqrt(z * z - 1.0)
    r1, r2 = -z + b, -z - b
    a = 2.0 * z * z - 1.0
    # a - 2 zeta b = 1 / (a + 2 zeta b): no cancellation at large zeta
    ts = math.log((a + 2.0 * z * b) ** 2) / (2.0 * b)
    return -(r1 * math.exp(r1 * ts) - r2 * math.exp(r2 * ts)) / (r1 - r2)


def hertz_restitution(g: float, no_tension: bool) -> float:
    """Restitution e [-] of a Hertzian impact with the dashpot ``c sqrt(S m*)`` of
    ``hertz_mindlin`` (S = dF/dd the normal stiffness), in its dimensionless form
    ``u'' = -u^(3/2) - g u^(1/4) u'`` from u = 0, u' = 1 (``g = sqrt(3/2) c``; e does not
    depend on the impact speed); the impact ends where u returns to 0 (``full``) or where
    the force ``u^(3/2) + g u^(1/4) u'`` reaches 0 (``no_tension``).  Integrated with
    scipy's RK45 to a relative 1e-10."""
    if g <= 0.0:
        return 1.0
    from scipy.integrate import solve_ivp

    def rhs(t, y):
        u = max(y[0], 0.0)
        return [y[1], -u**1.5 - g * u**0.25 * y[1]]

    def end(t, y):
        u = max(y[0], 0.0)
        return u**1.5 + g * u**0.25 * y[1] if no_tension else y[0]

    end.terminal, end.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 1e3), [0.0, 1.0], events=end, rtol=1e-10, atol=1e-13,
                    first_step=1e-6)
    if not sol.t_events[0].size:  # an overdamped impact that never parts: e -> 0
        return 0.0
    return max(-float(sol.y_events[0][0][1]), 0.0)


@lru_cache(maxsize=64)
def hertz_damping(restitution: float, dashpot: str) -> float:
    """The coefficient c [-] of ``hertz_mindlin``'s dashpot ``c sqrt(S m*)`` for the
    requested e: ``full`` as LIGGGHTS's ``hertz`` sets it, ``c = -2 sqrt(5/6) beta``,
    ``beta = ln e / sqrt(ln^2 e + pi^2)``; ``no_tension`` from :func:`hertz_restitution`
    inverted (e = 0.5: 0.466 against 0.393; the full one is exact for this law, the
    integration confirms it to 1e-8)."""
    if restitution >= 1.0:
        return 0.0
    le = math.log(restitution)
    full = -2.0 * math.sqrt(5.0 / 6.0) * le / math.sqrt(le * le + math.pi**2)
    if dashpot == "full":
        return full
    return _invert(lambda c: hertz_restitution(math.sqrt(1.5) * c, True), restitution, full)
