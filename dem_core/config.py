"""Numba flags in one place (the stumpy/pynndescent habit).

Every kernel of the project is decorated with :func:`jit` or :func:`pjit` from here, so
that caching, fastmath and the parallel switch are set once (a :func:`pjit` kernel is
compiled without ``parallel`` while the kernels run on one thread, see
:class:`ThreadedKernel`).  ``DEM_NUMBA_CACHE=0``
turns the on-disk cache off; the cache lives in ``~/.cache/dem-geomech/numba-<hash>``
(``XDG_CACHE_HOME`` respected; ``NUMBA_CACHE_DIR`` set by the user wins), the hash of
every kernel source and of what the kernel modules import, so an edited helper never
leaves a stale inlined copy behind.
"""

from __future__ import annotations

import operator
import os

import numba

#: Threading layer: GNU OpenMP where numba has it.  Measured on the 2-core machines of
#: this project: a parallel launch costs ~2 us with 'omp', ~20 us with 'tbb' in a tight
#: loop and up to milliseconds once TBB's workers have gone to sleep between the Python
#: calls of a stepping loop, and ~170 us with 'workqueue'.  ``NUMBA_THREADING_LAYER``
#: set by the user wins.
if "NUMBA_THREADING_LAYER" not in os.environ:
    try:
        from numba.np.ufunc import omppool  # noqa: F401

        numba.config.THREADING_LAYER = "omp"
    except ImportError:  # pragma: no cover - platform without GNU OpenMP in numba
        pass

CACHE: bool = os.environ.get("DEM_NUMBA_CACHE", "1") != "0"


def kernel_sources(roots: list) -> list:
    """The source files that compiled code can depend on, under the package folders
    ``roots``: every module that imports numba or applies a jit decorator, and, transitively,
    every module of these packages it imports (a kernel may read a constant or inline a
    helper from it).  Modules that no kernel module imports (the CLI, the scenario layer,
    the output writers, the tests' helpers) are left out, so editing them keeps the
    compiled kernels."""
    import ast
    import re
    from pathlib import Path

    files = {}
    for root in roots:
        root = Path(root)
        for f in sorted(root.rglob("*.py")):
            parts = f.relative_to(root.parent).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            files[name] = f
    kernel = re.compile(rb"^\s*(?:import|from)\s+numba\b|@[pn]?jit\b|\b[pn]?jit\(", re.M)
    todo = [n for n, f in files.items() if kernel.search(f.read_bytes())]
    seen = set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        f = files[name]
        package = name if f.name == "__init__.py" else name.rpartition(".")[0]
        try:
            tree = ast.parse(f.read_bytes())
        except SyntaxError:  # hashed as it is; the import will say what is wrong
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")
                    up = up[:len(up) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            else:
                continue
            for t in targets:
                while t:  # a submodule imports its packages' __init__ too
                    if t in files and t not in seen:
                        todo.append(t)
                    t = t.rpartition(".")[0]
    return sorted(files[n] for n in seen)


def _kernel_source_hash() -> str:
    """Hash of every source a compiled kernel of this distribution (dem_core and
    dem_plugins) can depend on (:func:`kernel_sources`).

    Numba keys a cached kernel on its *own* file's timestamp only, so a kernel that
    inlines a helper from another module (every contact law inlines
    ``dem_core.kernels.walls.wall_gap``, ``pairs.sphere_pair``, ...) would keep a stale
    compiled copy after that helper changed (seen: a new cylinder kind ignored until the
    caches were deleted).  The cache therefore lives in a folder named by this hash: any
    change of a kernel source, or of a module a kernel module imports, starts a fresh
    cache."""
    import hashlib
    from importlib.util import find_spec
    from pathlib import Path

    here = Path(__file__).resolve().parent
    roots = [here]
    spec = find_spec("dem_plugins")  # located, not imported
    if spec is not None and spec.submodule_search_locations:
        roots += [Path(p) for p in spec.submodule_search_locations]
    h = hashlib.sha256()
    for f in kernel_sources(roots):
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]


if CACHE and "NUMBA_CACHE_DIR" not in os.environ:
    _base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    numba.config.CACHE_DIR = os.path.join(_base, "dem-geomech", "numba-" + _kernel_source_hash())
#: Fastmath is off, FMA contraction included: contact laws compare overlaps with zero and
#: the tests demand reproducible, IEEE-conforming arithmetic.  With ``contract`` allowed,
#: a kernel compiled in the running process and the same kernel loaded from the on-disk
#: cache gave different numbers (membrane scene: kinetic energy 5.5e-3 vs 6.0e-3 after
#: 3000 steps; measured 2026-12-13), so nothing that lets the compiler reorder is allowed.
FASTMATH = False


