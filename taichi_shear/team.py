"""The thread team (a part of :class:`taichi_shear.engine.Engine`): each member's share of the
spheres and pairs, and the spin barrier at which the members meet, with what the last member to
arrive does for all (named barrier kinds).
"""

import taichi as ti

from .state import ERR_TEAM, OVERFLOW

# The team kernel's top-level loop gives each member TEAM_SLOT iterations (block_dim), of which
# only the first works: Taichi's CPU runtime ran two 1-iteration blocks on one thread, two
# 512-iteration blocks on two.
TEAM_SLOT = 512
SPIN_LIMIT = 1 << 27  # barrier spins (~3 s) before a member concludes the team is not concurrent

# barrier kinds: what the last member to arrive does before releasing the others
BINNED = 0      # a build's binning is done (nothing to decide)
DRIFTED = 1     # the drift is done: decide whether the list must be rebuilt
FORCES = 3      # the forces are summed: count the step
ROWS = 4        # a build's rows are built: overflow check, each member's flattening offset
FLATTENED = 5   # the rows are flattened: share the pairs out


@ti.data_oriented
class Team:
    """Shares and barriers (a mixin of Engine)."""

    def _alloc_team(self) -> None:
        t = self.team
        self.wmax_member = ti.field(ti.f64, t)  # each member's largest |v - u_ref|^2
        self.pair_lo = ti.field(ti.i32, t + 1)
        self.member_rows = ti.field(ti.i32, t)  # pairs in each member's rows (a team build)
        self.row_lo = ti.field(ti.i32, t + 1)  # where each member's rows start in the pairs
        self.bar_count = ti.field(ti.i32, ())
        self.bar_gen = ti.field(ti.i32, ())
        self.decision = ti.field(ti.i32, ())
        self.rebuild_now = ti.field(ti.i32, ())

    @ti.func
    def share(self, t, n):
        """[lo, hi) of n items for team member t."""
        return n * t // self.team, n * (t + 1) // self.team

    @ti.func
    def at_barrier(self, kind: ti.template()):
        """What the last member to reach a barrier does before releasing the others: after
        the drift (DRIFTED) the list-rebuild decision from the members' largest speeds; after
        the forces (FORCES) the step count; after the rows of a build (ROWS) the overflow check
        and the flattening offsets; after the flattening (FLATTENED) the pairs' shares; always
        the decision every member reads next."""
        if ti.static(kind == DRIFTED):
            wmax = self.wmax_member[0]
            for k in ti.static(range(1, self.team)):
                wmax = ti.max(wmax, self.wmax_member[k])
            self.rebuild_now[None] = self.age_list(wmax)
        if ti.static(kind == FORCES):
            self.steps[None] += 1
        if ti.static(kind == ROWS):  # rows built: overflow, or each member's offset for flattening
            if self.nl.overflowed_ti():
                self.status[None] = OVERFLOW
            self.row_lo[0] = 0
            for k in ti.static(range(self.team)):
                self.row_lo[k + 1] = self.row_lo[k] + self.member_rows[k]
        if ti.static(kind == FLATTENED):  # rows flattened: share the pairs out
            self.nl.n_pairs[None] = self.row_lo[self.team]
            self.split_pairs()
        self.decision[None] = self.status[None]

    @ti.func
    def barrier(self, gen, kind: ti.template()):
        """Wait until every member has arrived (generation ``gen``); returns the next one.  The
        reads and writes of the spin are atomics, so the compiler cannot hoist them and they
        order the members' plain writes before the release (x86 atomics are full fences)."""
        if ti.static(self.team == 1):
            self.at_barrier(kind)
        else:
            if ti.atomic_add(self.bar_count[None], 1) == self.team - 1:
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
        return gen + 1
