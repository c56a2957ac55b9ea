"""Particle files: text tables of sphere centres (and radii) [m].

One sphere per line, ``x y z`` or ``x y z r`` (spaces, tabs or commas between the
values), ``#`` starts a comment.  Every line is checked: the same number of values as
the first, each a finite number, radii > 0; an error names the file and the line.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from dem_core.errors import InputError


class ParticleTable(NamedTuple):
    position: np.ndarray  # (n, 3) [m]
    radius: np.ndarray  # (n,) [m]
    line: np.ndarray  # (n,) the file's line of each sphere (1-based)


def read_particle_file(path: str | Path, radius: float | None = None,
                       where: str = "") -> ParticleTable:
    """The spheres of a particle file (positions [m], radii [m], line numbers).

    ``radius``: the radius of every sphere when the file has 3 columns; ``where``: the
    scenario key that names the file (for the messages)."""
    from dem_core.limits import COORDINATE_LIMIT, check_particle_count
    from dem_core.scenario.loader import ScenarioError, check_regular_file, decode_text

    p = Path(path)
    key = f" ({where})" if where else ""
    try:
        check_regular_file(p, "particle", "lines of x y z [r] in m")
    except ScenarioError as exc:
        raise InputError(f"{exc}{key} (paths are relative to the scenario file)") from None
    try:
        text = decode_text(p.read_bytes(), str(p), "particle", "lines of x y z [r] in m")
    except OSError as exc:
        raise InputError(f"{p}{key}: cannot read the particle file ({exc.strerror or exc})") from None
    rows: list[list[float]] = []
    lines: list[int] = []
    width = 0
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].replace(",", " ").strip()
        if not line:
            continue
        fields = line.split()
        if not width:
            width = len(fields)
            if width not in (3, 4):
                raise InputError(f"{p}:{number}: {width} values; a particle file has 3 (x y z) or "
                                 "4 (x y z r) values per line [m]")
        elif len(fields) != width:
            raise InputError(f"{p}:{number}: {len(fields)} values, but the file's first line has "
                             f"{width} ({'x y z r' if width == 4 else 'x y z'}): every line the same")
        values = []
        for text_value in fields:
            try:
                v = float(text_value)
            except ValueError:
                raise InputError(f"{p}:{number}: {text_value!r} is not a number") from None
            if not math.isfinite(v):
                raise InputError(f"{p}:{number}: {text_value!r}: every value must be a finite number")
            values.append(v)
        rows.append(values)
        lines.append(number)
    if not rows:
        raise InputError(f"{p}{key}: no particle lines (x y z or x y z r [m], one sphere per line)")
    check_particle_count(len(rows), str(p))
    table = np.asarray(rows, dtype=np.float64)
    if width == 3:
        if radius is None:
            raise InputError(f"{p}{key}: the file has x y z only; give 'radius' [m] in the scenario")
        rad = np.full(len(table), float(radius))
    else:
        rad = table[:, 3].copy()
        bad = np.flatnonzero(rad <= 0.0)
        if len(bad):
            raise InputError(f"{p}:{lines[bad[0]]}: radius {rad[bad[0]]:g} must be > 0 [m]")
        big = np.flatnonzero(rad > 5.0)
        if len(big):
            raise InputError(f"{p}:{lines[big[0]]}: radius {rad[big[0]]:g} m is larger than 5 m: "
                             "particle files are in metres; millimetres divided by 1000?")
    far = np.flatnonzero(np.abs(table[:, :3]).max(axis=1) > COORDINATE_LIMIT)
    if len(far):
        raise InputError(f"{p}:{lines[far[0]]}: {np.abs(table[far[0], :3]).max():g} m is more than "
                         f"{COORDINATE_LIMIT:g} m from the origin: particle files are in metres; "
                         "millimetres divided by 1000?")
    return ParticleTable(np.ascontiguousarray(table[:, :3]), rad, np.asarray(lines, dtype=np.int64))
