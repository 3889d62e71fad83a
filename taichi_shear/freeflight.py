"""Free flight without per-step work (a part of :class:`taichi_shear.engine.Engine`): the serial
mode's one-thread schedule that leaves alone what provably cannot change.

At any step of the paper's cell only a handful of spheres touch anything (8 contacts among
3132 spheres), yet the step-by-step schedule drifts every sphere and looks at every listed pair
(or its skip test) every step.  Here, instead:

* **Positions on a grid.**  With ``run.free_flight`` every position is a multiple of the
  position quantum q = 2^(k - 52) (:func:`position_quantum`, 2^k above twice the cell's extent:
  2.8e-14 d in the paper's cell) and a drift moves a sphere by dt v rounded to the grid
  (Integrator.step_of).  A sum of two grid values below 2^k is exact, so n drifts of a sphere
  in free flight, one at a time, land exactly on x + n step_of(v): the step-by-step schedule
  and this one give the same positions bit for bit.  (Against positions off the grid, the old
  engine's, a drift differs by at most q/2: rounding, which chaos then amplifies.)
* **Spheres in free flight are lazy.**  A flowing sphere that the step-by-step drift would move
  along its quiet path (no force, no acceleration, in the quiet region, slow: see
  Integrator.drift_one) keeps its position at an anchor step and is moved only when something
  reads it (:meth:`FreeFlight.ff_catch_up`: x + n step_of(v), exact).  It stays lazy until a
  listed pair finds it in contact, or until the step at which its free flight leaves the quiet
  region (a periodic face, a flat wall), computed when it became lazy and kept in a calendar of
  step buckets.  Then it is caught up and drifted step by step again (the "active" spheres,
  kept sorted by index, so every sum runs in the step-by-step order).  Wall spheres move
  rigidly and are always lazy, with an event at each periodic fold.
* **Pairs are checked when they may touch.**  The pair skip of ``listed_pair_force`` (a pair
  apart by g at a check is not looked at again until the closing travel has grown by g) is kept,
  with the pairs in buckets of closing travel instead of a loop over all of them: a step pops
  the buckets the travel has reached, checks the pairs that are due and the pairs in contact,
  in increasing pair order (the step-by-step summation order), and files the rest again.
* **The list's age** (``age_list``) needs the largest deviation |v - u_ref(y)| from the
  reference shear of every sphere.  The active spheres give theirs each drift; a lazy sphere's
  deviation changes only through u_ref(y) as y moves, by |a dy| a step (a the reference shear
  rate, dy its drift along y), so a bound G + B (s - s0) (:meth:`FreeFlight.ff_lazy_bound`)
  covers them all.  The bound is never below the deviation, so the list is rebuilt no later
  than it must be (sometimes earlier than the step-by-step schedule); the forces do not depend
  on when the list was built or when a pair was checked, so the trajectory is the same.

What this schedule does per list build is O(N): every lazy sphere is caught up, and every listed
pair checked.  A launch ends with every lazy sphere caught up (so the host reads the state at a
step boundary); the next launch goes on from where it stopped, lazy spheres, events and pair
buckets as they were, unless the host wrote the state in between (:meth:`FreeFlight.ff_forget`,
called by every engine method that does: load, rebuild, the restarts) or the launch stopped
short; then it starts afresh, every flowing sphere active (the first drift sorts them into lazy
and active) and every pair checked.  Used in the serial mode with one thread and
f64 on a box that does not slide (Engine.lazy); the team, the parallel mode and f32 keep the
step-by-step schedule (with quantised positions in f64, so the modes still agree bit for bit).
"""

import math

import taichi as ti

from . import reuse
from .oriented import data_oriented
from .state import OK

LAZY = True
"""False: with ``free_flight`` the serial mode steps every sphere and pair as before, on the
position grid (the reference the tests compare the free flight with)."""
BOUND_SCALE = 1.0
"""Factor on the lazy spheres' deviation bound (1: the proven bound; the tests weaken it to show
that they catch a list that aged too slowly)."""
EVENT_RING = 4096
"""Step buckets of the spheres' events (an event further ahead waits for its lap); a power of
two, like PAIR_RING (a slot is an index's low bits).  Only the events within the launch are
filed (ev_wait keeps the others' steps): most flights end in a contact long before their exit,
and the buckets' linked lists cost a cache miss or two a sphere at large N."""
PAIR_RING = 1024
"""Closing-travel buckets of the pairs; a pair further ahead is filed in the last and filed
again when it comes up."""
MIN_BUCKET = 1e-12
"""Smallest width of a pair bucket (d): the closing travel of a step when nothing moves."""
NEVER = 1 << 62
"""An event step that never comes."""


