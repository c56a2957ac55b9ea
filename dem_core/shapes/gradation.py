"""Particle size distributions (gradations) for placing clumps.

A gradation is a sieve curve: sizes [m] and the mass fraction passing each size (0..1),
the form laboratories report.  The size of a clast is its *equivalent diameter* (the
diameter of the sphere of the same volume), as PFC's clump distribution uses, so the
volume of a clast of size d is pi d^3 / 6 whatever its shape.

``arema_no3()`` is the paper's gradation (section 2.1, Fig. 2): AREMA No. 3 (nominal 2" to
1").  The AREMA band (percent passing by mass) is 2 1/2" (63.5 mm) 100, 2" (50.8 mm)
95-100, 1 1/2" (38.1 mm) 35-70, 1" (25.4 mm) 0-15, 1/2" (12.7 mm) 0-5.  The model curve
takes the band midpoints, with the largest clast at 50 mm as in the paper (the top 2.5 % of
the band between 2" and 2 1/2" is folded into the 50 mm size), and 0 % passing at 9.5 mm
(3/8"), where the band gives no row: an assumption, stated here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Gradation:
    """Sieve curve: ``sizes`` [m] ascending, ``passing`` mass fractions (0..1) ascending,
    ending at 1 (the largest size passes everything)."""

    sizes: tuple[float, ...]
    passing: tuple[float, ...]
    name: str = "custom"

    def __post_init__(self):
        s = np.asarray(self.sizes, float)
        p = np.asarray(self.passing, float)
        if s.ndim != 1 or len(s) < 2 or len(s) != len(p):
            raise ValueError("gradation: give at least two sizes [m] and as many passing "
                             "fractions")
        if np.any(s <= 0) or np.any(np.diff(s) <= 0):
            raise ValueError("gradation.sizes must be > 0 [m] and strictly increasing")
        if np.any(s > 2.0):
            raise ValueError("gradation.sizes are in metres: a size above 2 m looks like "
                             "millimetres (write 0.05 for 50 mm)")
        if np.any(np.diff(p) < 0) or p[0] < 0 or abs(p[-1] - 1.0) > 1e-9:
            raise ValueError("gradation.passing must rise from >= 0 to 1 (fractions, not "
                             "percent: 0.5 for 50 %)")

    def passing_at(self, d) -> np.ndarray:
        """Mass fraction passing size d [m] (linear in log size between sieves)."""
        return np.interp(np.log(d), np.log(self.sizes), self.passing)


def arema_no3(max_size: float = 0.05) -> Gradation:
    """The paper's AREMA No. 3 model curve (module docstring), scaled so that the largest
    clast is ``max_size`` [m] (50 mm)."""
    inch = 0.0254
    sizes = np.array([0.375 * inch, 0.5 * inch, 1.0 * inch, 1.5 * inch, 0.05])
    passing = (0.0, 0.025, 0.075, 0.525, 1.0)
    return Gradation(tuple(sizes * max_size / 0.05), passing, "arema_no3")


def sample_sizes(gradation: Gradation, solid_volume: float, seed: int = 0) -> np.ndarray:
    """Equivalent diameters [m] of clasts whose volumes add up to ``solid_volume`` [m^3]
    with mass fractions following the gradation.

    Each new clast goes to the size class (between consecutive sieves) furthest below its
    share of the volume placed so far plus the clast, and its size is drawn uniformly in
    that class; this keeps every sieve's passing fraction close to the curve even for a
    few hundred clasts.  Stops once the volume is reached (the last clast may exceed it by
    at most its own volume).  Returned largest first (the order of placement)."""
    if not solid_volume > 0:
        raise ValueError("solid_volume must be > 0 [m^3]")
    rng = np.random.default_rng(seed)
    s = np.asarray(gradation.sizes)
    w = np.diff(np.asarray(gradation.passing))
    classes = np.flatnonzero(w > 0)
    placed = np.zeros(len(w))
    out = []
    total = 0.0
    while total < solid_volume:
        # expected share of each class, given what is placed
        deficit = w[classes] * max(total, solid_volume * 1e-3) - placed[classes]
        c = classes[int(np.argmax(deficit / w[classes]))]
        d = rng.uniform(s[c], s[c + 1])
        v = np.pi * d**3 / 6.0
        out.append(d)
        placed[c] += v
        total += v
    return np.sort(np.asarray(out))[::-1]


def sieve_curve(sizes, gradation: Gradation) -> np.ndarray:
    """Mass fraction of clasts of equivalent diameters ``sizes`` [m] passing each sieve of
    ``gradation`` (to compare a sample with its curve)."""
    d = np.asarray(sizes, float)
    v = d**3
    return np.array([v[d <= x].sum() / v.sum() for x in gradation.sizes])
