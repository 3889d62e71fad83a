"""Neighbour search: grid binning plus a Verlet list with a skin, and a brute-force reference.

Every flowing sphere i keeps the list of all spheres j (flowing or wall) whose centre was closer
than ``r_list = 1 + skin`` when the list was built ("full" list: each flowing pair appears in both
rows, so every sphere sums its own force with no atomics and a fixed order).  Rows are kept sorted
by j, so the summation order, hence the trajectory, does not depend on how the binning was
scheduled (serial CPU, threads or GPU).  The list stays valid while no pair outside it can have
closed in by the skin; the stepper bounds that every step (``Engine.age_list``) and rebuilds
when needed.

Binning is a counting sort: spheres are counted per cell, the counts prefix-summed into cell
starts, and the sphere indices scattered into one array ordered by cell, so the members of the
three cells along z of a (x, y) column are contiguous and a row is built from 9 ranges instead of
27 short loops.  There is no per-cell capacity.  The row capacity (``row_capacity`` partners a
sphere) is fixed when the fields are allocated; a build that would exceed it never truncates
silently: it raises ``overflow`` with the size it needed, and the driver reallocates.
"""


import math

import numpy as np
import taichi as ti

from . import reuse
from .oriented import data_oriented
from .space import displacement, displacement_np
from .state import OVERFLOW

PAIR_SKIP = True
"""Skip a listed pair's distance check while it provably cannot touch (``pair_arm``; False: check
every pair every step, the reference the tests compare with)."""
CLOSING_SCALE = 1.0
"""Factor on the bound of how fast listed pairs close in (1: the proven bound; the tests weaken
it to show that they catch a missed contact)."""
ROUNDING_ULPS = 4.0
"""Rounding allowance of the closing bound, in units of the precision's epsilon times the cell's
largest coordinate: a stored coordinate moves by dt v plus up to half an ulp a drift, and a
pair's separation is the difference of two of them."""
FORWARD_COLUMNS = ((1, -1), (1, 0), (1, 1), (0, 1))
"""(x, y) offsets of the cell columns a sphere scans in the half-stencil build (all three z
cells each; :func:`forward_column`); their mirror images (-x, -y) are the columns the spheres
there scan towards it."""
HALF_COLUMNS = 1 + len(FORWARD_COLUMNS)
"""Columns of a sphere's half stencil: its own, then FORWARD_COLUMNS."""


@ti.func
def forward_column(q, cz):
    """Column q of a sphere's half stencil (cell z coordinate cz) as (x offset, y offset, first
    z cell, cells along z): q = 0 its own column's next cell, cz + 1, q = 1..4
    FORWARD_COLUMNS[q - 1] from cz - 1 up by three (written out: a runtime q cannot index a
    Python tuple)."""
    ox, oy, z0, nc = 0, 0, cz + 1, 1
    if q >= 1:
        z0, nc = cz - 1, 3
        if q <= 3:
            ox, oy = 1, q - 2
        else:
            oy = 1
    return ox, oy, z0, nc