def position_quantum(scene) -> float:
    """The position grid's spacing q (d): 2^(k - 52) with 2^k above twice the largest coordinate
    magnitude a sphere of the cell can have, so every sum of two grid values there is exact in
    f64 (53-bit significands)."""
    extent = max(scene.box) + abs(scene.y_lo) + abs(scene.y_hi)
    k = math.ceil(math.log2(2.0 * extent + 1.0))
    return 2.0 ** (k - 52)


@data_oriented
class FreeFlight:
    """The lazy schedule's fields and functions (a mixin of Engine)."""

    def _alloc_freeflight(self) -> None:
        """Fields of the lazy schedule (one element each where it is not used)."""
        on = self.lazy
        n_all = max(1, self.n_all) if on else 1
        n_flow = max(1, self.n_flow) if on else 1
        npair = max(1, self.n_flow * self.row_capacity) if on else 1
        self.ff_lazy = reuse.field(ti.i32, n_all)      # 1: x[i] is the position at ff_anchor[i]
        self.ff_anchor = reuse.field(ti.i64, n_all)
        self.ev_due = reuse.field(ti.i64, n_all)       # the sphere's event step (-1: none)
        self.ev_next = reuse.field(ti.i32, n_all)
        self.ev_prev = reuse.field(ti.i32, n_all)      # -1: first in its bucket
        self.ev_head = reuse.field(ti.i32, EVENT_RING if on else 1)
        self.ev_wait = reuse.field(ti.i64, n_all)      # an event's step past the launch (-1: none)
        self.act = reuse.field(ti.i32, n_flow)         # the active spheres, by index
        self.inc = reuse.field(ti.i32, n_flow)         # spheres made active since the last drift
        self.pb_head = reuse.field(ti.i32, PAIR_RING if on else 1)
        self.pb_next = reuse.field(ti.i32, npair)
        self.hot = reuse.field(ti.i32, npair)          # pairs in contact at their last check
        self.popped = reuse.field(ti.i32, npair)
        self.due = reuse.field(ti.i32, npair)
        # counts (active, incoming, hot, popped) and scalars: the first bucket not yet emptied;
        # whether the next forces check every pair; buckets per d of travel; the bound
        self.ff_n = reuse.field(ti.i32, 4)
        # counters since the engine was made (free_flight_stats): buckets visited, pairs filed
        # again, pairs checked, flowing spheres' events, active drifts, steps, launches that
        # went on from the last one's lazy state, launches in all
        self.ff_stat = reuse.field(ti.i64, 8)
        # 1: the last launch completed and the host wrote nothing since (its state goes on)
        self.ff_live = reuse.field(ti.i32, ())
        self.ff_forget()  # a new engine starts afresh (taichi_shear.reuse zeroes a kept one's too)
        self.pb_base = reuse.field(ti.i64, ())
        self.ff_full = reuse.field(ti.i32, ())
        self.pb_per = reuse.field(ti.f64, ())
        self.ff_g = reuse.field(ti.f64, ())
        self.ff_b = reuse.field(ti.f64, ())
        self.ff_s0 = reuse.field(ti.i64, ())
        self.ff_end = reuse.field(ti.i64, ())          # the launch's last step

    def free_flight_stats(self) -> dict:
        """What the lazy schedule did since the engine was made: per step, the flowing spheres
        drifted and the pairs checked (a list build's or a launch's full pass included), and
        the flowing spheres' events (exits from the quiet region in free flight)."""
        s = self.ff_stat.to_numpy()
        steps = max(int(s[5]), 1)
        return {"steps": int(s[5]), "drifts_per_step": s[4] / steps,
                "pairs_checked_per_step": s[2] / steps, "buckets_per_step": s[0] / steps,
                "filed_again_per_step": s[1] / steps, "events": int(s[3]),
                "launches": int(s[7]), "launches_resumed": int(s[6])}

    def ff_forget(self) -> None:
        """The host wrote the state (positions, velocities, accelerations, the step count or
        the list): the next launch of the lazy schedule starts afresh instead of going on from
        the last one's lazy spheres, events and pair buckets (one field write here, at a host
        write, rather than an argument of every launch)."""
        self.ff_live[None] = 0

    # ------------------------------------------------------------------ lazy positions
    @ti.func
    def ff_catch_up(self, i, step):
        """Bring lazy sphere i's stored position to ``step`` (exact; it stays lazy)."""
        if self.ff_lazy[i] != 0:
            n = step - self.ff_anchor[i]
            if n != 0:
                self.x[i] = self.x[i] + ti.cast(n, self.dtype) * self.step_of(self.v[i])
                self.ff_anchor[i] = step

    @ti.func
    def ff_catch_up_all(self, step):
        """Every lazy sphere caught up to ``step``, and the deviation bound made tight there."""
        g = ti.cast(0.0, ti.f64)
        b = ti.cast(0.0, ti.f64)
        for i in range(self.n_all):
            if self.ff_lazy[i] != 0:
                self.ff_catch_up(i, step)
                g = ti.max(g, ti.sqrt(ti.cast(self.flow_deviation2(self.x[i], self.v[i]), ti.f64)))
                b = ti.max(b, self.ff_growth(self.v[i]))
        self.ff_b[None] = b
        self.ff_g[None] = g - b * ti.cast(step - self.ff_s0[None], ti.f64)

    @ti.func
    def ff_growth(self, v):
        """How much a sphere's deviation from u_ref can grow in one drift of free flight (V):
        |a| |dy| (dy: its drift along y, with one quantum for the rounding of the deviation)."""
        dy = ti.abs(ti.cast(self.step_of(v)[1], ti.f64)) + self.quantum
        return ti.abs(self.ref_rate) * dy

    @ti.func
    def ff_lazy_bound2(self, step):
        """The bound on the lazy spheres' |v - u_ref(y)|^2 at ``step`` (V^2)."""
        w = BOUND_SCALE * (self.ff_g[None] + self.ff_b[None] * ti.cast(step - self.ff_s0[None],
                                                                        ti.f64))
        return ti.max(w, 0.0) ** 2

    # ------------------------------------------------------------------ sphere events
    @ti.func
    def ff_axis_exit(self, c, d, k: ti.template()):
        """Drifts n >= 1 until coordinate c + n d along axis k first leaves the quiet range
        (Integrator.in_quiet_range; NEVER if it does not within 2^40 drifts).  The estimate is
        corrected with exact grid arithmetic, so the event comes at the drift where the
        step-by-step schedule would leave the quiet path."""
        n = ti.i64(NEVER)
        if d != 0.0:
            lo, hi = self.quiet_bounds(k)
            edge = hi if d > 0.0 else lo
            t = (edge - c) / d
            if t < 1.0e12:
                m = ti.max(ti.cast(ti.floor(t), ti.i64), ti.cast(1, ti.i64))
                while m > 1 and not self.in_quiet_range(c + ti.cast(m - 1, self.dtype) * d, k):
                    m -= 1
                while self.in_quiet_range(c + ti.cast(m, self.dtype) * d, k):
                    m += 1
                n = m
        return n

    @ti.func
    def quiet_bounds(self, k: ti.template()):
        """(lo, hi) of the quiet range along axis k, only to estimate when a flight leaves it."""
        lo = ti.cast(0.0, self.dtype)
        hi = ti.cast(self.box[k], self.dtype)
        if ti.static(k == 1 and self.flat_walls):
            lo, hi = self.flat_lo + self.radius, self.flat_hi - self.radius
        elif ti.static(k == 1 and not self.periodic_y):
            lo, hi = self.y_lo, self.y_hi
        return lo, hi

    @ti.func
    def ff_exit(self, x, d, wall: ti.template()):
        """Drifts until a free flight from x by d a drift leaves the quiet region (a wall
        sphere: until it must fold across a periodic face)."""
        n = ti.min(self.ff_axis_exit(x[0], d[0], 0), self.ff_axis_exit(x[2], d[2], 2))
        if ti.static(not wall or self.periodic_y):
            n = ti.min(n, self.ff_axis_exit(x[1], d[1], 1))
        return n

    @ti.func
    def ff_schedule(self, i, due):
        """File sphere i's event at step ``due`` (past the launch's end: kept in ev_wait, and
        filed by the launch it falls in, ff_file_waiting)."""
        self.ev_due[i] = -1
        self.ev_wait[i] = -1
        if due <= self.ff_end[None]:
            slot = ti.cast(due & (EVENT_RING - 1), ti.i32)
            head = self.ev_head[slot]
            self.ev_next[i] = head
            self.ev_prev[i] = -1
            if head >= 0:
                self.ev_prev[head] = i
            self.ev_head[slot] = i
            self.ev_due[i] = due
        else:
            self.ev_wait[i] = due

    @ti.func
    def ff_file_waiting(self):
        """A launch that goes on from the last: the events that now fall within it filed."""
        for i in range(self.n_all):
            due = self.ev_wait[i]
            if due >= 0 and due <= self.ff_end[None]:
                self.ff_schedule(i, due)

    @ti.func
    def ff_unschedule(self, i):
        """Take sphere i's event out of its bucket (if it has one)."""
        if self.ev_due[i] >= 0:
            nxt, prv = self.ev_next[i], self.ev_prev[i]
            if prv >= 0:
                self.ev_next[prv] = nxt
            else:
                self.ev_head[ti.cast(self.ev_due[i] & (EVENT_RING - 1), ti.i32)] = nxt
            if nxt >= 0:
                self.ev_prev[nxt] = prv
            self.ev_due[i] = -1
        self.ev_wait[i] = -1

    @ti.func
    def ff_make_lazy(self, i, step, v, x, dev2):
        """Flowing sphere i, just moved along its quiet path to x at ``step`` (velocity v,
        |v - u_ref(y)|^2 = dev2), goes lazy: its event, and its term in the deviation bound."""
        self.ff_lazy[i] = 1
        self.ff_anchor[i] = step
        self.ff_schedule(i, step + self.ff_exit(x, self.step_of(v), False))
        b = ti.max(self.ff_b[None], self.ff_growth(v))
        self.ff_b[None] = b
        self.ff_g[None] = ti.max(self.ff_g[None],
                                 ti.sqrt(dev2) - b * ti.cast(step - self.ff_s0[None], ti.f64))

    @ti.func
    def ff_activate(self, i):
        """A lazy flowing sphere i (caught up) is stepped again from the next drift on."""
        if i < self.n_flow and self.ff_lazy[i] != 0:
            self.ff_lazy[i] = 0
            self.ff_unschedule(i)
            self.inc[self.ff_n[1]] = i
            self.ff_n[1] += 1

    @ti.func
    def ff_fire(self, step):
        """The events of ``step``: a wall sphere folds across a periodic face (its drift, done
        here), a flowing sphere leaves its quiet path (caught up to the step before, active)."""
        slot = ti.cast(step & (EVENT_RING - 1), ti.i32)
        i = self.ev_head[slot]
        while i >= 0:
            nxt = self.ev_next[i]
            if self.ev_due[i] <= step:
                self.ff_unschedule(i)
                self.ff_catch_up(i, step - 1)
                if i >= self.n_flow:
                    self.drift_wall(i, 0, self.coef[None].dt)
                    self.ff_anchor[i] = step
                    self.ff_schedule(i, step + self.ff_exit(self.x[i], self.step_of(self.v[i]),
                                                            True))
                else:
                    self.ff_stat[3] += 1
                    self.ff_activate(i)
            i = nxt

    # ------------------------------------------------------------------ the active spheres
    @ti.func
    def sort_ids(self, a: ti.template(), n):
        """Heap sort of a[0:n] (ascending, in place)."""
        for k in range(n // 2):
            self.sift_down(a, n // 2 - 1 - k, n)
        for k in range(n - 1):
            end = n - 1 - k
            top = a[0]
            a[0] = a[end]
            a[end] = top
            self.sift_down(a, 0, end)

    @ti.func
    def sift_down(self, a: ti.template(), root, n):
        r = root
        while 2 * r + 1 < n:
            c = 2 * r + 1
            if c + 1 < n:
                if a[c + 1] > a[c]:
                    c += 1
            if a[r] >= a[c]:
                break
            tmp = a[r]
            a[r] = a[c]
            a[c] = tmp
            r = c

    @ti.func
    def ff_merge_incoming(self):
        """The spheres made active since the last drift merged, in index order, into the active
        ones (from the back, in place)."""
        ni = self.ff_n[1]
        if ni > 0:
            self.sort_ids(self.inc, ni)
            na = self.ff_n[0]
            a, b, out = na - 1, ni - 1, na + ni - 1
            while b >= 0:
                take_a = False
                if a >= 0:
                    take_a = self.act[a] > self.inc[b]
                if take_a:
                    self.act[out] = self.act[a]
                    a -= 1
                else:
                    self.act[out] = self.inc[b]
                    b -= 1
                out -= 1
            self.ff_n[0] = na + ni
            self.ff_n[1] = 0

    @ti.func
    def ff_drift_active(self, kick, step):
        """The drift of the active spheres, in index order; those that moved along their quiet
        path go lazy.  Returns their largest |v - u_ref(y)|^2 (V^2, f64)."""
        w2 = ti.cast(0.0, ti.f64)
        m = 0
        self.ff_stat[4] += self.ff_n[0]
        for k in range(self.ff_n[0]):
            i = self.act[k]
            x, v, quiet = self.drift_one(i, kick, 0, 0, self.coef[None].dt)
            dev2 = ti.cast(self.flow_deviation2(x, v), ti.f64)
            w2 = ti.max(w2, dev2)
            if quiet:
                self.ff_make_lazy(i, step, v, x, dev2)
            else:
                self.act[m] = i
                m += 1
        self.ff_n[0] = m
        return w2

    # ------------------------------------------------------------------ the pairs
    @ti.func
    def pb_file(self, p):
        """File pair p in the bucket of its arm (the closing travel from which it may touch)."""
        idx = ti.cast(ti.floor(self.nl.pair_arm[p] * self.pb_per[None]), ti.i64)
        base = self.pb_base[None]
        idx = ti.min(ti.max(idx, base), base + PAIR_RING - 1)
        slot = ti.cast(idx & (PAIR_RING - 1), ti.i32)
        self.pb_next[p] = self.pb_head[slot]
        self.pb_head[slot] = p

    @ti.func
    def ff_check(self, p, step):
        """Listed pair p at ``step``: caught up and checked when due (as listed_pair_force: a
        contact's force, else its arm), then kept as hot (a contact) or filed again."""
        if self.closing[None] >= self.nl.pair_arm[p]:
            if self.ff_probe(p, step):
                i, j = self.nl.pair_i[p], self.nl.pair_j[p]
                self.pair_force(i, j, self.x[i], True, 0)
                self.ff_activate(i)
                self.ff_activate(j)
                self.hot[self.ff_n[2]] = p
                self.ff_n[2] += 1
        else:
            self.pb_file(p)

    @ti.func
    def ff_restart_buckets(self, w2):
        """Before every listed pair is checked (after a build or at a launch's start): the
        buckets and the hot pairs started again, the buckets as wide as this step's closing
        travel (w2: its largest |v - u_ref|^2).  Returns the number of pairs."""
        self.pb_per[None] = 1.0 / ti.max(self.closing_step(w2), MIN_BUCKET)
        self.pb_base[None] = ti.cast(ti.floor(self.closing[None] * self.pb_per[None]), ti.i64)
        for b in range(PAIR_RING):
            self.pb_head[b] = -1
        self.ff_n[2] = 0
        self.ff_full[None] = 0
        return self.nl.n_pairs[None]

    @ti.func
    def ff_probe(self, p, step):
        """Due pair p caught up and measured: apart, it is armed and filed again (in any
        order: nothing is summed); returns 1 when it touches (its force comes in order)."""
        i, j = self.nl.pair_i[p], self.nl.pair_j[p]
        self.ff_catch_up(i, step)
        self.ff_catch_up(j, step)
        r2 = self.pair_displacement(self.x[i], self.x[j], 0).norm_sqr()
        touch = 0
        if r2 < self.sigma * self.sigma:
            touch = 1
        else:
            self.nl.pair_arm[p] = self.closing[None] + (ti.sqrt(ti.cast(r2, ti.f64)) - self.sigma)
            self.pb_file(p)
        return touch

    @ti.func
    def ff_pop_due(self, step):
        """The pairs of the buckets the closing travel has reached: those due are measured
        (ff_probe), the ones that touch kept in popped (each pair is in one place: a bucket,
        hot or popped, so there is room); the others filed again, from the current bucket
        on.  A travel past more than a ring's buckets visits every slot once."""
        c = self.closing[None]
        cur = ti.cast(ti.floor(c * self.pb_per[None]), ti.i64)
        n = 0
        b = ti.max(self.pb_base[None], cur - PAIR_RING + 1)
        self.pb_base[None] = cur
        while b <= cur:
            slot = ti.cast(b & (PAIR_RING - 1), ti.i32)
            self.ff_stat[0] += 1
            p = self.pb_head[slot]
            self.pb_head[slot] = -1
            while p >= 0:
                nxt = self.pb_next[p]
                if c >= self.nl.pair_arm[p]:
                    self.ff_stat[2] += 1
                    if self.ff_probe(p, step):
                        self.popped[n] = p
                        n += 1
                else:
                    self.ff_stat[1] += 1
                    self.pb_file(p)
                p = nxt
            b += 1
        self.ff_n[3] = n

    @ti.func
    def ff_forces(self, step, w2):
        """The forces of ``step``: the due pairs measured, then the contacts (the hot pairs
        and the new ones) in increasing order, the step-by-step summation order; or, after a
        build or at a launch's start, every listed pair in order.  (One call of ff_check: each
        call site is compiled apart, and compile time grows faster than the kernel.)"""
        full = self.ff_full[None]
        k = 0
        checked = 0  # pairs given to ff_check (ff_pop_due counts the due ones it measured)
        if full != 0:
            k = self.ff_restart_buckets(w2)
            checked = k
        else:
            self.ff_pop_due(step)
            n_pop, n_hot = self.ff_n[3], self.ff_n[2]
            checked = n_hot
            self.sort_ids(self.popped, n_pop)  # the new contacts: a few a step
            a, b, k = 0, 0, 0
            while a < n_hot or b < n_pop:
                take_hot = a < n_hot
                if take_hot and b < n_pop:
                    take_hot = self.hot[a] < self.popped[b]
                if take_hot:
                    self.due[k] = self.hot[a]
                    a += 1
                else:
                    self.due[k] = self.popped[b]
                    b += 1
                k += 1
            self.ff_n[2] = 0
        self.ff_stat[2] += checked
        for q in range(k):
            self.ff_check(q if full != 0 else self.due[q], step)

    # ------------------------------------------------------------------ the schedule
    @ti.func
    def ff_begin(self, s0):
        """A fresh start: every flowing sphere active, every wall sphere lazy with its fold
        event, the bound started from the walls' deviations, every pair checked first."""
        self.ff_s0[None] = s0
        for b in range(EVENT_RING):
            self.ev_head[b] = -1
        for i in range(self.n_flow):
            self.act[i] = i
            self.ff_lazy[i] = 0
            self.ev_due[i] = -1
            self.ev_wait[i] = -1
        self.ff_n[0] = self.n_flow
        self.ff_n[1] = 0
        self.ff_n[2] = 0
        g = ti.cast(0.0, ti.f64)
        b = ti.cast(0.0, ti.f64)
        for i in range(self.n_flow, self.n_all):
            self.ff_lazy[i] = 1
            self.ff_anchor[i] = s0
            # its first drift comes as an event, which files its next (one ff_exit call site)
            self.ff_schedule(i, s0 + 1)
            g = ti.max(g, ti.sqrt(ti.cast(self.flow_deviation2(self.x[i], self.v[i]), ti.f64)))
            b = ti.max(b, self.ff_growth(self.v[i]))
        self.ff_g[None] = g
        self.ff_b[None] = b
        self.ff_full[None] = 1

    @ti.func
    def ff_steps(self, nsteps):
        """nsteps whole steps of the lazy schedule (one thread): the step-by-step schedule's
        steps (member_steps) with the same arithmetic, touching only what can change; from
        the last launch's lazy state where that launch completed and the host wrote nothing
        since (ff_live; ff_forget), else from a fresh start (ff_begin)."""
        s0 = self.steps[None]
        self.ff_end[None] = s0 + nsteps
        self.ff_stat[7] += 1
        if self.ff_live[None] != 0:
            self.ff_stat[6] += 1
            self.ff_file_waiting()
        else:
            self.ff_begin(s0)
        self.ff_live[None] = 0
        drifted = s0
        for s in range(nsteps):
            if self.decision[None] == OK:
                now = s0 + s + 1
                self.ff_fire(now)
                self.ff_merge_incoming()
                w2 = ti.max(self.ff_drift_active(s > 0, now), self.ff_lazy_bound2(now))
                drifted = now
                self.rebuild_now[None] = self.age_list(w2)
                self.decision[None] = self.status[None]
                if self.decision[None] == OK and self.rebuild_now[None] != 0:
                    self.ff_catch_up_all(now)
                    self.rebuild_body()
                    self.ff_full[None] = 1
                    self.decision[None] = self.status[None]
                if self.decision[None] == OK:
                    self.ff_forces(now, w2)
                    self.steps[None] += 1
                    self.ff_stat[5] += 1
                    self.decision[None] = self.status[None]
        self.ff_catch_up_all(drifted)
        if self.decision[None] == OK and self.steps[None] == s0 + nsteps:
            if nsteps > 0:
                for i in range(self.n_flow):  # the closing kick (a lazy sphere's acc is 0)
                    self.kick_one(i)
            self.ff_live[None] = 1
