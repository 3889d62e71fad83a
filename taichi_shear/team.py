"""The thread team (a part of :class:`taichi_shear.engine.Engine`): each member's share of the
spheres and pairs, and the spin barrier at which the members meet, with what the last member to
arrive does for all (named barrier kinds).
"""

import taichi as ti

from . import reuse
from .oriented import data_oriented
from .state import ERR_TEAM, OVERFLOW

# The team kernel's top-level loop gives each member TEAM_SLOT iterations (block_dim), of which
# only the first works: Taichi's CPU runtime ran two 1-iteration blocks on one thread, two
# 512-iteration blocks on two.
TEAM_SLOT = 512
DRIFT_BLOCK = 256
"""The drift's block of flowing spheres (Team.drift_shared): a member takes runs of whole
blocks, half of what is left per member, the last ones single blocks, and a member done with
its own share takes its partner's remaining blocks; so a member held up (a busier share, the
operating system) near the drift's end delays it by about a block."""
LINE_INTS = 16  # i32 values in a 64-byte cache line
SPIN_LIMIT = 1 << 27  # barrier spins (~3 s) before a member concludes the team is not concurrent
SPIN_PROBE = 1 << 20  # spins of the probe that times one spin (a few ms)

# barrier kinds: what the last member to arrive does before releasing the others
BINNED = 0      # a build's binning is done (nothing to decide)
DRIFTED = 1     # the drift is done: decide whether the list must be rebuilt
FORCES = 3      # the forces are summed: count the step
ROWS = 4        # a build's rows are built: overflow check, each member's flattening offset
FLATTENED = 5   # the rows are flattened: share the pairs out


def team_is_losing(launch_s: float, max_wait_s: float, team: int) -> bool:
    """Whether one thread would have run a launch faster than the team did.  The member that
    waited longest at the barriers (``max_wait_s`` of the launch's ``launch_s``) spent the rest
    on its own share of the work, one ``team``-th of it, so one thread doing every share would
    have taken about team x (launch_s - max_wait_s) (a little less: no barriers).  On a machine
    where the members do not run at the same time the waits grow and this turns true."""
    return team > 1 and launch_s > team * (launch_s - max_wait_s)


