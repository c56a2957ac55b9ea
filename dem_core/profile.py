"""Where the step time goes: every kernel and hook that :meth:`Simulation.step` calls,
timed by wrapping it (``demrun S.yaml --profile``, ``benchmarks/triaxial_cost.py``).

The step loop itself is not changed: :class:`Profile` replaces, on the scene's objects,
each contact law's pair and wall kernels, each bond set's kernel, the hooks, the
integration and step-end kernels, the neighbour-list rebuild and the monitor's checks by
timed wrappers, and puts the originals back in :meth:`Profile.close`.  A scene that
changes between stages (a membrane added, bonds, hooks) is wrapped again with
:meth:`Profile.refresh`.  What the wrappers do not cover, the per-step Python dispatch of
the loop, is the step's total less their sum ("Python loop and the rest").  The wrappers
add about a microsecond per call, which that row also carries.  The first call of each
row (where numba loads a kernel from its cache, or compiles it) is its own row, so the
others are the steady state.
"""

from __future__ import annotations

import time
from collections import defaultdict

#: the core's step kernels and their rows
CORE = (("integrate_bodies", "integration"), ("integrate_spheres", "integration"),
        ("finish_step", "step end (walls, statistics)"))
REST = "Python loop and the rest"
#: the first call of every row: a kernel loaded from the cache or compiled
FIRST = "first calls (kernels loaded or compiled)"


class Profile:
    """Wall time [s] and calls of each row (see the module doc); ``steps`` and
    ``step_seconds`` count :meth:`Simulation.step` as a whole; ``first_apart``: the first
    call of each row in a row of its own (False for a scene already run, e.g. a
    benchmark after its warm-up steps)."""

    def __init__(self, sim, first_apart: bool = True):
        self.sim = sim
        self.first_apart = bool(first_apart)  # False: a warmed scene's first calls are steady
        self.t: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.steps = 0
        self.step_seconds = 0.0
        self.undo: list = []
        self._wrapped: set = set()
        self.wrap()

    # ---------------------------------------------------------------- wrapping
    def wrap(self) -> None:
        import dem_core.simulation as simmod

        sim = self.sim
        for name, label in CORE:
            self._wrap(simmod.ki, name, label)
        self._wrap(sim, "rebuild_neighbours", "neighbour lists")
        self._wrap(sim.monitor, "check_step", "monitor")
        self._wrap(sim.monitor, "check_energy", "monitor")
        for b in sim.interactions.bindings:
            self._wrap(b.model, "pair_kernel", f"contacts: {b.model.name}")
            if b.model.wall_kernel is not None:
                self._wrap(b.model, "wall_kernel", f"wall contacts: {b.model.name}")
        for b in sim.interactions.bonds:
            self._wrap(b.model, "pair_kernel", f"bonds: {b.model.name}")
        for when, hooks in sim.hooks.items():
            for k, fn in enumerate(hooks):
                name = getattr(fn, "__qualname__", type(fn).__name__)
                w = self._timed(fn, f"hook {when}: {name}")
                w.__self__ = getattr(fn, "__self__", None)  # Simulation.remove_hooks_of finds it
                w.profiled = fn
                hooks[k] = w

        def unwrap_hooks():  # wherever the wrappers are now (a removed boundary's are gone)
            for hooks in sim.hooks.values():
                hooks[:] = [getattr(h, "profiled", h) for h in hooks]
        self.undo.append(unwrap_hooks)
        step = sim.step

        def timed_step(n: int = 1):
            t0 = time.perf_counter()
            try:
                return step(n)
            finally:
                self.step_seconds += time.perf_counter() - t0
                self.steps += n

        sim.step = timed_step
        self.undo.append(lambda: vars(sim).pop("step", None))

    def _timed(self, fn, label):
        from dem_core.config import BoundCalls

        t, calls, bound = self.t, self.calls, BoundCalls()  # a kernel is timed as the step calls it

        def wrapper(*a, **kw):
            calls[label] += 1
            first = self.first_apart and calls[label] == 1
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw) if kw or not a else bound(id(a[0]), fn, *a)
            finally:
                t[FIRST if first else label] += time.perf_counter() - t0
        return wrapper

    def _wrap(self, obj, name, label) -> None:
        fn = getattr(obj, name, None)
        if fn is None or (id(obj), name) in self._wrapped:  # a law shared by two bindings
            return
        self._wrapped.add((id(obj), name))
        had = name in vars(obj) if hasattr(obj, "__dict__") else True
        setattr(obj, name, self._timed(fn, label))

        def restore(obj=obj, name=name, fn=fn, had=had):
            if had:
                setattr(obj, name, fn)
            else:
                delattr(obj, name)
            self._wrapped.discard((id(obj), name))
        self.undo.append(restore)

    def close(self) -> None:
        """Put every original back (the accumulated times stay)."""
        for u in reversed(self.undo):
            u()
        self.undo.clear()

    def refresh(self) -> None:
        """Wrap again what the scene calls now (after a stage changed it)."""
        self.close()
        self.wrap()

    # ---------------------------------------------------------------- report
    def rows(self) -> list[tuple[str, float, int]]:
        """(row, seconds, calls), the largest first, the unwrapped rest last."""
        rows = sorted(((k, v, self.calls.get(k, 0)) for k, v in self.t.items()),
                      key=lambda r: -r[1])
        rows.append((REST, max(0.0, self.step_seconds - sum(self.t.values())), self.steps))
        return rows

    def table(self) -> str:
        """The rows as a text table: seconds, microseconds per step, share of the step
        time, calls."""
        total = self.step_seconds or 1.0
        n = max(self.steps, 1)
        lines = [f"profile: {self.steps} steps, {self.step_seconds:.3f} s in the step loop "
                 f"({1e6 * self.step_seconds / n:.1f} us/step)",
                 f"  {'':44s} {'s':>9s} {'us/step':>9s} {'share':>7s} {'calls':>9s}"]
        for label, s, calls in self.rows():
            lines.append(f"  {label[:44]:44s} {s:9.3f} {1e6 * s / n:9.2f} "
                         f"{100 * s / total:6.1f}% {calls:9d}")
        return "\n".join(lines)
