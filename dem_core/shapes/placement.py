"""Placing clumps without overlap in a container (issue 4, item 7): the first step of the
paper's layer-by-layer sample preparation (section 3.4, step 1: "non-overlapping clasts
are randomly generated in the rigid cylindrical container"; compaction comes with the
triaxial protocol).

Random sequential addition at the pebble level: clumps are placed largest first; each
try draws a uniformly random orientation (a normalised 4-D Gaussian quaternion) and a
uniformly random centre in the container, and is accepted when every pebble lies wholly
inside the container and overlaps no pebble already placed (checked on a cell grid).
One numba kernel does the whole loop; it is seeded, so a placement is reproducible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dem_core.config import jit

BOX = 0
CYLINDER = 1


@dataclass
class Placement:
    """Result of :func:`place_clumps`: for each placed clump its template index, scale
    (size / template size), centre of mass [m] and orientation (w, x, y, z)."""

    template: np.ndarray
    scale: np.ndarray
    position: np.ndarray
    orientation: np.ndarray
    requested: int

    @property
    def n_placed(self) -> int:
        return int(self.position.shape[0])


#: largest grid of the placement (8 bytes a cell)
MAX_CELLS = 2e8


def place_clumps(templates, sizes, container: dict, seed: int = 0, attempts: int = 2000,
                 template_choice=None) -> Placement:
    """Place clumps of equivalent diameters ``sizes`` [m] (placed in the order given: pass
    them largest first) in ``container``.

    templates: list of :class:`~dem_core.shapes.clump.ClumpTemplate`; each clump gets
    ``template_choice[k]`` (default: seeded uniform choice) scaled to its size.
    container: ``{"shape": "box", "box_min": (x, y, z), "box_max": (x, y, z)}`` or
    ``{"shape": "cylinder", "center": (x, y), "radius": R, "z_min": z0, "z_max": z1}`` [m].
    Stops at the first clump that finds no room in ``attempts`` tries (``n_placed`` says
    how many were placed)."""
    sizes = np.asarray(sizes, dtype=np.float64)
    nt = len(templates)
    if nt == 0:
        raise ValueError("place_clumps needs at least one template")
    rng = np.random.default_rng(seed)
    choice = (rng.integers(0, nt, len(sizes)) if template_choice is None
              else np.asarray(template_choice, dtype=np.int64))
    start = np.zeros(nt + 1, dtype=np.int64)
    start[1:] = np.cumsum([t.n_pebbles for t in templates])
    offset = np.concatenate([t.position for t in templates]).astype(np.float64)
    radius = np.concatenate([t.radius for t in templates]).astype(np.float64)
    d_eq = np.array([t.equivalent_diameter for t in templates])
    scale = sizes / d_eq[choice]
    if container["shape"] == "box":
        kind, lo, hi = BOX, np.asarray(container["box_min"], float), np.asarray(container["box_max"], float)
        cx = cy = rc = 0.0
    elif container["shape"] == "cylinder":
        kind = CYLINDER
        (cx, cy), rc = container["center"], float(container["radius"])
        lo = np.array([cx - rc, cy - rc, container["z_min"]], float)
        hi = np.array([cx + rc, cy + rc, container["z_max"]], float)
    else:
        raise ValueError(f"container shape must be 'box' or 'cylinder', got {container['shape']!r}")
    if len(sizes):
        rmax = max(float(np.max(t.radius)) * float(np.max(scale[choice == k], initial=0.0))
                   for k, t in enumerate(templates))
        cells = float(np.prod(np.maximum(1.0, np.ceil((hi - lo) / (2.0 * rmax)))))
        if cells > MAX_CELLS:
            raise ValueError(f"the container is {cells:.3g} cells of the largest pebble's "
                             f"diameter ({2 * rmax:.3g} m), more than {MAX_CELLS:.0e}: far too "
                             "large for these clumps (a container in millimetres?), or the "
                             "clumps far too small for it")
    pos, quat, n = _place(start, offset, radius, choice, scale, kind, lo, hi, float(cx),
                          float(cy), float(rc), int(seed), int(attempts))
    return Placement(choice[:n].copy(), scale[:n].copy(), pos[:n].copy(), quat[:n].copy(),
                     len(sizes))


@jit(inline="always")
def _rotation(w, x, y, z):
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


@jit
def _place(start, offset, radius, choice, scale, kind, lo, hi, cx, cy, rc, seed, attempts):
    np.random.seed(seed)
    nc = choice.shape[0]
    n_peb = 0
    rmax = 0.0
    for k in range(nc):
        t = choice[k]
        n_peb += start[t + 1] - start[t]
        for p in range(start[t], start[t + 1]):
            rmax = max(rmax, radius[p] * scale[k])
    cell = 2.0 * rmax
    dims = np.empty(3, dtype=np.int64)
    for d in range(3):
        dims[d] = max(1, int(math.ceil((hi[d] - lo[d]) / cell)))
    head = np.full(dims[0] * dims[1] * dims[2], -1, dtype=np.int64)
    nxt = np.empty(n_peb, dtype=np.int64)
    ppos = np.empty((n_peb, 3))
    prad = np.empty(n_peb)
    out_pos = np.zeros((nc, 3))
    out_q = np.zeros((nc, 4))
    maxn = 1
    for t in range(start.shape[0] - 1):
        maxn = max(maxn, start[t + 1] - start[t])
    trial = np.empty((maxn, 3))
    m = 0  # pebbles stored
    for k in range(nc):
        t = choice[k]
        s = scale[k]
        a, b = start[t], start[t + 1]
        ok = False
        for _ in range(attempts):
            qw = np.random.normal()
            qx = np.random.normal()
            qy = np.random.normal()
            qz = np.random.normal()
            qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw /= qn
            qx /= qn
            qy /= qn
            qz /= qn
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(qw, qx, qy, qz)
            if kind == CYLINDER:
                rr = rc * math.sqrt(np.random.random())
                th = 2.0 * math.pi * np.random.random()
                X = cx + rr * math.cos(th)
                Y = cy + rr * math.sin(th)
            else:
                X = lo[0] + (hi[0] - lo[0]) * np.random.random()
                Y = lo[1] + (hi[1] - lo[1]) * np.random.random()
            Z = lo[2] + (hi[2] - lo[2]) * np.random.random()
            ok = True
            for p in range(a, b):
                ox = offset[p, 0] * s
                oy = offset[p, 1] * s
                oz = offset[p, 2] * s
                x = X + r00 * ox + r01 * oy + r02 * oz
                y = Y + r10 * ox + r11 * oy + r12 * oz
                z = Z + r20 * ox + r21 * oy + r22 * oz
                r = radius[p] * s
                if z - r < lo[2] or z + r > hi[2]:
                    ok = False
                    break
                if kind == CYLINDER:
                    if math.sqrt((x - cx) ** 2 + (y - cy) ** 2) + r > rc:
                        ok = False
                        break
                elif x - r < lo[0] or x + r > hi[0] or y - r < lo[1] or y + r > hi[1]:
                    ok = False
                    break
                trial[p - a, 0] = x
                trial[p - a, 1] = y
                trial[p - a, 2] = z
                ix = min(dims[0] - 1, int((x - lo[0]) / cell))
                iy = min(dims[1] - 1, int((y - lo[1]) / cell))
                iz = min(dims[2] - 1, int((z - lo[2]) / cell))
                for i in range(max(0, ix - 1), min(dims[0], ix + 2)):
                    for j in range(max(0, iy - 1), min(dims[1], iy + 2)):
                        for l in range(max(0, iz - 1), min(dims[2], iz + 2)):
                            q = head[(i * dims[1] + j) * dims[2] + l]
                            while q >= 0:
                                dx = ppos[q, 0] - x
                                dy = ppos[q, 1] - y
                                dz = ppos[q, 2] - z
                                rs = prad[q] + r
                                if dx * dx + dy * dy + dz * dz < rs * rs:
                                    ok = False
                                    break
                                q = nxt[q]
                            if not ok:
                                break
                        if not ok:
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                for p in range(a, b):
                    x = trial[p - a, 0]
                    y = trial[p - a, 1]
                    z = trial[p - a, 2]
                    ppos[m, 0] = x
                    ppos[m, 1] = y
                    ppos[m, 2] = z
                    prad[m] = radius[p] * s
                    ix = min(dims[0] - 1, int((x - lo[0]) / cell))
                    iy = min(dims[1] - 1, int((y - lo[1]) / cell))
                    iz = min(dims[2] - 1, int((z - lo[2]) / cell))
                    c = (ix * dims[1] + iy) * dims[2] + iz
                    nxt[m] = head[c]
                    head[c] = m
                    m += 1
                out_pos[k, 0] = X
                out_pos[k, 1] = Y
                out_pos[k, 2] = Z
                out_q[k, 0] = qw
                out_q[k, 1] = qx
                out_q[k, 2] = qy
                out_q[k, 3] = qz
                break
        if not ok:
            return out_pos, out_q, k
    return out_pos, out_q, nc


def add_placement(builder, templates, placement: Placement, density: float, group: int = 0,
                  velocity=(0.0, 0.0, 0.0)) -> int:
    """Add the placed clumps to a :class:`dem_core.state.SceneBuilder`: each its template
    scaled, mass and inertia from ``density`` [kg/m^3] over the template's mesh volume;
    returns the pebbles added."""
    n = 0
    v = np.asarray(velocity, dtype=float)[None]
    for t_idx, s, x, q in zip(placement.template, placement.scale, placement.position,
                              placement.orientation, strict=True):
        t = templates[t_idx]
        builder.add_bodies(x[None], q[None], t.position * s, t.radius * s,
                           mass=density * t.volume * s**3,
                           principal_inertia=density * np.asarray(t.principal_inertia_per_density) * s**5,
                           group=group, velocity=v, volume=t.volume * s**3)
        n += t.n_pebbles
    return n
