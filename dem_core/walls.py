"""The rigid walls of a scene as flat arrays (one row per wall), and what the contact
kernels add up on them each step."""

from __future__ import annotations

import math

import numpy as np

from dem_core.kernels.pairs import WallView
from dem_core.kernels.walls import KIND_NAMES

#: per-wall geometry and motion, in the order of :class:`~dem_core.kernels.pairs.WallView`
GEOMETRY = ("kind", "point", "axis", "radius", "extent", "velocity", "radius_rate", "group")
#: per-wall resultants of the last step, reduced by ``finish_step``
RESULTANTS = ("force", "stiffness", "normal_force", "displacement")


class WallSet:
    """Every wall of a scene.

    Arrays (row w is wall w; a removed wall keeps its row with ``kind`` -1, so the
    indices of the others stay valid): ``kind`` (int32, see
    :data:`dem_core.kernels.walls.KIND_NAMES`), ``point`` [m] (n, 3), ``axis`` (unit)
    (n, 3), ``radius`` [m] (a cylinder's; negative for a solid core with the particles
    outside), ``extent`` [m] (a disk's radius, a cylinder's half length; inf when
    unbounded), ``velocity`` [m/s] (n, 3), ``radius_rate`` [m/s], ``group`` (int32).
    Resultants of the last step: ``force`` [N] (n, 3) on the wall, ``stiffness`` [N/m]
    (the sum of its contacts' normal stiffness), ``normal_force`` [N] (the sum of its
    contacts' normal forces), ``displacement`` [m] since the last neighbour build.
    ``force_buf`` and ``stiffness_buf`` are the kernels' per-thread sums.
    """

    def __init__(self, threads: int):
        self.threads = int(threads)
        self.kind = np.zeros(0, dtype=np.int32)
        self.point = np.zeros((0, 3))
        self.axis = np.zeros((0, 3))
        self.radius = np.zeros(0)
        self.extent = np.zeros(0)
        self.velocity = np.zeros((0, 3))
        self.radius_rate = np.zeros(0)
        self.group = np.zeros(0, dtype=np.int32)
        #: counts additions and removals: what reads the set of walls caches on it
        self.revision = 0
        self.allocate()

    @property
    def n(self) -> int:
        """Number of wall rows (removed walls included)."""
        return int(self.kind.shape[0])

    def add(self, kind: str, point, axis, radius: float = 0.0, extent: float = math.inf,
            group: int = 0, velocity=(0.0, 0.0, 0.0), radius_rate: float = 0.0,
            outside: bool = False) -> int:
        """Append a wall after checking it (see :meth:`dem_core.Simulation.add_wall`);
        returns its index.  The resultant buffers are re-allocated (zero)."""
        if kind not in KIND_NAMES:
            raise ValueError(f"wall kind must be one of {sorted(KIND_NAMES)}, got {kind!r}")
        axis = np.asarray(axis, dtype=np.float64).reshape(3)
        point = np.asarray(point, dtype=np.float64).reshape(3)
        velocity = np.asarray(velocity, dtype=np.float64).reshape(3)
        for name, v in (("point", point), ("axis", axis), ("velocity", velocity),
                        ("radius", radius), ("radius_rate", radius_rate)):
            if not np.all(np.isfinite(v)):
                raise ValueError(f"wall {name} must be finite, got {v}")
        if math.isnan(extent) or not extent > 0:
            raise ValueError(f"wall extent must be > 0 [m] (infinite for an unbounded wall), got {extent}")
        na = np.linalg.norm(axis)
        if not na > 0:
            raise ValueError("wall axis must be a non-zero vector")
        if kind == "cylinder" and not radius > 0:
            raise ValueError("a cylinder wall needs radius > 0 [m]")
        if outside:
            if kind != "cylinder":
                raise ValueError("outside=True is for cylinder walls (a solid core)")
            radius = -float(radius)
        if kind == "disk" and not (extent > 0 and math.isfinite(extent)):
            raise ValueError("a disk wall needs a finite extent (its radius) > 0 [m]")
        row = dict(kind=KIND_NAMES[kind], point=point, axis=axis / na, radius=float(radius),
                   extent=float(extent), velocity=velocity, radius_rate=float(radius_rate),
                   group=int(group))
        for name in GEOMETRY:
            arr = getattr(self, name)
            new = np.asarray(row[name], dtype=arr.dtype).reshape((1,) + arr.shape[1:])
            setattr(self, name, np.concatenate([arr, new]))
        self.allocate()
        self.revision += 1
        return self.n - 1

    def remove(self, index: int) -> None:
        """Take wall ``index`` out (its row stays, inactive and still)."""
        self.kind[index] = -1
        self.velocity[index] = 0.0
        self.radius_rate[index] = 0.0
        self.revision += 1

    def allocate(self) -> None:
        """Zeroed resultants and per-thread buffers for the current walls."""
        n, T = self.n, self.threads
        self.force = np.zeros((n, 3))
        self.stiffness = np.zeros(n)
        self.normal_force = np.zeros(n)
        self.displacement = np.zeros(n)
        # per-thread rows padded past a cache line: the wall kernels add to them in their
        # inner loop, and two threads adding to one line (a scene with one wall: 24 bytes
        # per row) made the wall kernel twice as slow on two threads as on one; the rows
        # past n stay zero (finish_step reads the first n)
        self.force_buf = np.zeros((T, n + 3, 3))
        self.stiffness_buf = np.zeros((T, n + 4, 2))

    def max_group(self) -> int:
        """The largest group number of any wall (-1 without walls)."""
        return int(self.group.max(initial=-1))

    def view(self) -> WallView:
        """The walls as the contact kernels read them."""
        return WallView(self.kind, self.point, self.axis, self.radius, self.extent,
                        self.velocity, self.radius_rate, self.group)

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict[str, np.ndarray]:
        """Every array the next step reads (for a checkpoint)."""
        return {name: getattr(self, name) for name in GEOMETRY + RESULTANTS}

    def load_state(self, data: dict[str, np.ndarray]) -> None:
        """Take back what :meth:`state` gave (arrays of a matching shape are copied in
        place, so views of them stay valid)."""
        resized = False
        for name in GEOMETRY + RESULTANTS:
            cur, new = getattr(self, name), np.asarray(data[name])
            if cur.shape == new.shape:
                cur[...] = new
            else:
                setattr(self, name, new.astype(cur.dtype))
                resized = True
        if resized:
            keep = {name: getattr(self, name) for name in RESULTANTS}
            self.allocate()
            for name, v in keep.items():
                setattr(self, name, v)


def wall_aliases(cls):
    """Class decorator: ``sim.wall_point``, ``sim.wall_velocity``, ...: the arrays of
    ``sim.walls`` (a :class:`WallSet`) under their long names, readable and assignable."""
    def alias(name: str) -> property:
        return property(lambda self: getattr(self.walls, name),
                        lambda self, v: setattr(self.walls, name, v),
                        doc=f"``walls.{name}`` (see :class:`dem_core.walls.WallSet`)")

    for name in GEOMETRY + RESULTANTS + ("force_buf", "stiffness_buf"):
        setattr(cls, "wall_" + name, alias(name))
    return cls