@data_oriented
class Team:
    """Shares and barriers (a mixin of Engine)."""

    def _alloc_team(self) -> None:
        t = self.team
        self.wmax_member = reuse.field(ti.f64, t)  # each member's largest |v - u_ref|^2
        self.pair_lo = reuse.field(ti.i32, t + 1)
        self.member_rows = reuse.field(ti.i32, t)  # pairs in each member's rows (a team build)
        self.row_lo = reuse.field(ti.i32, t + 1)  # where each member's rows start in the pairs
        self.bar_count = reuse.field(ti.i32, ())
        self.bar_gen = reuse.field(ti.i32, ())
        self.decision = reuse.field(ti.i32, ())
        self.rebuild_now = reuse.field(ti.i32, ())
        self.spins = reuse.field(ti.i64, t)  # each member's barrier spins since the last reading
        # members that work (<= team): one after the team lost to one thread (one_member)
        self.members = reuse.field(ti.i32, ())
        # the next undrifted slot of each share, one cache line (LINE_INTS) each: the members
        # take blocks of their own shares at once, and a shared line would pass between them
        self.drift_next = reuse.field(ti.i32, (t, LINE_INTS))
        self.probe = reuse.field(ti.i32, ())
        self._spin_s = None

    @ti.func
    def share(self, t, n):
        """[lo, hi) of n items for team member t (of the members that work)."""
        m = self.members[None]
        return n * t // m, n * (t + 1) // m

    @ti.func
    def at_barrier(self, kind: ti.template()):
        """What the last member to reach a barrier does before releasing the others: after
        the drift (DRIFTED) the list-rebuild decision from the members' largest speeds; after
        the forces (FORCES) the step count; after the rows of a build (ROWS) the overflow check
        and the flattening offsets; after the flattening (FLATTENED) the pairs' shares; always
        the decision every member reads next."""
        if ti.static(kind == DRIFTED):
            for k in ti.static(range(self.team)):
                self.drift_next[k, 0] = 0  # every share drifted: the next drift starts afresh
            wmax = self.wmax_member[0]
            for k in ti.static(range(1, self.team)):
                if k < self.members[None]:
                    wmax = ti.max(wmax, self.wmax_member[k])
            self.rebuild_now[None] = self.age_list(wmax)
        if ti.static(kind == FORCES):
            self.steps[None] += 1
        if ti.static(kind == ROWS):  # rows built: overflow, or each member's offset for flattening
            if self.nl.overflowed_ti():
                self.status[None] = OVERFLOW
            self.row_lo[0] = 0
            for k in ti.static(range(self.team)):
                self.row_lo[k + 1] = self.row_lo[k] + ti.select(k < self.members[None],
                                                                self.member_rows[k], 0)
        if ti.static(kind == FLATTENED):  # rows flattened: each member's pairs are its rows'
            self.nl.n_pairs[None] = self.row_lo[self.team]
            for k in ti.static(range(self.team + 1)):
                self.pair_lo[k] = self.row_lo[k]
        self.decision[None] = self.status[None]

    @ti.func
    def drift_shared(self, t, kick):
        """Member t's part of the drift of the flowing spheres: blocks of DRIFT_BLOCK slots
        taken from its own share, then from the other members' shares, through one atomic
        counter per share; returns the largest |v - u_ref(y)|^2 of the spheres it drifted.
        Each take is a run of whole blocks, half of what is left for each member (down to one
        block): ~10 atomics a share and step, where one a block cost a fence every 256
        spheres (the team's kernel with one member ran 1.6x slower at N = 200,000).  Who
        drifts a sphere does not change its drift; the flat walls' reactions go to its
        block's own wall sum (:meth:`block_sink`), so the sums do not depend on it either."""
        w2 = ti.cast(0.0, self.dtype)
        m = self.members[None]
        dt = self.coef[None].dt
        for k in range(m):
            u = (t + k) % m
            lo, hi = self.share(u, self.n_flow)
            c = self.take_blocks(u, hi - lo, m)
            while lo + c[0] < hi:
                for b in range(c[0] // DRIFT_BLOCK, c[1] // DRIFT_BLOCK):
                    sink = self.block_sink(u, b)
                    for i in range(lo + b * DRIFT_BLOCK, ti.min(lo + (b + 1) * DRIFT_BLOCK, hi)):
                        w2 = ti.max(w2, self.drift_flowing(i, kick, t, sink, dt))
                c = self.take_blocks(u, hi - lo, m)
        return w2

    @ti.func
    def take_blocks(self, u, size, m):
        """[start, end) offsets in member u's share (``size`` slots) of the next blocks to
        drift: half of the blocks left for each of the m members, at least one."""
        left = (size - self.drift_next[u, 0] + DRIFT_BLOCK - 1) // DRIFT_BLOCK
        take = DRIFT_BLOCK * ti.max(1, left // (2 * m))
        c = ti.atomic_add(self.drift_next[u, 0], take)
        return ti.Vector([c, c + take])

    @ti.func
    def block_sink(self, u, b):
        """The wall sum (ForceAssembly.wall_add) of drift block b of member u's share."""
        return self.team + u * self.drift_blocks + b

    @ti.func
    def barrier(self, gen, kind: ti.template(), t):
        """Member t waits until every member has arrived (generation ``gen``); returns the next
        one.  The reads and writes of the spin are atomics, so the compiler cannot hoist them
        and they order the members' plain writes before the release (x86 atomics are full
        fences).  The spins are counted per member (:meth:`take_spins`)."""
        if ti.static(self.team == 1):
            self.at_barrier(kind)
        else:
            if ti.atomic_add(self.bar_count[None], 1) == self.members[None] - 1:
                self.bar_count[None] = 0
                self.at_barrier(kind)
                ti.atomic_add(self.bar_gen[None], 1)
            else:
                spins = 0
                while ti.atomic_add(self.bar_gen[None], 0) == gen:
                    spins += 1
                    if spins > SPIN_LIMIT:  # the others are not running: give up, release
                        self.status[None] = ERR_TEAM
                        self.decision[None] = ERR_TEAM
                        ti.atomic_add(self.bar_gen[None], 1)
                self.spins[t] += spins
        return gen + 1

    @ti.kernel
    def _spin_probe(self, n: ti.i32) -> ti.i32:
        """Spin n times as a waiting member does: an atomic read and a count each."""
        self.probe[None] = 0
        spins = 0
        for _ in range(1):  # a parallel loop: a serialized one demotes the atomics to plain
            k = 0           # loads and stores, which the compiler then folds
            while ti.atomic_add(self.probe[None], 0) == 0 and k < n:
                k += 1
            spins = k
        return spins

    def spin_seconds(self) -> float:
        """Seconds one barrier spin takes here (the fastest of three timed probes; measured
        once per engine)."""
        if self._spin_s is None:
            import time

            self._spin_probe(1)  # compile outside the timing
            best = float("inf")
            for _ in range(3):
                t0 = time.perf_counter()
                n = self._spin_probe(SPIN_PROBE)
                best = min(best, (time.perf_counter() - t0) / max(n, 1))
            self._spin_s = best
        return self._spin_s

    def one_member(self) -> None:
        """From the next launch on, member 0 alone does all the work (the team's kernel as
        compiled, with one member: member 0 owns every sphere, so each sphere's force is its
        buffer alone and no spill band is read, and the positions and velocities are one
        thread's, bit for bit; the wall sums equal one thread's to rounding, the drift's
        flat-wall reactions being summed block by block; no new engine to build)."""
        self.members[None] = 1
        self._share_pairs_again()

    @ti.kernel
    def _share_pairs_again(self):
        """The pairs shared out among the members that work now (a list keeps its shares
        until the next build)."""
        ti.loop_config(serialize=True)
        for _ in range(1):
            self.share_pairs()

    @ti.func
    def share_pairs(self):
        """Serial code, after a build of the whole list: each member's pairs are the rows of its
        share of the spheres (pair_lo), with their slots (own_hi) and spill bands
        (:meth:`set_reach`); the spill buffers start empty.  With one thread, every pair."""
        if ti.static(self.team == 1):
            self.pair_lo[0] = 0
            self.pair_lo[1] = self.nl.n_pairs[None]
        else:
            m = self.members[None]
            for k in ti.static(range(self.team + 1)):
                lo = self.n_flow
                if k < m:
                    lo = self.share(k, self.n_flow)[0]
                self.pair_lo[k] = self.first_pair_of(lo)
            for k in ti.static(range(self.team)):
                self.set_reach(k)
            for k, i in ti.ndrange(self.team - 1, self.n_flow):
                self.frc_extra[k, i] = ti.Vector([0.0, 0.0, 0.0], dt=self.dtype)

    @ti.func
    def first_pair_of(self, i0):
        """The first flattened pair whose row is i0 or later (pair_i is in row order)."""
        lo, hi = 0, self.nl.n_pairs[None]
        while lo < hi:
            mid = (lo + hi) // 2
            if self.nl.pair_i[mid] < i0:
                lo = mid + 1
            else:
                hi = mid
        return lo

    @ti.func
    def set_reach(self, t):
        """Member t's slots after its rows are built: it adds to frc up to its share's end
        (own_hi) and to its spill buffer from there to the largest flowing partner of its rows
        (a row is sorted, its flowing partners before its wall spheres); an empty band for a
        member that does not work."""
        lo, hi = self.n_flow, self.n_flow
        if t < self.members[None]:
            lo, hi = self.share(t, self.n_flow)
        self.own_hi[t] = hi
        if ti.static(self.team > 1):
            if t < self.team - 1:
                reach = hi
                for i in range(lo, hi):
                    m = self.nl.count[i] - 1
                    while m >= 0 and self.nl.nbr[i, m] >= self.n_flow:
                        m -= 1
                    if m >= 0:
                        reach = ti.max(reach, self.nl.nbr[i, m] + 1)
                self.spill[t, 0] = hi
                self.spill[t, 1] = reach

    def take_spins(self):
        """Each member's barrier spins since the last call (a NumPy array), then zero."""
        out = self.spins.to_numpy()
        self.spins.fill(0)
        return out
