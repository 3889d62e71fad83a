"""The shear cell's measurements taken on the device.

:class:`DeviceSampler` does, in Taichi kernels on the engine's own fields, what
:class:`taichi_shear.observers.Measurements` does on NumPy snapshots: at a series sample the
space-averaged temperature (its slices by centre, :data:`taichi_shear.measure.TEMPERATURE_SLICES`
of them), the walls' summed forces, the trapped-sphere counts and the trapping residences; at a
profile sample the slice fields of :func:`taichi_shear.measure.slice_fields` (exact sphere-slab
volumes, the mass-weighted mean velocity, the temperature, the kinetic stress and the contact
stress shared among the slices by its branch vector, the dashpot read with the step's
velocities, as :func:`taichi_shear.measure.contact_list` does).  Each sample writes one row
of a buffer on the device; nothing is copied to the host until :meth:`take` (the observer
calls it when it is read: a file, a checkpoint, the steady test), so a run with the
measurements on costs little more than one without.  A sample is one launch, and in serial
mode one task: on the CPU each top-level loop of a kernel pays a thread-pool hand-off (tens
of microseconds), more than the loops' own arithmetic on the paper's cell.  With the free
flight there is no launch of the sampler's own: the launch that ends at the sample's step is
the sampler's kernel :meth:`DeviceSampler._advance_engine` (Engine.advance calls it), the
engine's steps and then :meth:`DeviceSampler.fill_row`, the spheres still in cache.

One pass: a slice's velocity fluctuations are summed as sum (v - m)^2 = sum v.v - |sum v|^2 / n
(and the slabs' kinetic stress as sum w v v^T - (sum w v)(sum w v)^T / W), not about the mean in
a second pass.  The rounding this costs is relative ~1e-16 x |m|^2 / T x sqrt(n): at most
~6e-13 of T in the paper's cell (|m| <= V/2, T ~ 6e-4 V^2, n ~ 160 a slice), ~3e-9 in a flow
cooled to T ~ 1e-7 V^2: far below any statistical error.

Units: d = 1, rho_p = 1, V = 1.  Sums are in float64 whatever the engine's precision.  The
formulas are those of :mod:`taichi_shear.measure` (the NumPy reference that reads saved
states); tests/test_device_measure.py checks the two agree to rounding on the same states.
Serial mode runs the loops on one thread (a parallel loop's launch costs more than the loop on
this cell); parallel mode (the GPU) runs them in parallel with atomic sums.
"""


import numpy as np
import taichi as ti

from . import reuse
from .engine import SAMPLE_PROFILE
from .measure import FLAT_SEGMENT, PROFILE_FIELDS, TEMPERATURE_SLICES
from .oriented import data_oriented
from .state import OK
from .units import RADIUS, SPHERE_MASS, SPHERE_VOLUME

ROW_T, ROW_WALL, ROW_STEPS, ROW_TRAP_BOTTOM, ROW_TRAP_TOP = 0, 1, 7, 8, 9
SERIES_WIDTH = 10
"""A series row: T, the walls' summed forces (bottom x, y, z, top x, y, z), the engine's step
counter, the trapped counts at the bottom and the top wall."""

NFIELDS = len(PROFILE_FIELDS)
"""Fields of a profile row (a slice's PROFILE_FIELDS)."""

DEFAULT_CAPACITY = 256
"""Rows a buffer holds before the observer copies them out (a few hundred kB at 20 slices)."""


@ti.func
def cap_volume(t):
    """Volume of a sphere of radius RADIUS below the plane at height t above its centre (the
    Taichi twin of measure._cap_volume)."""
    s = ti.min(ti.max(t, -RADIUS), RADIUS)
    return np.pi * (RADIUS * RADIUS * s - s * s * s / 3.0) + 2.0 * np.pi * RADIUS ** 3 / 3.0