def jit(*args, **kwargs):
    """``numba.njit`` with the project's defaults (cache, no-python, fixed fastmath)."""
    kwargs.setdefault("cache", CACHE)
    kwargs.setdefault("fastmath", FASTMATH)
    kwargs.setdefault("error_model", "numpy")
    kwargs.setdefault("boundscheck", False)
    return numba.njit(*args, **kwargs)


#: Whether the kernels run on more than one thread now (None: not yet asked); kept by
#: :func:`set_threads` so that a :class:`ThreadedKernel` call does not ask numba
#: (``numba.get_num_threads`` costs about 1 us, a call of a small scene's kernel a few).
_parallel_now: bool | None = None


class ThreadedKernel:
    """A kernel with ``numba.prange`` loops, compiled twice on demand: with ``parallel``
    on several threads and for a scene of many particles on one, without it for a small
    scene on one thread (:data:`ONE_THREAD_VARIANT`).

    The parallel variant takes longer to compile and to start a call; the serial one runs
    a large scene slower (:data:`ONE_THREAD_VARIANT`).  Both variants come from the
    same source; ``prange`` is ``range`` in the serial one, and every kernel splits its
    work into fixed chunks summed in a fixed order, so the two give the same numbers.
    Each variant has its own on-disk cache entry (the serial one under the qualified name
    ``NAME__serial``: numba keys its cache on the function's name, not on its flags).
    Called from Python only; inside another kernel call ``.serial`` or ``.parallel``.
    """

    def __init__(self, py_func, kwargs: dict):
        import functools
        import types

        twin = types.FunctionType(py_func.__code__, py_func.__globals__, py_func.__name__,
                                  py_func.__defaults__, py_func.__closure__)
        twin.__qualname__ = py_func.__qualname__ + "__serial"
        twin.__module__ = py_func.__module__
        twin.__doc__ = py_func.__doc__
        self.py_func = py_func
        self.serial = jit(**kwargs)(twin)
        self.parallel = jit(parallel=parallel_options(), **kwargs)(py_func)
        functools.update_wrapper(self, py_func)

    def __call__(self, *args):
        p = _parallel_now
        if p is None:
            p = _refresh_parallel()
        return (self.parallel if p else self.serial)(*args)

    @property
    def signatures(self) -> list:
        """The signatures compiled so far, of both variants."""
        return list(self.serial.signatures) + list(self.parallel.signatures)

    def __repr__(self) -> str:
        return f"<ThreadedKernel {self.py_func.__module__}.{self.py_func.__qualname__}>"


def parallel_options() -> dict:
    """Numba's parallel options for a :class:`ThreadedKernel`: only the explicit
    ``prange`` loops run on threads.  Numba would otherwise also turn every array
    expression of the kernel (``np.zeros``, ``np.full``, slices, reductions) into a
    parallel loop and try to fuse them: the kernels allocate their per-thread buffers and
    sum them in a fixed order themselves, so that pass buys nothing and costs most of the
    parallel compilation (the neighbour list, a linear law and the sphere integrator:
    30 s against 9 s cold, measured 2026-12-25 on 2 cores), and a parallel reduction
    would sum in an order that depends on the threads.  (A fresh dict: numba consumes it.)"""
    return {"prange": True, "numpy": False, "comprehension": False, "setitem": False,
            "reduction": False, "inplace_binop": False, "stencil": False, "fusion": False}


def parallel_now() -> bool:
    """Whether a ThreadedKernel runs its parallel variant now: on more than one thread,
    and on one for a scene that large (:data:`ONE_THREAD_VARIANT`, :func:`select_variant`)."""
    return _parallel_now if _parallel_now is not None else _refresh_parallel()


#: The variant a :class:`ThreadedKernel` runs on one thread (environment
#: ``DEM_ONE_THREAD_VARIANT``): ``auto`` (the default) the parallel one for a scene of at
#: least :data:`PARALLEL_FROM` particles and the serial twin below, ``parallel`` or
#: ``serial`` always.  Numba's parallel lowering of the same source runs faster on one
#: thread: it outlines each ``prange`` loop into a function of its own, which LLVM
#: optimises better than the loop inside the kernel (P1, the serial twins against the
#: parallel variants, two scenes stepped alternately on one thread: 512 spheres 5.29e6 /
#: 5.50e6, 4,096 6.70e6 / 8.12e6, 8,000 6.71e6 / 8.28e6, 32,000 9.81e6 / 1.50e7
#: sphere-steps/s; the 340-particle membrane strip of the sliding test 80.6 / 44.8
#: us/step fused; measured 2026-12-25), but each call of a parallel variant costs about
#: a microsecond more to start, which the scenes of a few clasts feel (a block on a
#: wall 2.2 / 4.0 us/step fused, a clast on a wall 4.8 / 7.7, two clasts 4.7 / 6.4).
ONE_THREAD_VARIANT = os.environ.get("DEM_ONE_THREAD_VARIANT", "auto")
if ONE_THREAD_VARIANT not in ("auto", "parallel", "serial"):
    raise ValueError(f"DEM_ONE_THREAD_VARIANT must be 'auto', 'parallel' or 'serial', got "
                     f"{ONE_THREAD_VARIANT!r}")
