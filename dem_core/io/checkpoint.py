"""Checkpoints: everything a run needs to continue exactly where it stopped.

A checkpoint (HDF5, written whole and moved into place atomically) holds the resolved
scenario, the position in the stage list, and every array the next step reads: the
particle and body state (with the neighbour-list reference positions), the walls, the
contact tables with their history and order, the thread splits and buffer ranges, the
step statistics, bond histories and gravity.  Restoring it into a freshly built scene of
the same scenario gives the same numbers, bit for bit, as the uninterrupted run (for the
same number of threads).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import h5py
import numpy as np

from dem_core.io.results import atomic_h5, stamp

#: 2: the walls, the contact tables and the bonds each in a group of their own
FORMAT = 2
#: per-simulation scalars a checkpoint keeps (attributes of the file)
SIM_SCALARS = ("time", "step_count", "dt", "dt_critical", "needs_rebuild")
#: groups: the particles and bodies, per-simulation arrays, and each owner's state
GROUPS = ("state", "simulation", "walls", "contacts", "bonds")


def simulation_state(sim) -> dict[str, dict]:
    """Everything the next step of ``sim`` reads, by owner: ``state`` (particles and
    bodies, :class:`dem_core.state.State`), ``simulation`` (gravity, step statistics,
    force-buffer ranges), ``walls`` (:meth:`dem_core.walls.WallSet.state`), ``contacts``
    (:meth:`dem_core.contacts.ContactTables.state`) and ``bonds``
    (:meth:`dem_core.interactions.Interactions.state`)."""
    if not sim.prepared:
        sim.prepare()
    return dict(state={k: v for k, v in vars(sim.state).items() if isinstance(v, np.ndarray)},
                simulation=dict(gravity=sim.gravity, summary=sim.summary, buf_lo=sim.buf_lo,
                                buf_hi=sim.buf_hi, energy_account=sim.energy_account,
                                energy_reference=sim.energy_reference),
                walls=sim.walls.state(), contacts=sim.contacts.state(),
                bonds=sim.interactions.state())


def write_simulation(f, sim) -> None:
    """Every array and scalar the next step of ``sim`` reads, into h5py file or group ``f``."""
    for name in SIM_SCALARS:
        f.attrs[name] = getattr(sim, name)
    for group, arrays in simulation_state(sim).items():
        g = f.create_group(group)
        for name, arr in arrays.items():
            g.create_dataset(name, data=arr)


def save(path: str | Path, run, stage_index: int, stage_done: int, scenario_text: str,
         source: str = "") -> Path:
    sim = run.sim
    path = Path(path)

    def fill(f):
        stamp(f)
        f.attrs["format"] = FORMAT
        f.attrs["scenario"] = scenario_text
        f.attrs["source"] = source  # the scenario file (particle files are relative to it)
        f.attrs["stage_index"] = stage_index
        f.attrs["stage_done"] = stage_done
        f.attrs["threads"] = sim.threads
        write_simulation(f, sim)
        f.attrs["handles"] = json.dumps(run.handle_states())
        if getattr(run, "fork", None) is not None:
            f.attrs["fork"] = json.dumps([str(run.fork[0]), int(run.fork[1])])

    atomic_h5(path, fill)
    return path


class MemorySnapshot:
    """The whole stepping state of a simulation, kept in memory (an HDF5 file with the
    'core' driver and no backing store): a protocol that must go back, like the sliding
    test refining its friction steps, takes one and later :meth:`restore` s it."""

    _count = 0

    def __init__(self, sim):
        MemorySnapshot._count += 1
        self.file = h5py.File(f"snapshot-{id(self)}-{MemorySnapshot._count}.h5", "w",
                              driver="core", backing_store=False)
        write_simulation(self.file, sim)

    @classmethod
    def from_image(cls, image: bytes) -> MemorySnapshot:
        """A snapshot from the bytes of ``file.id.get_file_image()`` (as kept in a
        checkpoint)."""
        import io

        self = cls.__new__(cls)
        self.file = h5py.File(io.BytesIO(image), "r")
        return self

    def image(self) -> bytes:
        """The snapshot as the bytes of an HDF5 file (for a checkpoint)."""
        self.file.flush()
        return self.file.id.get_file_image()

    def restore(self, sim) -> None:
        read_simulation(self.file, sim, "<memory snapshot>")

    def close(self) -> None:
        self.file.close()


class CheckpointInfo(NamedTuple):
    scenario: str  # the resolved scenario (YAML)
    stage_index: int
    stage_done: int  # steps done in that stage
    threads: int
    source: str  # the scenario file it came from (particle files are relative to it)
    step: int  # the simulation's step count
    #: a run that started from another run's checkpoint at a stage boundary (a sweep's
    #: shared stages): that checkpoint's path and the first stage run after it
    fork: tuple[str, int] | None = None


def inspect(path: str | Path) -> CheckpointInfo:
    """Check a checkpoint file whole (every dataset read back) before anything uses it;
    :class:`~dem_core.errors.InputError` names the file, what is wrong and what to do."""
    from dem_core.errors import InputError

    p = Path(path)
    redo = ("run the scenario again (with --overwrite to replace the folder's results), or "
            "restart from an intact copy of the checkpoint")
    if p.is_dir():
        raise InputError(f"{p}: is a folder; give its checkpoint file, e.g. {p / 'checkpoint.h5'}")
    if not p.is_file():
        raise InputError(f"{p}: no such checkpoint file (a run writes OUT/checkpoint.h5)")
    if p.stat().st_size == 0:
        raise InputError(f"{p}: the checkpoint file is empty: {redo}")
    try:
        with h5py.File(p, "r") as f:
            fmt = f.attrs.get("format")
            if isinstance(fmt, bytes):
                fmt = fmt.decode("utf-8", "replace")
            if isinstance(fmt, int | np.integer) and 0 < fmt < FORMAT and "scenario" in f.attrs:
                raise InputError(f"{p}: a checkpoint of an earlier version (format {fmt}; this "
                                 f"version reads format {FORMAT}): run the scenario again "
                                 "(with --overwrite to replace the folder's results)")
            if fmt != FORMAT:
                kind = ("a results file, not a checkpoint" if "time_series" in f else
                        "a clump template, not a checkpoint" if fmt == "dem_core.clump_template"
                        else "a snapshot, not a checkpoint" if "position" in f and "state" not in f
                        else f"not a dem-geomech checkpoint (format {fmt!r})")
                raise InputError(f"{p}: {kind}; a run keeps its checkpoint in OUT/checkpoint.h5")
            missing = [k for k in ("scenario", "stage_index", "stage_done", "threads", "source",
                                   *SIM_SCALARS) if k not in f.attrs]
            missing += [g for g in GROUPS if g not in f]
            if missing:
                raise InputError(f"{p}: the checkpoint lacks {', '.join(missing)}: {redo}")

            bad = []

            def read(name, obj):
                if isinstance(obj, h5py.Dataset):
                    data = obj[()]
                    if (name.startswith("state/") and isinstance(data, np.ndarray)
                            and data.dtype.kind == "f" and not np.all(np.isfinite(data))):
                        bad.append(name)

            f.visititems(read)
            if bad:
                raise InputError(f"{p}: the checkpoint holds non-finite values ({', '.join(bad)}): "
                                 f"it is damaged (a run never checkpoints a blown-up state); {redo}")
            info = CheckpointInfo(str(f.attrs["scenario"]), int(f.attrs["stage_index"]),
                                  int(f.attrs["stage_done"]), int(f.attrs["threads"]),
                                  str(f.attrs["source"]), int(f.attrs["step_count"]),
                                  _fork(f.attrs.get("fork", "")))
            if min(info.stage_index, info.stage_done, info.step) < 0 or info.threads < 1:
                raise InputError(f"{p}: the checkpoint's position in the run (stage "
                                 f"{info.stage_index}, {info.stage_done} steps into it, step "
                                 f"{info.step}, {info.threads} threads) is impossible: it is "
                                 f"damaged; {redo}")
            return info
    except InputError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        reason = str(exc).split("(")[0].strip() or type(exc).__name__
        raise InputError(f"{p}: the checkpoint cannot be read (damaged or cut short: {reason}); "
                         f"{redo}") from None


def _fork(text) -> tuple[str, int] | None:
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    if not text:
        return None
    path, stage = json.loads(text)
    return str(path), int(stage)


def read_scenario(path: str | Path) -> tuple[str, int, int, int]:
    """(scenario YAML, stage index, steps done in that stage, threads) of a checkpoint."""
    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != FORMAT:
            raise ValueError(f"{path}: not a dem-geomech checkpoint (format {FORMAT})")
        return (str(f.attrs["scenario"]), int(f.attrs["stage_index"]),
                int(f.attrs["stage_done"]), int(f.attrs["threads"]))


def read_source(path: str | Path) -> str:
    with h5py.File(path, "r") as f:
        return str(f.attrs.get("source", ""))


def read_simulation(f, sim, path: str = "", resize: bool = False) -> None:
    """Copy what :func:`write_simulation` stored into ``sim``, a scene built from the same
    scenario (particle arrays in place, so arrays that share memory keep sharing it).
    ``resize``: the scene may have gained or lost bodies since it was built (a protocol
    that adds particles, ``adds_particles``): the stored particles and bodies replace
    the scene's whatever their number."""
    if not sim.prepared:
        sim.prepare()
    for name in SIM_SCALARS:
        setattr(sim, name, type(getattr(sim, name))(f.attrs[name]))
    stored = f["state"]
    if resize:
        _take_stored_state(stored, sim)
    for name, arr in vars(sim.state).items():
        if isinstance(arr, np.ndarray):
            if name in ("body_volume", "body_mass_scale") and name not in stored:
                continue  # a checkpoint from before bodies had volumes (mass scaling): the scene's own
            data = stored[name][()]
            if data.shape != arr.shape:
                raise ValueError(f"{path}: state.{name} has shape {data.shape}, the scene "
                                 f"{arr.shape}: the checkpoint belongs to another scene")
            arr[...] = data
    for name in ("gravity", "summary", "buf_lo", "buf_hi"):
        getattr(sim, name)[...] = f["simulation"][name][()]
    account = f["simulation"].get("energy_account")
    if account is not None and account.shape[0]:  # the energy account goes on
        if sim.energy_account.shape != account.shape:
            sim.account_energy()
        sim.energy_account[...] = account[()]
        sim.energy_reference[...] = f["simulation"]["energy_reference"][()]

    def group(name):
        return {k: v[()] for k, v in f[name].items()}

    sim.walls.load_state(group("walls"))
    sim.contacts.load_state(group("contacts"))
    sim.interactions.load_state(group("bonds"))
    sim.refresh_views()