@data_oriented
class NeighborList:
    """Cell grid and Verlet list fields for ``n_flow`` flowing spheres among ``n_all`` spheres.

    box: (Lx, Ly, Lz) with the binned y range [y_lo, y_lo + Ly]; r_list: list radius (d);
    half: keep a flowing pair only in the row of its lower index (serial mode); sliding: a
    Lees-Edwards box, whose cells across the y boundary are offset along x by the image shift.
    """

    def __init__(
        self,
        n_flow: int,
        n_all: int,
        box: "tuple[float, float, float]",
        y_lo: float,
        r_list: float,
        periodic_y: bool,
        row_capacity: int,
        half: bool = False,
        sliding: bool = False,
    ):
        self.n_flow, self.n_all = n_flow, n_all
        self.origin = (0.0, float(y_lo), 0.0)
        self.r_list = float(r_list)
        self.periodic_y = periodic_y
        self.half = half
        self.sliding = bool(sliding)
        dims = [max(1, int(math.floor(b / r_list))) for b in box]
        for k in (0, 2) + ((1,) if periodic_y else ()):
            if dims[k] < 3:
                raise ValueError(
                    f"box length {box[k]:g} along axis {'xyz'[k]} is below 3 list radii "
                    f"(3 x {r_list:g}); the periodic cell grid needs at least 3 cells"
                )
        self.dims = tuple(dims)
        self.cell_size = tuple(b / n for b, n in zip(box, dims))
        self.row_capacity = row_capacity
        self.ncell = dims[0] * dims[1] * dims[2]
        self.cell_count = reuse.field(ti.i32, self.ncell)
        self.cell_start = reuse.field(ti.i32, self.ncell + 1)
        self.cell_of = reuse.field(ti.i32, max(1, n_all))
        self.by_cell = reuse.field(ti.i32, max(1, n_all))  # sphere indices ordered by cell
        self.count = reuse.field(ti.i32, max(1, n_flow))
        self.nbr = reuse.field(ti.i32, (max(1, n_flow), row_capacity))
        # the half list flattened to one array of pairs sorted by (i, j): the serial force loop
        # runs over it without a per-row inner loop, whose unpredictable trip count (0-3 pairs
        # a row here) cost a branch miss per sphere
        npair = max(1, n_flow * row_capacity) if half else 1
        self.pair_i = reuse.field(ti.i32, npair)
        self.pair_j = reuse.field(ti.i32, npair)
        # the closing travel (Engine.closing) from which pair p may touch: 0 right after a
        # build (every pair checked at the first forces), then the travel at its last check
        # plus its gap then
        self.pair_arm = reuse.field(ti.f64, npair)
        self.n_pairs = reuse.field(ti.i32, ())
        self.need_row = reuse.field(ti.i32, ())  # longest row the last build needed
        self.builds = reuse.field(ti.i32, ())

    # ------------------------------------------------------------------ binning
    @ti.func
    def cell_coords(self, x):
        """Integer cell coordinates of position x (y clamped into the binned range)."""
        c = ti.Vector([0, 0, 0])
        for k in ti.static(range(3)):
            ck = ti.cast(ti.floor((x[k] - self.origin[k]) / self.cell_size[k]), ti.i32)
            c[k] = ti.min(ti.max(ck, 0), self.dims[k] - 1)
        return c

    @ti.func
    def cell_index(self, cx, cy, cz):
        return (cx * self.dims[1] + cy) * self.dims[2] + cz

    @ti.func
    def count_one(self, i, x, alone: ti.template()):
        """Bin sphere i at x: its cell, and one more in that cell's count (``alone``: one
        thread bins, inside a team's parallel kernel, where an atomic add stays a locked
        instruction: a plain add)."""
        c = self.cell_coords(x)
        cell = self.cell_index(c[0], c[1], c[2])
        self.cell_of[i] = cell
        if ti.static(alone):
            self.cell_count[cell] = self.cell_count[cell] + 1
        else:
            ti.atomic_add(self.cell_count[cell], 1)

    @ti.func
    def prefix_sum(self):
        """cell_start[c] = sum of counts before c (serial), then counts reset for the scatter."""
        total = 0
        for c in range(self.ncell):
            self.cell_start[c] = total
            total += self.cell_count[c]
            self.cell_count[c] = 0
        self.cell_start[self.ncell] = total

    @ti.func
    def scatter_one(self, i, alone: ti.template()):
        """Sphere i into its cell's next slot of by_cell (``alone``: as in count_one)."""
        cell = self.cell_of[i]
        k = 0
        if ti.static(alone):
            k = self.cell_count[cell]
            self.cell_count[cell] = k + 1
        else:
            k = ti.atomic_add(self.cell_count[cell], 1)
        self.by_cell[self.cell_start[cell] + k] = i

    # ------------------------------------------------------------------ rows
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
    def scan_range(self, i, lo, hi, n, xs: ti.template(), box, shift):
        """Add the spheres by_cell[lo:hi] within r_list of sphere i to row i (kept sorted by
        index); n is the row length so far, returned updated (beyond the capacity: overflow)."""
        r2max = self.r_list * self.r_list
        for s in range(lo, hi):
            j = self.by_cell[s]
            if (j > i) if ti.static(self.half) else (j != i):
                d = displacement(xs[i], xs[j], box, shift, self.periodic_y, self.sliding)
                if d.norm_sqr() < r2max:
                    self.insert_sorted(i, n, j)
                    n += 1
        return n

    @ti.func
    def insert_sorted(self, r, n, j):
        """Put partner j among row r's first n partners, kept sorted by index, if the row has
        room (past the capacity the row only counts: overflow)."""
        if n < self.row_capacity:
            k = n
            while k > 0:
                prev = self.nbr[r, k - 1]
                if prev < j:
                    break
                self.nbr[r, k] = prev
                k -= 1
            self.nbr[r, k] = j

    # ------------------------------------------------------------------ rows, half stencil
    @ti.func
    def build_rows_half(self, xs: ti.template(), box, shift):
        """Every row of the half list, from each sphere's half of the 27 cells around it (its
        own cell's higher indices, the next cell along z, and the four columns FORWARD_COLUMNS,
        whose mirror images are the other four): each pair within r_list is met once, from one
        of its two spheres, and goes into the row of its lower index, kept sorted; so the rows
        are build_row's, with half the distance checks.  Serial code only (rows are written
        from any sphere), and not in a sliding box (its cells across the y faces are offset,
        which breaks the mirror symmetry)."""
        for i in range(self.n_flow):
            self.count[i] = 0
        for i in range(self.n_all):
            self.scan_half(i, xs, box, shift)
        for i in range(self.n_flow):
            ti.atomic_max(self.need_row[None], self.count[i])
            self.count[i] = ti.min(self.count[i], self.row_capacity)

    @ti.func
    def scan_half(self, i, xs: ti.template(), box, shift):
        """Sphere i's pairs in its half of the cells around it (build_rows_half): its own
        cell's spheres of higher index, then column 0, its own column's next cell along z,
        and columns 1-4, the FORWARD_COLUMNS (three cells along z each); a column's cells are
        one contiguous range of by_cell unless they wrap along z.  Two calls of scan_pairs,
        the columns' in runtime loops: each call site is compiled apart."""
        ci = self.cell_coords(xs[i])
        nz = self.dims[2]
        c0 = self.cell_index(ci[0], ci[1], ci[2])
        self.scan_pairs(i, self.cell_start[c0], self.cell_start[c0 + 1], True, xs, box, shift)
        for q in range(HALF_COLUMNS):
            ox, oy, z0, nc = forward_column(q, ci[2])
            cy = ci[1] + oy
            if ti.static(self.periodic_y):
                cy = self.wrap_cell(cy, 1)
            cx = self.wrap_cell(ci[0] + ox, 0)
            if cy >= 0 and cy < self.dims[1]:
                base = self.cell_index(cx, cy, 0)
                wraps = z0 < 0 or z0 + nc > nz
                for r in range(nc if wraps else 1):
                    c_lo, c_hi = base + z0, base + z0 + nc  # read only when they do not wrap
                    if wraps:
                        c_lo = base + self.wrap_cell(z0 + r, 2)
                        c_hi = c_lo + 1
                    self.scan_pairs(i, self.cell_start[c_lo], self.cell_start[c_hi], False, xs,
                                    box, shift)

    @ti.func
    def scan_pairs(self, i, lo, hi, higher_only: ti.template(), xs: ti.template(), box, shift):
        """The pairs of sphere i with the spheres by_cell[lo:hi] (``higher_only``, i's own
        cell: those of higher index) within r_list, each into the row of its lower index
        where that sphere flows; the displacement is taken from the lower index, as
        build_row does."""
        r2max = self.r_list * self.r_list
        for s in range(lo, hi):
            j = self.by_cell[s]
            a, b = ti.min(i, j), ti.max(i, j)
            if a < self.n_flow and ((j > i) if ti.static(higher_only) else True):
                d = displacement(xs[a], xs[b], box, shift, self.periodic_y, self.sliding)
                if d.norm_sqr() < r2max:
                    n = self.count[a]
                    self.insert_sorted(a, n, b)
                    self.count[a] = n + 1

    @ti.func
    def column_x(self, cx, x, box, shift, cross):
        """Cell column along x around which row i's partners lie in the cell row ``cross``
        (+1: across the top, -1: across the bottom, 0: inside): ``cx``, the column of x itself,
        except across a sliding box's y faces, whose images are offset by the shift: there the
        column of x - cross shift."""
        c = cx
        if ti.static(self.sliding):
            if cross != 0:
                xs = x[0] - cross * shift
                if xs >= box[0]:
                    xs -= box[0]
                elif xs < 0.0:
                    xs += box[0]
                c = ti.min(ti.max(ti.cast(ti.floor(xs / self.cell_size[0]), ti.i32), 0),
                           self.dims[0] - 1)
        return c

    @ti.func
    def build_row(self, i, xs: ti.template(), box, shift):
        """Fill row i with every sphere within r_list of sphere i (the 27 cells around it, as
        one contiguous range per (x, y) column when the z neighbours do not wrap); ``shift``:
        a sliding box's image offset.  Returns the row's length before the capacity cut,
        for the caller's :meth:`note_row` (a team's member notes its longest row once: one
        locked instruction a row cost it ~1.4 % of its time at N = 200,000)."""
        ci = self.cell_coords(xs[i])
        n = 0
        nz = self.dims[2]
        for ox in range(-1, 2):
            for oy in range(-1, 2):
                cy = ci[1] + oy
                cross = 0
                if ti.static(self.periodic_y):
                    if cy < 0:
                        cross = -1
                    elif cy >= self.dims[1]:
                        cross = 1
                    cy = self.wrap_cell(cy, 1)
                cx = self.wrap_cell(self.column_x(ci[0], xs[i], box, shift, cross) + ox, 0)
                if cy >= 0 and cy < self.dims[1]:
                    base = self.cell_index(cx, cy, 0)
                    if ci[2] >= 1 and ci[2] <= nz - 2:
                        lo = self.cell_start[base + ci[2] - 1]
                        hi = self.cell_start[base + ci[2] + 2]
                        n = self.scan_range(i, lo, hi, n, xs, box, shift)
                    else:
                        for oz in range(-1, 2):
                            c = base + self.wrap_cell(ci[2] + oz, 2)
                            n = self.scan_range(i, self.cell_start[c], self.cell_start[c + 1],
                                                n, xs, box, shift)
        self.count[i] = ti.min(n, self.row_capacity)
        return n

    @ti.func
    def note_row(self, n):
        """A row of n partners was built (more than row_capacity: the list overflowed)."""
        ti.atomic_max(self.need_row[None], n)

    @ti.func
    def flatten_range(self, lo, hi, p0):
        """Copy rows lo..hi-1, in order, into (pair_i, pair_j) from pair p0 (serial code
        only); returns the pair after the last."""
        p = p0
        for i in range(lo, hi):
            for m in range(self.count[i]):
                self.pair_i[p] = i
                self.pair_j[p] = self.nbr[i, m]
                self.pair_arm[p] = 0.0
                p += 1
        return p

    @ti.func
    def flatten_rows(self):
        """Copy every row, in order, into (pair_i, pair_j) (serial code only)."""
        self.n_pairs[None] = self.flatten_range(0, self.n_flow, 0)

    @ti.func
    def overflowed_ti(self):
        return self.need_row[None] > self.row_capacity

    @ti.func
    def reset_needs(self):
        self.need_row[None] = 0
        self.builds[None] += 1