#: on one thread (``auto``), scenes of at least this many particles run the parallel variants
PARALLEL_FROM = 256
_scene_particles = 0  # of the scene that last stepped (select_variant)


def _refresh_parallel() -> bool:
    global _parallel_now
    one = ONE_THREAD_VARIANT
    _parallel_now = numba.get_num_threads() > 1 or one == "parallel" or (
        one == "auto" and _scene_particles >= PARALLEL_FROM)
    return _parallel_now


def select_variant(n_particles: int) -> None:
    """Let the ThreadedKernels run the variant for a scene of ``n_particles`` (every
    :meth:`Simulation.step` calls it; both variants give the same numbers)."""
    global _scene_particles
    if n_particles != _scene_particles or _parallel_now is None:
        _scene_particles = n_particles
        _refresh_parallel()


def pjit(*args, **kwargs):
    """Parallel variant of :func:`jit`: a :class:`ThreadedKernel`, whose loops over
    ``numba.prange`` run on threads when more than one is set (:func:`set_threads`)."""
    kwargs.pop("parallel", None)
    if args and callable(args[0]):
        return ThreadedKernel(args[0], kwargs)
    if args:
        raise TypeError("pjit takes no explicit signature; decorate the function bare")
    return lambda f: ThreadedKernel(f, kwargs)


def max_threads() -> int:
    """The most threads a kernel can use here (``NUMBA_NUM_THREADS``, by default the
    number of cores)."""
    return int(numba.config.NUMBA_NUM_THREADS)


def set_threads(n: int | None) -> int:
    """Set the number of numba threads for the kernels and return it.

    ``None`` keeps the current setting.  Results are deterministic for a fixed number of
    threads: work is split into a fixed number of contiguous chunks, one per thread,
    and per-thread buffers are summed in a fixed order.
    """
    if n is not None:
        if n < 1 or n > numba.config.NUMBA_NUM_THREADS:
            raise ValueError(
                f"threads must be between 1 and {numba.config.NUMBA_NUM_THREADS} "
                f"(NUMBA_NUM_THREADS), got {n}"
            )
        numba.set_num_threads(n)
    _refresh_parallel()
    return numba.get_num_threads()


def entry_point(kernel, args: tuple):
    """The compiled function of ``kernel`` (a numba dispatcher or a :class:`ThreadedKernel`,
    whose variant is chosen by the threads set now) for the types of ``args``, compiled or
    loaded from the cache if needed, callable without numba's type dispatch.

    Numba resolves the type of every argument on every call, in Python for tuples: a
    kernel taking the views of :mod:`dem_core.kernels.pairs` (namedtuples of arrays) spends
    about 17 us per call on it (measured on a 340-particle scene whose kernels work for a
    few us).  The entry point skips it; its caller must pass arguments of the same types
    (dtype, dimensions, layout) on every call, as :class:`BoundCalls` ensures."""
    disp = kernel
    if isinstance(kernel, ThreadedKernel):
        disp = kernel.parallel if parallel_now() else kernel.serial
    elif not hasattr(kernel, "overloads"):  # not a numba function (a Python wrapper): as it is
        return kernel
    sig = tuple(numba.typeof(a) for a in args)
    if sig not in disp.overloads:
        disp.compile(sig)
    return disp.overloads[sig].entry_point


class BoundCalls:
    """A simulation's kernel calls, each bound to its compiled function (:func:`entry_point`)
    for the arguments it was last called with: ``calls(key, kernel, *args)``.  A call whose
    arguments are the very same objects as the last one's (checked by identity, about 1 us
    for 30 arguments) goes straight to the compiled function; any other argument (a new
    array, a view re-made, a number assigned again) binds again, so a type can never
    change under a bound function.  ``DEM_CHECKED_DISPATCH=1`` calls through numba's type
    dispatch every time instead (for debugging a plugin)."""

    CHECKED = os.environ.get("DEM_CHECKED_DISPATCH", "0") == "1"

    def __init__(self):
        self._bound: dict = {}

    def clear(self) -> None:
        """Forget every binding (and the arguments it holds)."""
        self._bound.clear()

    def __call__(self, key, kernel, *args):
        if self.CHECKED:
            return kernel(*args)
        bound = self._bound.get(key)
        if bound is None or len(bound[1]) != len(args) or not all(map(operator.is_, bound[1], args)):
            bound = self._bound[key] = (entry_point(kernel, args), args)
        return bound[0](*args)
