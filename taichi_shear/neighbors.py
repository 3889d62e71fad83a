"""Neighbour search: grid binning plus a Verlet list with a skin, and a brute-force reference.

Every flowing sphere i keeps the list of all spheres j (flowing or wall) whose centre was closer
than ``r_list = 1 + skin`` when the list was built ("full" list: each flowing pair appears in both
rows, so every sphere sums its own force with no atomics and a fixed order).  Rows are kept sorted
by j, so the summation order, hence the trajectory, does not depend on how the binning was
scheduled (serial CPU, threads or GPU).  The list stays valid while no sphere has moved more than
skin/2 since the build; the stepper checks that every step and rebuilds when needed.

Capacities are fixed when the fields are allocated (``cell_capacity`` spheres a cell,
``row_capacity`` partners a sphere).  A build that would exceed either never truncates silently:
it raises ``overflow`` with the size it needed, and the driver reallocates (see simulation.py).
"""


import math

import numpy as np
import taichi as ti

from .space import displacement, displacement_np


@ti.data_oriented
class NeighborList:
    """Cell grid and Verlet list fields for ``n_flow`` flowing spheres among ``n_all`` spheres.

    box: (Lx, Ly, Lz) with the binned y range [y_lo, y_lo + Ly]; r_list: list radius (d).
    """

    def __init__(
        self,
        n_flow: int,
        n_all: int,
        box: "tuple[float, float, float]",
        y_lo: float,
        r_list: float,
        periodic_y: bool,
        cell_capacity: int,
        row_capacity: int,
        half: bool = False,
    ):
        self.n_flow, self.n_all = n_flow, n_all
        self.box_py = tuple(float(b) for b in box)
        self.y_lo = float(y_lo)
        self.origin = (0.0, self.y_lo, 0.0)
        self.r_list = float(r_list)
        self.periodic_y = periodic_y
        self.half = half  # half list: a flowing pair is kept only in the row of its lower index
        dims = [max(1, int(math.floor(b / r_list))) for b in box]
        for k in (0, 2) + ((1,) if periodic_y else ()):
            if dims[k] < 3:
                raise ValueError(
                    f"box length {box[k]:g} along axis {'xyz'[k]} is below 3 list radii "
                    f"(3 x {r_list:g}); the periodic cell grid needs at least 3 cells"
                )
        self.dims = tuple(dims)
        self.cell_size = tuple(b / n for b, n in zip(box, dims))
        self.cell_capacity, self.row_capacity = cell_capacity, row_capacity
        ncell = dims[0] * dims[1] * dims[2]
        self.cell_count = ti.field(ti.i32, ncell)
        self.cell_members = ti.field(ti.i32, (ncell, cell_capacity))
        self.count = ti.field(ti.i32, max(1, n_flow))
        self.nbr = ti.field(ti.i32, (max(1, n_flow), row_capacity))
        # largest cell and row sizes seen by the last build (the capacity the next one needs)
        self.need_cell = ti.field(ti.i32, ())
        self.need_row = ti.field(ti.i32, ())
        self.builds = ti.field(ti.i32, ())

    @property
    def overflowed(self) -> bool:
        return (
            self.need_cell[None] > self.cell_capacity or self.need_row[None] > self.row_capacity
        )

    @ti.func
    def cell_coords(self, x):
        """Integer cell coordinates of position x (y clamped into the binned range)."""
        c = ti.Vector([0, 0, 0])
        for k in ti.static(range(3)):
            ck = ti.cast(ti.floor((x[k] - self.origin[k]) / self.cell_size[k]), ti.i32)
            c[k] = ti.min(ti.max(ck, 0), self.dims[k] - 1)
        return c

    @ti.func
    def cell_index(self, c):
        return (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]

    @ti.func
    def clear_cell(self, c):
        self.cell_count[c] = 0

    @ti.func
    def bin_one(self, i, x):
        """Put sphere i (position x) in its cell; the slot index comes from an atomic counter."""
        c = self.cell_index(self.cell_coords(x))
        slot = ti.atomic_add(self.cell_count[c], 1)
        if slot < self.cell_capacity:
            self.cell_members[c, slot] = i
        ti.atomic_max(self.need_cell[None], slot + 1)

    @ti.func
    def wrap_cell(self, c, k: ti.template()):
        """Periodic cell coordinate along axis k (compare-and-add: an integer modulo here cost
        most of the build)."""
        if c < 0:
            c += self.dims[k]
        elif c >= self.dims[k]:
            c -= self.dims[k]
        return c

    @ti.func
    def scan_cell(self, i, cell, n, xs: ti.template(), box):
        """Add the members of ``cell`` within r_list of sphere i to row i (kept sorted by index);
        n is the row length so far, returned updated (it may exceed the capacity: overflow)."""
        r2max = self.r_list * self.r_list
        for s in range(ti.min(self.cell_count[cell], self.cell_capacity)):
            j = self.cell_members[cell, s]
            if (j > i) if ti.static(self.half) else (j != i):
                d = displacement(xs[i], xs[j], box, self.periodic_y)
                if d.norm_sqr() < r2max:
                    if n < self.row_capacity:
                        k = n
                        while k > 0:
                            prev = self.nbr[i, k - 1]
                            if prev < j:
                                break
                            self.nbr[i, k] = prev
                            k -= 1
                        self.nbr[i, k] = j
                    n += 1
        return n

    @ti.func
    def build_row(self, i, xs: ti.template(), box):
        """Fill row i with every sphere within r_list of sphere i (the 27 cells around it)."""
        ci = self.cell_coords(xs[i])
        n = 0
        for ox in range(-1, 2):
            cx = self.wrap_cell(ci[0] + ox, 0)
            for oy in range(-1, 2):
                cy = ci[1] + oy
                if ti.static(self.periodic_y):
                    cy = self.wrap_cell(cy, 1)
                if cy >= 0 and cy < self.dims[1]:
                    for oz in range(-1, 2):
                        cz = self.wrap_cell(ci[2] + oz, 2)
                        n = self.scan_cell(i, (cx * self.dims[1] + cy) * self.dims[2] + cz, n, xs, box)
        self.count[i] = ti.min(n, self.row_capacity)
        ti.atomic_max(self.need_row[None], n)

    @ti.func
    def overflowed_ti(self):
        return self.need_cell[None] > self.cell_capacity or self.need_row[None] > self.row_capacity

    @ti.func
    def reset_needs(self):
        self.need_cell[None] = 0
        self.need_row[None] = 0
        self.builds[None] += 1


def brute_force_pairs(
    x: np.ndarray, n_flow: int, box, r_cut: float, periodic_y: bool
) -> "set[tuple[int, int]]":
    """All (i, j), i a flowing sphere and j any other sphere, with minimum-image distance below
    r_cut: the O(N^2) reference the Verlet list is tested against."""
    pairs = set()
    for i in range(n_flow):
        d = displacement_np(x[i], x, box, periodic_y)
        r2 = np.einsum("ij,ij->i", d, d)
        for j in np.nonzero(r2 < r_cut * r_cut)[0]:
            if j != i:
                pairs.add((i, int(j)))
    return pairs
