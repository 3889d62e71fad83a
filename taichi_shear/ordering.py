"""The order of the flowing spheres in the engine's memory (a part of
:class:`taichi_shear.engine.Engine`), and the spatial sort that keeps it local.

The engine stores flowing sphere ``order[k]`` in slot k (wall spheres never move: slot = id).
Everything that crosses the engine's boundary in NumPy (load, positions, velocities,
accelerations, forces, the last good state, listed pairs, the failing sphere) is in the
spheres' own ids, so a sort is invisible outside the engine except in the order of the force
sums.

Why sort: a pair's partner is read from memory at its slot.  In a lattice start, spheres that
touch sit close in memory; a sheared flow mixes them (after a few tens of d/V neighbours are
anywhere in memory) and at large N most partner reads then miss the caches.  On this project's
2-core machine a 200,000-sphere cell ran 1.3x slower with the spheres in random order than
sorted (docs/benchmarks.md), and 1.8-2.3x slower than in lattice order in an A/B run
on the loaded machine.  :meth:`SphereOrder.sort_spheres` puts them
back in the order of bins of ``SORT_BIN`` across y, then x, then z (y outermost: the team's
shares of slots become slabs in y, so its members' partners are mostly their own), as LAMMPS's
``atom_modify sort`` does with its bins.

What a sort changes: each sphere's force is summed over its partners in the order of their
slots, so a sorted run equals an unsorted one to rounding, not bit for bit; a run with the same
sorts at the same steps (the driver sorts at multiples of ``run.sort_every``, and checkpoints
keep ``order``) is bit-identical run to run and across restarts.
"""

import numpy as np

from .state import OK, OVERFLOW

SORT_BIN = 1.0
"""Edge of the sort's bins (d): one sphere diameter, about the neighbour list's cell."""
STALE_TRAVEL = 1e30
"""A list age (d) that makes the next drift rebuild the list (neighbors.age_list)."""
AUTO_SORT_MIN_N = 20_000
"""run.sort_every = -1 (auto) sorts from this many flowing spheres up: below it the spheres'
fields fit in this machine's caches (3132 spheres: ~0.3 MB) and a sort gains nothing."""
AUTO_SORT_EVERY = 20_000
"""Steps between sorts with run.sort_every = -1: ~2.5 d/V at the paper's dt, long before a
sheared flow mixes its neighbours in memory; a sort is a few NumPy passes over the spheres and
one list build, next to 20,000 steps of work over the same spheres."""


class SphereOrder:
    """Slot <-> id bookkeeping and the spatial sort (a mixin of Engine)."""

    def _alloc_order(self) -> None:
        self.order = np.arange(self.n_flow, dtype=np.int64)  # slot k holds sphere order[k]
        self.in_id_order = True
        self.sorts = 0

    def set_order(self, order: np.ndarray | None) -> None:
        """Take ``order`` (slot k holds flowing sphere order[k]; None: the ids' own order)
        before loading a state into this engine (a checkpoint's, or another engine's)."""
        if order is None:
            order = np.arange(self.n_flow, dtype=np.int64)
        order = np.asarray(order, dtype=np.int64)
        if order.shape != (self.n_flow,) or not np.array_equal(np.sort(order),
                                                              np.arange(self.n_flow)):
            raise ValueError(f"order: a permutation of the {self.n_flow} flowing spheres is "
                             f"needed, got shape {order.shape}")
        self.order = order.copy()
        self.in_id_order = bool(np.array_equal(order, np.arange(self.n_flow)))

    def to_slots(self, a: np.ndarray) -> np.ndarray:
        """Rows of ``a`` (flowing spheres first, in id order) in slot order."""
        if self.in_id_order:
            return a
        out = np.array(a, copy=True)
        out[: self.n_flow] = a[: self.n_flow][self.order]
        return out

    def to_ids(self, a: np.ndarray) -> np.ndarray:
        """Rows of ``a`` (flowing spheres first, in slot order) in id order."""
        if self.in_id_order:
            return a
        out = np.array(a, copy=True)
        out[self.order] = a[: self.n_flow]
        return out

    def id_of(self, slot: np.ndarray | int):
        """The sphere id(s) held in ``slot`` (wall slots are their own ids)."""
        slot = np.asarray(slot, dtype=np.int64)
        flowing = slot < self.n_flow
        return np.where(flowing, self.order[np.where(flowing, slot, 0)], slot)

    def sort_keys(self, x: np.ndarray) -> np.ndarray:
        """Bin index of each flowing sphere at positions ``x`` (slots): y outermost, then x,
        then z, bins of SORT_BIN."""
        lx, _, lz = self.scene.box
        nx, nz = int(np.ceil(lx / SORT_BIN)), int(np.ceil(lz / SORT_BIN))
        y = np.floor((x[:, 1] - self.y_lo) / SORT_BIN).astype(np.int64)
        bx = np.clip(np.floor(x[:, 0] / SORT_BIN).astype(np.int64), 0, nx - 1)
        bz = np.clip(np.floor(x[:, 2] / SORT_BIN).astype(np.int64), 0, nz - 1)
        return (y * nx + bx) * nz + bz

    def sort_spheres(self) -> np.ndarray:
        """Reorder the flowing spheres' slots by their bins (stable: ties keep their order)
        and rebuild the list, at a step boundary.  Returns the permutation p applied (new
        slot k holds what slot p[k] held)."""
        n = self.n_flow
        x = self._vectors(self.x, self.n_all)
        v = self._vectors(self.v, self.n_all)
        acc = self._vectors(self.acc, n)
        p = np.argsort(self.sort_keys(x[:n]), kind="stable")
        x[:n], v[:n] = x[:n][p], v[:n][p]
        self._load_slots(x, v, acc[p])
        self.order = self.order[p]
        self.in_id_order = bool(np.array_equal(self.order, np.arange(n)))
        self.sorts += 1
        self.rebuild()
        if self.status[None] == OVERFLOW:  # the in-kernel build at the next step regrows the list
            self.status[None] = OK
            self.list_travel[None] = STALE_TRAVEL
        return p
