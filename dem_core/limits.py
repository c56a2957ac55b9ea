"""Limits on input values that catch a unit slip (millimetres written as metres, g/cm^3
for kg/m^3) or a count that cannot fit in memory; one place for the scenario schema,
particle files and plugins."""

from __future__ import annotations

import os

#: largest particle radius (or clump size) accepted [m]: a rock block, not a millimetre
#: value written as metres
RADIUS_LIMIT = 2.0
#: largest gravity accepted [m/s^2] (a centrifuge at 1000 g)
GRAVITY_LIMIT = 1.0e4
#: largest initial speed accepted [m/s]
SPEED_LIMIT = 1.0e3


#: smallest particle radius accepted [m] (a micrometre: below, a value in other units)
RADIUS_MIN = 1e-6


#: coordinates farther than this from the origin are refused [m] (a lab specimen is under
#: a metre; a file written in millimetres is the usual reason)
COORDINATE_LIMIT = 100.0
#: memory of one particle with its share of contact tables and broad phase [bytes]
#: (measured: ~0.9 kB per sphere of a dense packing, benchmarks/p1_gravity_packing.py)
BYTES_PER_PARTICLE = 1200


def check_coordinates(v, key: str):
    """Refuse coordinates beyond :data:`COORDINATE_LIMIT` (millimetres written as metres)."""
    import numpy as np

    a = np.abs(np.asarray(v, dtype=float))
    if a.size and a.max() > COORDINATE_LIMIT:
        raise ValueError(f"{key}: {a.max():g} m is more than {COORDINATE_LIMIT:g} m from the "
                         "origin: scenarios are in SI units (metres); if you meant "
                         f"millimetres divide by 1000")
    return v


def physical_memory() -> int:
    """Bytes of memory of this machine (0 when unknown)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 0


def check_particle_count(n: float, what: str) -> None:
    """Refuse a scene whose particles alone would not fit in this machine's memory."""
    need = float(n) * BYTES_PER_PARTICLE
    have = physical_memory()
    if have and need > 0.8 * have:
        raise ValueError(f"{what}: {n:.3g} particles need about {need / 2**30:.3g} GiB, more than "
                         f"this machine's {have / 2**30:.3g} GiB: is a length in millimetres, "
                         "or a count too large?")