def _take_stored_state(stored, sim) -> None:
    """A scene that grew (or lost bodies) since it was built takes the stored particles
    and bodies (``sim.replace_state``); nothing happens when their numbers agree."""
    if stored["body_mass"].shape == sim.state.body_mass.shape and \
            stored["radius"].shape == sim.state.radius.shape:
        return
    from dem_core.state import State

    sim.replace_state(State.from_fields({k: v[()] for k, v in stored.items()}))


def grow_to(path: str | Path, run) -> None:
    """Before the stages' changes are replayed for a restart: a scene whose protocol adds
    particles (``adds_particles``) takes the checkpoint's particles first, so that what
    the replay sets up on them (a membrane's bonds on its particles) finds them where
    they were."""
    if not _adds_particles(run):
        return
    from dem_core.errors import InputError

    try:
        with h5py.File(path, "r") as f:
            if not run.sim.prepared:
                run.sim.prepare()
            _take_stored_state(f["state"], run.sim)
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"{path}: the checkpoint does not fit the scene its scenario builds "
                         f"({type(exc).__name__}: {exc}); run the scenario again") from None


def _adds_particles(run) -> bool:
    """Whether the run's protocol plugin declares ``adds_particles``."""
    spec = getattr(run.scenario, "protocol", None)
    if spec is None:
        return False
    from dem_core import registry

    return bool(getattr(registry.load("protocol", spec.type), "adds_particles", False))


def restore(path: str | Path, run) -> None:
    """Copy a checkpoint into a freshly built scene of the same scenario (in place, so
    arrays that share memory keep sharing it)."""
    from dem_core.errors import InputError

    try:
        with h5py.File(path, "r") as f:
            read_simulation(f, run.sim, str(path), resize=_adds_particles(run))
            run.restore_handle_states(json.loads(f.attrs.get("handles", "{}")))
    except InputError:
        raise
    except (OSError, KeyError, ValueError, IndexError) as exc:
        raise InputError(f"{path}: the checkpoint does not fit the scene its scenario builds "
                         f"({type(exc).__name__}: {exc}); was the scenario's particle file or "
                         "template changed since? Run the scenario again") from None
