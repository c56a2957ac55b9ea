"""Interactions: which contact model acts between which groups (with its packed
coefficients), and the persistent bond sets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dem_core import registry
from dem_core.kernels.integrate import even_chunks
from dem_core.kernels.pairs import PairView


@dataclass
class Binding:
    """One contact model in a scene and the group pairs it covers."""

    model: object
    model_id: int
    #: [(between, packed row, Params)] in the order assigned: between = list of (g1, g2)
    #: or None (all); later entries override earlier ones
    pairs: list
    table: np.ndarray | None = None  # (G, G, n_coefficients)


@dataclass
class BondSet:
    """A persistent list of bonded pairs under one model; every bond uses ``row``."""

    model: object
    pairs: np.ndarray  # (m, 2) int32, i < j, sorted
    hist: np.ndarray  # (m, history width)
    chunks: np.ndarray  # per-thread chunks of the bond list
    row: np.ndarray  # packed coefficients
    table: np.ndarray | None = None  # (G, G, n_coefficients), every entry = row
    model_of: np.ndarray | None = None  # (G, G) zeros: model id 0 owns every bond
    view: PairView | None = None


def _resolve(model, params):
    if isinstance(model, str):
        model = registry.load("contact_model", model)
    p = params if isinstance(params, model.Params) else model.Params(**params)
    return model, p


class Interactions:
    """The contact models (``bindings``) and bond sets (``bonds``) of a scene.

    ``model_of[g1, g2]`` is the index of the binding that acts between groups g1 and g2
    (-1: none); each binding's ``table[g1, g2]`` holds its packed coefficients there.
    """

    def __init__(self, threads: int):
        self.threads = int(threads)
        self.bindings: list[Binding] = []
        self.bonds: list[BondSet] = []
        self.model_of = np.full((1, 1), -1, dtype=np.int32)
        self.bond_start = np.zeros(1, dtype=np.int64)
        self.bond_partner = np.zeros(1, dtype=np.int32)

    def apply(self, sim, dt: float) -> None:
        """Step 3 of :meth:`dem_core.simulation.Simulation.step`: each contact model's pair
        kernel over the particle pairs and its wall kernel over the particle-wall pairs,
        then each bond set's kernel over its bonds, through the simulation's bound calls
        (:class:`dem_core.config.BoundCalls`)."""
        calls, pv, out, tabs = sim.calls, sim.particle_view, sim.force_output, sim.contacts
        for k, b in enumerate(self.bindings):
            if tabs.n_pairs:
                calls(("pairs", k), b.model.pair_kernel, sim.pair_view, pv, b.table, self.model_of,
                      b.model_id, dt, out)
            if sim.walls.n and tabs.n_wall_pairs and b.model.wall_kernel is not None:
                calls(("walls", k), b.model.wall_kernel, sim.wall_pair_view, pv, sim.wall_view, b.table,
                      self.model_of, b.model_id, dt, out)
        for k, b in enumerate(self.bonds):
            calls(("bonds", k), b.model.pair_kernel, b.view, pv, b.table, b.model_of, 0, dt, out)

    @property
    def empty(self) -> bool:
        return not self.bindings and not self.bonds

    @property
    def history_width(self) -> int:
        """History values per contact the contact tables keep (the widest model's)."""
        return max([1] + [b.model.history_width for b in self.bindings])

    @property
    def energy_history_width(self) -> int:
        """The same while the energy account is open (each model's ``energy_history``
        values more)."""
        return max([1] + [b.model.history_width + getattr(b.model, "energy_history", 0)
                          for b in self.bindings])

    def table_width(self, energy: bool) -> int:
        """The contact tables' history width with or without the energy account."""
        return self.energy_history_width if energy else self.history_width

    def assign(self, model, params, between=None):
        """Use ``model`` (a registered name or plugin object) between the group pairs
        ``between`` (None: all); returns the model object."""
        model, p = _resolve(model, params)
        row = np.asarray(model.pack(p), dtype=np.float64)
        binding = next((b for b in self.bindings if b.model is model), None)
        if binding is None:
            binding = Binding(model, len(self.bindings), [])
            self.bindings.append(binding)
        binding.pairs.append((None if between is None else [tuple(x) for x in between], row, p))
        return model

    def params_between(self, g1: int, g2: int):
        """(model, Params) of the latest assignment covering groups g1 and g2, or None."""
        for b in reversed(self.bindings):
            for between, _row, p in reversed(b.pairs):
                if between is None or (g1, g2) in between or (g2, g1) in between:
                    return b.model, p
        return None

    def add_bond_set(self, model, params, pairs) -> BondSet:
        model, p = _resolve(model, params)
        pairs = np.sort(np.asarray(pairs, dtype=np.int32), axis=1)
        # sorted by i: each thread's chunk then touches one index range of the buffers
        pairs = np.ascontiguousarray(pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))])
        bs = BondSet(model, pairs, np.zeros((len(pairs), max(1, model.history_width))),
                     even_chunks(len(pairs), self.threads), np.asarray(model.pack(p), float))
        self.bonds.append(bs)
        return bs

    def build_tables(self, n_groups: int) -> None:
        """Pack every coefficient table (contact models and bond sets) for ``n_groups``
        groups."""
        G = int(n_groups)
        self.model_of = np.full((G, G), -1, dtype=np.int32)
        for b in self.bindings:
            b.table = np.zeros((G, G, b.model.n_coefficients))
            for between, row, _ in b.pairs:
                pairs = [(g1, g2) for g1 in range(G) for g2 in range(G)] if between is None \
                    else [tuple(x) for x in between]
                for g1, g2 in pairs:
                    if not (0 <= g1 < G and 0 <= g2 < G):
                        continue
                    b.table[g1, g2] = row
                    b.table[g2, g1] = row
                    self.model_of[g1, g2] = b.model_id
                    self.model_of[g2, g1] = b.model_id
        for b in self.bonds:
            b.table = np.broadcast_to(b.row, (G, G, b.row.shape[0])).copy()
            b.model_of = np.zeros((G, G), dtype=np.int32)
            b.view = PairView(np.ascontiguousarray(b.pairs[:, 0]),
                              np.ascontiguousarray(b.pairs[:, 1]), b.hist, b.chunks)

    def build_exclusion(self, n_particles: int) -> None:
        """The bonded partners of every particle (CSR ``bond_start``/``bond_partner``,
        sorted): bonded pairs never enter contact detection."""
        n = int(n_particles)
        self.bond_start = np.zeros(n + 1, dtype=np.int64)
        if self.bonds:
            allp = np.concatenate([b.pairs for b in self.bonds])
            both = np.concatenate([allp, allp[:, ::-1]])
            both = both[np.lexsort((both[:, 1], both[:, 0]))]
            np.cumsum(np.bincount(both[:, 0], minlength=n), out=self.bond_start[1:])
            self.bond_partner = np.ascontiguousarray(both[:, 1], dtype=np.int32)
        else:
            self.bond_partner = np.zeros(1, dtype=np.int32)

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict[str, np.ndarray]:
        """The bonds' histories (the coefficient tables follow from the scenario)."""
        return {str(k): b.hist for k, b in enumerate(self.bonds)}

    def load_state(self, data: dict[str, np.ndarray]) -> None:
        for k, b in enumerate(self.bonds):
            b.hist[...] = data[str(k)]