def brute_force_pairs(
    x: np.ndarray, n_flow: int, box, r_cut: float, periodic_y: bool, shift: float = 0.0
) -> "set[tuple[int, int]]":
    """All (i, j), i a flowing sphere and j any other sphere, with minimum-image distance below
    r_cut (``shift``: a sliding box's image offset): the O(N^2) reference the Verlet list is
    tested against."""
    pairs = set()
    for i in range(n_flow):
        d = displacement_np(x[i], x, box, periodic_y, shift)
        r2 = np.einsum("ij,ij->i", d, d)
        for j in np.nonzero(r2 < r_cut * r_cut)[0]:
            if j != i:
                pairs.add((i, int(j)))
    return pairs


@data_oriented
class ListLifecycle:
    """The neighbour list's lifecycle inside the engine (a mixin of Engine): its age against the
    reference shear flow, the decision to rebuild, binning, the build and, in serial mode, the
    flattening into pairs shared among the team; the pairs copied out."""

    def list_builds(self) -> int:
        """Neighbour-list builds so far."""
        return int(self.nl.builds[None])

    def list_need(self) -> int:
        """The row capacity the last build needed (after an overflow: what to reallocate)."""
        return int(self.nl.need_row[None])

    def _alloc_list(self, scene, row_capacity: int) -> None:
        # the list's age: drifts since its build, and the sum over those drifts of
        # dt max_i |v_i - u_ref(y_i)| (d), the bound of age_list
        self.since_build = reuse.field(ti.i32, ())
        self.list_travel = reuse.field(ti.f64, ())
        # the closing travel: the sum over the drifts since the build of a bound on how much
        # any listed pair's separation can shrink in one drift (d; age_list)
        self.closing = reuse.field(ti.f64, ())
        self.pair_skip = PAIR_SKIP
        eps = float(np.finfo(np.float64 if self.dtype == ti.f64 else np.float32).eps)
        self.closing_round = ROUNDING_ULPS * eps * (max(scene.box) + abs(scene.y_lo))
        self.ref_u0, self.ref_y0, self.ref_rate = reference_shear(scene)
        self.nl = NeighborList(self.n_flow, self.n_all, scene.box, scene.y_lo, 1.0 + self.skin,
                               self.periodic_y, row_capacity, half=(self.mode == "serial"),
                               sliding=self.sliding)

    @ti.func
    def age_list(self, w2max):
        """Count one more drift in the list's age, w2max being the drift's largest
        |v_i - u_ref(y_i)|^2; returns 1 when the list must be rebuilt before the forces.

        With w_i = v_i - u_ref(y_i) and S the sum of dt max_i |w_i| over the drifts since the
        build, every sphere has moved from the reference flow by at most S.  A pair not in the
        list was r0 >= r_list = 1 + skin apart at the build; the reference flow (rate a) has
        since moved it apart along x by a t times its y separation, at most |a| t (r0 + 2 S).
        So its separation is at least r_list (1 - |a| t) - 2 S (1 + |a| t), and no contact is
        missed while that stays above 1 (to first order in dt: u_ref is taken at the drift's
        end).  With a = 0 this is the usual rule S < skin / 2."""
        self.since_build[None] += 1
        self.list_travel[None] += self.coef[None].dt * ti.sqrt(w2max)
        self.closing[None] += CLOSING_SCALE * self.closing_step(w2max)
        at = ti.abs(self.ref_rate) * self.coef[None].dt * ti.cast(self.since_build[None], ti.f64)
        left = self.nl.r_list * (1.0 - at) - 2.0 * self.list_travel[None] * (1.0 + at)
        return 1 if left <= self.sigma else 0

    @ti.func
    def closing_step(self, w2max):
        """How much a listed pair's separation can shrink in the drift just made (d), w2max
        being its largest |v_i - u_ref(y_i)|^2: the drift moves the pair by dt (v_i - v_j) =
        dt (w_i - w_j) + dt a (y_i - y_j) x, with |w_i - w_j| <= 2 max|w| and, for a pair in
        the list, |y_i - y_j| <= r_list + skin (its y separation at the build, below r_list,
        plus at most 2 S <= skin since; the reference flow moves along x only); plus the
        drifts' rounding (ROUNDING_ULPS)."""
        reach = self.nl.r_list + self.skin
        return (self.coef[None].dt * (2.0 * ti.sqrt(w2max) + ti.abs(self.ref_rate) * reach)
                + self.closing_round)

    @ti.func
    def rebuild_body(self):
        """Bin every sphere and rebuild every row (serial inside a serial kernel; as parallel
        top-level loops when called directly from a kernel)."""
        self.bin_spheres(False)
        if ti.static(self.mode == "serial" and not self.sliding):
            self.nl.build_rows_half(self.x, self.box, self.member_shift(0))
        else:
            for i in range(self.n_flow):
                self.nl.note_row(self.nl.build_row(i, self.x, self.box, self.member_shift(0)))
        if self.nl.overflowed_ti():
            self.status[None] = OVERFLOW
        elif ti.static(self.mode == "serial"):
            self.nl.flatten_rows()
            self.share_pairs()

    @ti.func
    def bin_spheres(self, alone: ti.template()):
        """Start a list build: reset the list's age and bin every sphere into its cell
        (``alone``: one member of a team bins them all, with plain adds: count_one)."""
        self.nl.reset_needs()
        self.since_build[None] = 0
        self.list_travel[None] = 0.0
        self.closing[None] = 0.0
        for c in range(self.nl.ncell):
            self.nl.cell_count[c] = 0
        for i in range(self.n_all):
            self.nl.count_one(i, self.x[i], alone)
        for _ in range(1):  # one thread (a single iteration), also inside a parallel kernel
            self.nl.prefix_sum()
        for i in range(self.n_all):
            self.nl.scatter_one(i, alone)

    def listed_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """(i, j) of the neighbour list, each flowing pair once plus the wall partners, as
        sphere ids (ordering.SphereOrder)."""
        nl = self.nl
        if self.mode == "serial":
            n = int(nl.n_pairs[None])
            pi, pj = np.empty(n, dtype=np.int32), np.empty(n, dtype=np.int32)
            if n:
                self._copy_pairs(n, pi, pj)
            return self.id_of(pi), self.id_of(pj)
        count, nbr = nl.count.to_numpy()[: self.n_flow], nl.nbr.to_numpy()[: self.n_flow]
        i = np.repeat(np.arange(self.n_flow), count)
        j = nbr[np.arange(nbr.shape[1])[None, :] < count[:, None]]
        keep = j > i
        return self.id_of(i[keep]), self.id_of(j[keep])

    @ti.kernel
    def _copy_pairs(self, n: ti.i32, out_i: ti.types.ndarray(), out_j: ti.types.ndarray()):
        ti.loop_config(serialize=True)
        for p in range(n):
            out_i[p] = self.nl.pair_i[p]
            out_j[p] = self.nl.pair_j[p]


def reference_shear(scene) -> "tuple[float, float, float]":
    """(u0, y0, a) of the reference flow u_ref(y) = u0 + a (y - y0) along x that the neighbour
    list's displacements are measured against: the straight line through the two walls' mean
    heights and x-velocities (the rigid walls then do not age the list), or no flow where
    there are not two walls or y is periodic.  Any (u0, y0, a) keeps the list correct; this
    one keeps it valid longest in a shear cell.  A sliding (Lees-Edwards) box's reference is
    its imposed shear u = shear_rate (y - y_mid), which its images continue across y: a
    sphere's deviation from it does not change when it wraps."""
    box = scene.space
    if box.sliding:
        return 0.0, float(scene.y_lo + 0.5 * scene.box[1]), float(box.shear_rate)
    walls = scene.bumpy_walls
    if scene.periodic_y or len(walls) != 2:
        return 0.0, 0.0, 0.0
    y0, y1 = walls[0].height, walls[1].height
    u0, u1 = walls[0].velocity[0], walls[1].velocity[0]
    if not y1 > y0:
        return 0.0, 0.0, 0.0
    return float(u0), float(y0), float((u1 - u0) / (y1 - y0))