@data_oriented
class DeviceSampler:
    """Series and slice samples of one engine's shear cell into device buffers (module doc).

    engine: the running Engine; h, lx, lz: gap and periodic lengths (d); nslices: profile slices
    across 0 <= y <= h; trap_depth (d): a centre below it (above h - trap_depth) is trapped at
    the bottom (top) wall; kn, gamma_pp, gamma_wall: the contact law the stresses read;
    capacity: rows per buffer.  Built through :func:`taichi_shear.reuse.make` (it goes with its
    engine: a kept sampler is taken again only for the same engine object)."""

    PER_RUN = ("_order", "rows")

    def __init__(self, engine, h: float, lx: float, lz: float, nslices: int, trap_depth: float,
                 kn: float, gamma_pp: float, gamma_wall: float,
                 capacity: int = DEFAULT_CAPACITY):
        self.eng = engine
        self.n_flow = engine.n_flow
        self.serial = engine.mode == "serial"
        self.h, self.ns, self.dh = float(h), int(nslices), float(h) / nslices
        self.inv_dh = 1.0 / self.dh  # (a product, not a division, in the kernels)
        self.slab = lx * lz * self.dh
        self.trap_depth = float(trap_depth)
        self.kn = float(kn)
        # the pair and wall dashpots, read at run time (as the engine's coefficients: one
        # compiled sampler for every e)
        self.gamma = reuse.field(ti.f64, 2)
        self.gamma[0], self.gamma[1] = float(gamma_pp), float(gamma_wall)
        self.density = SPHERE_MASS / SPHERE_VOLUME
        self.capacity = int(capacity)  # rows before a copy-out (at most buffer_rows)
        self.buffer_rows = self.capacity  # rows the buffers hold
        n, ns, nt = max(1, self.n_flow), self.ns, TEMPERATURE_SLICES
        f64 = ti.f64
        self.series = reuse.field(f64, (self.buffer_rows, SERIES_WIDTH))
        self.profile = reuse.field(f64, (self.buffer_rows, NFIELDS, ns))
        # scratch: the temperature's slices by centre, the profile's slab sums
        self.t_count = reuse.field(f64, nt)
        self.t_mom = reuse.vector(3, f64, nt)
        self.t_sq = reuse.field(f64, nt)
        self.w = reuse.field(f64, ns)
        self.wv = reuse.vector(3, f64, ns)
        self.wvv = reuse.vector(3, f64, ns)  # sum w v.v, sum w v_y^2, sum w v_x v_y
        self.con = reuse.vector(2, f64, ns)  # the contact stress sums' yy and xy
        # trapping: the step each sphere got trapped (-1: free), at which wall (1, 2); the
        # finished trappings' count and summed length (steps)
        self.trap_since = reuse.field(ti.i64, n)
        self.trap_wall = reuse.field(ti.i32, n)
        self.res_count = reuse.field(ti.i64, ())
        self.res_steps = reuse.field(ti.i64, ())
        self.trap_since.fill(-1)
        self._order = engine.order  # the engine's slot order the trapping fields are in
        self.next_row = reuse.field(ti.i32, ())  # the row the next sample fills
        self.next_row[None] = 0
        self.rows = 0  # rows filled since the last take (the host's count of next_row)
        # the copy-out's kernels (the buffers' to_numpy) compiled now, at set-up, not at their
        # first use in the run, where a compile took ~0.24 s of one launch interval
        self.series.to_numpy()
        self.profile.to_numpy()

    # ------------------------------------------------------------------ helpers
    @ti.func
    def sphere(self, i):
        """(x, v) of flowing sphere i in float64."""
        return ti.cast(self.eng.x[i], ti.f64), ti.cast(self.eng.v[i], ti.f64)

    @ti.func
    def t_slice(self, y):
        """The temperature slice (by centre) of height y; outside 0..h the end slices."""
        k = ti.cast(ti.floor(y / self.h * TEMPERATURE_SLICES), ti.i32)
        return ti.min(ti.max(k, 0), TEMPERATURE_SLICES - 1)

    @ti.func
    def slab_range(self, lo, hi):
        """First and last profile slice that [lo, hi] can reach (empty when k0 > k1)."""
        k0 = ti.max(ti.cast(ti.floor(lo * self.inv_dh), ti.i32), 0)
        k1 = ti.min(ti.cast(ti.floor(hi * self.inv_dh), ti.i32), self.ns - 1)
        return k0, k1

    @ti.func
    def cap_below(self, y, k):
        """Volume (d^3) of the sphere of centre height y below slice k's lower face, k * dh:
        slice k holds cap_below(y, k + 1) - cap_below(y, k) (measure.slice_fields' weights)."""
        return cap_volume(k * self.dh - y)

    @ti.func
    def trap_status(self, y):
        """0 free, 1 trapped at the bottom wall, 2 at the top (measure.trapped_mask)."""
        s = 0
        if y < self.trap_depth:
            s = 1
        if y > self.h - self.trap_depth:
            s = 2
        return s

    # ------------------------------------------------------------------ one sample
    @ti.kernel
    def _row(self, slices: ti.template()):
        """The next series row at the engine's step, and its profile row if ``slices``: one
        pass over the spheres and (``slices``) one over their contacts.  No runtime arguments
        (each costs the launch ~4 us on the host): the row is the device's counter, the step
        the engine's, ``slices`` a compile-time switch (two small kernels; the row code
        itself takes it as a runtime flag, so the free flight's launch inlines one copy).  In
        serial mode the whole sample is one task (each top-level loop of a kernel pays a thread-pool hand-off
        on the CPU, more than these loops' arithmetic on the paper's cell); in parallel mode a
        loop per pass.  (The free flight's launch fills its rows itself: :meth:`fill_row`.)"""
        if ti.static(self.serial):
            ti.loop_config(serialize=True)  # a serial task runs on the launching thread
            for _ in range(1):
                self.fill_row(slices, False)
        else:
            row = self.next_row[None]
            step = self.eng.steps[None]
            for _ in range(1):
                self._clear(row, slices)
            for i in range(self.n_flow):
                self._sphere_sums(i, row, step, slices)
            if ti.static(slices):  # a top-level loop: parallel
                for i in range(self.n_flow):
                    self._contacts_of(i)
            for _ in range(1):
                self._finish(row, slices)
            self.next_row[None] = row + 1

    @ti.kernel
    def _advance_engine(self, nsteps: ti.i32, sample: ti.i32) -> (ti.i64, ti.i32):
        """The engine's free-flight launch (Engine.lazy_launch), then, if it completed its
        steps with no guard fired and ``sample`` asks (engine.SAMPLE_SERIES, SAMPLE_PROFILE),
        the next row, the spheres still in cache; returns (steps done, status) as the
        engine's own launch does.  A kernel of the sampler's, so the engine's launch without
        a row takes no sampler argument.  The row is a serial task of its own at the kernel's
        top level (a statement that is not a loop: it runs on the launching thread, no
        hand-off), after the steps' loop: so that loop compiles as in the kernel without a
        row (in the same task, the row's code made every step ~1.3 % slower, filled or not)."""
        eng = self.eng
        eng.lazy_launch(nsteps)
        done = eng.steps[None] - eng.steps_good[None]
        if sample != 0 and eng.decision[None] == OK and done == nsteps:
            self.fill_row(sample == SAMPLE_PROFILE, True)
        return done, eng.status[None]

    @ti.func
    def fill_row(self, slices, hot_pairs: ti.template()):
        """The next row, on one thread (serial mode), from inside any serial task: this
        sampler's own launch or the end of the engine's free-flight launch.  ``hot_pairs``
        (the free flight's launch): the contacts from its hot pairs, the listed pairs that
        touch at this step, in pair order, which is the rows' (i, j) order; so the same
        contacts are summed in the same order as from every listed pair, at a fraction of the
        distance checks (6,350 listed pairs, ~50 hot, in the paper's cell at skin 0.08)."""
        row = self.next_row[None]
        step = self.eng.steps[None]
        self._clear(row, slices)
        for i in range(self.n_flow):
            self._sphere_sums(i, row, step, slices)
        if slices:
            if ti.static(hot_pairs):
                for q in range(self.eng.ff_n[2]):
                    p = self.eng.hot[q]
                    self.add_contact(self.eng.nl.pair_i[p], self.eng.nl.pair_j[p])
            else:
                for i in range(self.n_flow):
                    self._contacts_of(i)
        self._finish(row, slices)
        self.next_row[None] = row + 1

    @ti.func
    def _clear(self, row, slices):
        """Zero the scratch sums (the slabs' if ``slices``) and the row's trapped counts."""
        for k in range(TEMPERATURE_SLICES):
            self.t_count[k] = 0.0
            self.t_mom[k] = ti.Vector([0.0, 0.0, 0.0], dt=ti.f64)
            self.t_sq[k] = 0.0
        self.series[row, ROW_TRAP_BOTTOM] = 0.0
        self.series[row, ROW_TRAP_TOP] = 0.0
        if slices:
            for k in range(self.ns):
                self.w[k] = 0.0
                self.wv[k] = ti.Vector([0.0, 0.0, 0.0], dt=ti.f64)
                self.wvv[k] = ti.Vector([0.0, 0.0, 0.0], dt=ti.f64)
                self.con[k] = ti.Vector([0.0, 0.0], dt=ti.f64)

    @ti.func
    def _sphere_sums(self, i, row, step, slices):
        """Sphere i into its temperature slice's count, momentum and sum of v.v, its trapping,
        and (``slices``) its volume w, w v and w v v^T's trace, yy and xy into the profile
        slabs it overlaps.  The fluctuations' sums follow from these as sum (v - m)^2 = sum v^2
        - n m^2 (module doc: the rounding this costs)."""
        x, v = self.sphere(i)
        k = self.t_slice(x[1])
        self.t_count[k] += 1.0
        self.t_mom[k] += v
        self.t_sq[k] += v.dot(v)
        self.track_trapping(i, self.trap_status(x[1]), step, row)
        if slices:
            vv = ti.Vector([v.dot(v), v[1] * v[1], v[0] * v[1]], dt=ti.f64)
            k0, k1 = self.slab_range(x[1] - RADIUS, x[1] + RADIUS)
            # the sphere's volume below slab kk's lower face, then below its upper face: a
            # face cuts the sphere only between its first and last slab, or at y = 0 (slab 0
            # first, the sphere reaching below it) and y = H (slab ns - 1 last); a face below
            # the sphere has 0 of its volume below it, one above all of it
            below = 0.0
            if k0 == 0:
                below = self.cap_below(x[1], 0)
            for kk in range(k0, k1 + 1):
                up = SPHERE_VOLUME
                if kk < k1 or kk == self.ns - 1:
                    up = self.cap_below(x[1], kk + 1)
                self.add_slab(kk, up - below, v, vv)
                below = up

    @ti.func
    def add_slab(self, k, w, v, vv):
        """A sphere's volume w (d^3) in slab k, with its velocity v (V) and vv = (v.v, v_y^2,
        v_x v_y) (V^2)."""
        self.w[k] += w
        self.wv[k] += w * v
        self.wvv[k] += w * vv

    @ti.func
    def _contacts_of(self, i):
        """The contacts of flowing sphere i's list: each flowing pair once, and wall partners."""
        for m in range(self.eng.nl.count[i]):
            j = self.eng.nl.nbr[i, m]
            if j > i:
                self.add_contact(i, j)

    @ti.func
    def _finish(self, row, slices):
        """The row's temperature, wall forces and step counter; the profile row if ``slices``."""
        fluct = 0.0  # sum over the slices of sum (v - m)^2 = sum v^2 - |sum v|^2 / n
        for k in range(TEMPERATURE_SLICES):
            if self.t_count[k] > 0.0:
                fluct += self.t_sq[k] - self.t_mom[k].dot(self.t_mom[k]) / self.t_count[k]
        self.series[row, ROW_T] = fluct / (3.0 * ti.max(self.n_flow, 1))
        for w in ti.static(range(2)):
            for c in ti.static(range(3)):
                self.series[row, ROW_WALL + 3 * w + c] = self.eng.wall_force[w][c]
        self.series[row, ROW_STEPS] = ti.cast(self.eng.steps[None], ti.f64)
        if slices:
            for k in range(self.ns):
                self.write_profile(row, k)

    @ti.func
    def track_trapping(self, i, status, step, row):
        """Sphere i's trapping at this sample: a trapping that ended (freed, or now at the
        other wall) adds its length to the residences; a new one starts its clock."""
        since = self.trap_since[i]
        if since >= 0 and (status == 0 or status != self.trap_wall[i]):
            self.res_count[None] += 1
            self.res_steps[None] += step - since
            since = -1
        if status > 0:
            if since < 0:
                since = step
                self.trap_wall[i] = status
            if status == 1:
                self.series[row, ROW_TRAP_BOTTOM] += 1.0
            else:
                self.series[row, ROW_TRAP_TOP] += 1.0
        self.trap_since[i] = since

    @ti.func
    def add_contact(self, i, j):
        """The contact stress r (x) f of pair (i, j), if it touches, shared among the slices by
        the y extent of its branch vector (measure._segment_fractions)."""
        yi = ti.cast(self.eng.x[i][1], ti.f64)
        d = ti.cast(self.eng.pair_displacement(self.eng.x[i], self.eng.x[j], 0), ti.f64)
        r = d.norm()
        if r < 1.0:
            nij = d / r
            dv = ti.cast(self.eng.relative_velocity(self.eng.v[i], self.eng.v[j],
                                                    self.eng.x[i], self.eng.x[j]), ti.f64)
            gamma = self.gamma[0] if j < self.n_flow else self.gamma[1]
            f = (self.kn * (1.0 - r) - gamma * dv.dot(nij)) * nij
            rf = ti.Vector([d[1] * f[1], d[0] * f[1]], dt=ti.f64)  # (r f)_yy, (r f)_xy
            yj = yi - d[1]
            lo, hi = ti.min(yi, yj), ti.max(yi, yj)
            length = hi - lo
            if length > FLAT_SEGMENT:
                k0, k1 = self.slab_range(lo, hi)
                for k in range(k0, k1 + 1):
                    inside = ti.min(hi, (k + 1) * self.dh) - ti.max(lo, k * self.dh)
                    if inside > 0.0:
                        self.con[k] += (inside / length) * rf
            else:
                k = ti.cast(ti.floor(lo / self.dh), ti.i32)
                if 0 <= k < self.ns:
                    self.con[k] += rf

    @ti.func
    def write_profile(self, row, k):
        """Slice k's fields into profile row ``row`` (PROFILE_FIELDS order; T is 0 where the slice
        holds no sphere volume: the observer makes it NaN)."""
        w = self.w[k]
        # sum w (v - u)(v - u)^T = sum w v v^T - W u u^T: its trace, yy and xy
        fluct = ti.Vector([0.0, 0.0, 0.0], dt=ti.f64)
        u, t = 0.0, 0.0
        if w > 0.0:
            m = self.wv[k]
            fluct = self.wvv[k] - ti.Vector([m.dot(m), m[1] * m[1], m[0] * m[1]], dt=ti.f64) / w
            u = m[0] / w
            t = fluct[0] / (3.0 * w)
        kin = fluct * (self.density / self.slab)
        con = self.con[k] / self.slab
        vals = ti.Vector([w / self.slab, u, t, kin[1] + con[0], -(kin[2] + con[1]),
                          kin[1], con[0], -kin[2], -con[1]], dt=ti.f64)
        for f in ti.static(range(NFIELDS)):
            self.profile[row, f, k] = vals[f]

    # ------------------------------------------------------------------ host side
    def sample(self, slices: bool) -> None:
        """Fill the next buffer row at this step boundary (the profile row too if ``slices``);
        :attr:`rows` rows are then waiting (at most :attr:`capacity`: :meth:`take` them)."""
        self.prepare_row()
        self._row(bool(slices))
        self.rows += 1

    def prepare_row(self) -> None:
        """Before a row is filled (here or in the engine's launch): room for it, and the
        trapping clocks in the engine's current slot order."""
        if self.rows >= min(self.capacity, self.buffer_rows):  # the kernel writes row rows
            raise RuntimeError(f"the sampler's buffer is full ({self.rows} rows): take() "
                               f"them first")
        if self.eng.order is not self._order:  # the engine sorted its spheres since the last row
            self.load_trapping(**self.trapping())

    def row_filled(self) -> None:
        """Count a row the engine's launch filled (its kernel advanced the device's counter)."""
        self.rows += 1

    def take(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the waiting series rows (rows, SERIES_WIDTH) and profile rows (rows,
        fields, nslices); the buffer is then refilled from row 0.  Each buffer is copied whole
        by its to_numpy (~0.2-0.4 ms a buffer here, once every ``capacity`` rows): a kernel of
        its own taking the rows into NumPy arrays (Taichi's ndarray arguments) took 0.3 s to
        load from the offline cache in every new process, ~15 times a to_numpy's."""
        rows, self.rows = self.rows, 0
        if not rows:
            return np.empty((0, SERIES_WIDTH)), np.empty((0, NFIELDS, self.ns))
        series = self.series.to_numpy()[:rows].copy()
        profile = self.profile.to_numpy()[:rows].copy()
        self.next_row[None] = 0
        return series, profile

    def row_temperature(self, row: int) -> float:
        """The temperature of waiting row ``row`` (one field read; the row stays waiting)."""
        if not 0 <= row < self.rows:
            raise IndexError(f"row {row}: {self.rows} rows are waiting")
        return float(self.series[row, ROW_T])

    def trapping(self) -> dict:
        """The trapping state: trap_since, trap_wall (per flowing sphere), the finished
        trappings' count and summed steps; per sphere in id order."""
        n = self.n_flow
        since, wall = (np.empty(n, dtype=np.int64) for _ in range(2))
        since[self._order] = self.trap_since.to_numpy()[:n]
        wall[self._order] = self.trap_wall.to_numpy()[:n]
        return {"trap_since": since, "trap_wall": wall,
                "residence_count": int(self.res_count[None]),
                "residence_steps": int(self.res_steps[None])}

    def load_trapping(self, trap_since: np.ndarray, trap_wall: np.ndarray, residence_count: int,
                      residence_steps: int) -> None:
        """Restore the trapping state (per sphere in id order: a checkpoint's), in the
        engine's current slot order."""
        pad, n = self.trap_since.shape[0], len(trap_since)
        self._order = self.eng.order
        s = np.full(pad, -1, dtype=np.int64)
        s[:n] = np.asarray(trap_since)[self._order]
        w = np.zeros(pad, dtype=np.int32)
        w[:n] = np.asarray(trap_wall)[self._order]
        self.trap_since.from_numpy(s)
        self.trap_wall.from_numpy(w)
        self.res_count[None] = int(residence_count)
        self.res_steps[None] = int(residence_steps)
