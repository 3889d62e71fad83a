"""Force assembly (a part of :class:`taichi_shear.engine.Engine`): the contact force of a listed
pair (the law itself is :func:`taichi_shear.contact.normal_force`), the flat walls, each
sphere's force buffer and, for a team of threads, the members' spill buffers and wall sums,
added in a fixed order (the sphere's buffer, then the spills of the members before it) so a
team's trajectory is the same run to run.
"""

import taichi as ti

from . import reuse, team
from .contact import normal_force
from .oriented import data_oriented
from .state import BOTTOM, ERR_OVERLAP, TOP, is_zero


@data_oriented
class ForceAssembly:
    """Pair, wall and buffer functions (a mixin of Engine)."""

    def _alloc_team_buffers(self, dtype) -> None:
        """A team's force buffers and wall sums (member 0 uses wall_force).  Each member adds
        the forces on its own share of the spheres to frc and those on a later member's
        spheres (the partners j > i of its pairs across the share's upper end) to its spill
        buffer frc_extra[t]; spill[t] holds [lo, hi) of the slots that can have a term there
        (a thin band of slots: the spheres are sorted in slabs of y)."""
        t = self.team
        self.frc_extra = reuse.vector(3, dtype, (max(1, t - 1), max(1, self.n_flow)))
        # wall sums: members 1.. (the pairs' reactions), then each drift block's (the flat
        # walls' reactions, Team.drift_shared): sinks 1, 2, ... (sink 0 is wall_force);
        # team.DRIFT_BLOCK read from its module as the kernels read it (a test may patch it)
        self.drift_blocks = -(-self.n_flow // team.DRIFT_BLOCK) if t > 1 else 0
        self.wall_sinks = t + t * self.drift_blocks
        self.wall_extra = reuse.vector(3, ti.f64, (max(1, self.wall_sinks - 1), 2))
        self.spill = reuse.field(ti.i32, (max(1, t - 1), 2))
        self.own_hi = reuse.field(ti.i32, t)  # the end of the slots member t adds to frc

    @ti.func
    def dashpot_velocity(self, j):
        """The velocity of sphere j the dashpot reads at t + dt (contact.dashpot): "predicted",
        v(t + dt) predicted from the half-step velocity and the old acceleration; "half_step",
        the half-step velocity v(t + dt/2) itself, as LAMMPS's pair gran/hooke reads it.  Wall
        spheres move at their constant wall velocity."""
        v = self.v[j]
        if ti.static(self.predict_dashpot):
            if j < self.n_flow:
                v += self.coef[None].half_dt * self.acc[j]
        return v

    @ti.func
    def dashpot_vy(self, vy, ay):
        """The y-velocity the dashpot reads from a half-step vy and acceleration ay (see
        :meth:`dashpot_velocity`)."""
        out = vy
        if ti.static(self.predict_dashpot):
            out = vy + self.coef[None].half_dt * ay
        return out

    @ti.func
    def flat_wall_forces(self, y, vy):
        """y-forces (rho_p d^2 V^2) of the bottom and top flat walls on a sphere at height y with
        dashpot y-velocity vy (zero when it does not touch them); branch-free."""
        f_lo = ti.cast(0.0, self.dtype)
        f_hi = ti.cast(0.0, self.dtype)
        if ti.static(self.flat_walls):
            d_lo = self.radius - (y - self.flat_lo)
            gamma = self.coef[None].gamma_wall
            f_lo = ti.select(d_lo > 0.0, normal_force(d_lo, vy, self.kn, gamma), 0.0)
            d_hi = self.radius - (self.flat_hi - y)
            f_hi = ti.select(d_hi > 0.0, -normal_force(d_hi, -vy, self.kn, gamma), 0.0)
        return ti.Vector([f_lo, f_hi])

    @ti.func
    def flat_wall_force(self, y, vy):
        f = self.flat_wall_forces(y, vy)
        return f[0] + f[1]

    @ti.func
    def wall_add(self, sink, w, f):
        """Add f to wall w's force sum: wall_force for sink 0 (one thread, team member 0's
        pairs), else the team's sum ``sink`` (member ``sink``'s pairs, or a drift block's:
        :meth:`Team.block_sink`), added to wall_force in sink order at the launch's end."""
        if ti.static(self.team == 1):
            self.wall_force[w] += ti.cast(f, ti.f64)  # atomic: the parallel mode's loops share it
        else:  # one member writes each sum: a plain add (``+=`` is a locked one in a team)
            if sink == 0:
                self.wall_force[w] = self.wall_force[w] + ti.cast(f, ti.f64)
            else:
                self.wall_extra[sink - 1, w] = self.wall_extra[sink - 1, w] + ti.cast(f, ti.f64)

    @ti.func
    def force_add(self, t, i, f):
        """Add f to flowing sphere i's force buffer: frc when i is in member t's share (every
        sphere is, with one thread), else member t's spill buffer."""
        if ti.static(self.team == 1):
            self.frc[i] += f
        else:  # only member t writes these slots while the forces are summed: plain adds
            if i < self.own_hi[t]:
                self.frc[i] = self.frc[i] + f
            else:
                self.frc_extra[t, i] = self.frc_extra[t, i] + f

    @ti.func
    def force_sum(self, i):
        """Sphere i's summed force: frc, then the earlier members' spill buffers in order where
        their bands reach i."""
        f = self.frc[i]
        if ti.static(self.team > 1):
            for k in ti.static(range(self.team - 1)):
                if self.in_spill(k, i):
                    f += self.frc_extra[k, i]
        return f

    @ti.func
    def in_spill(self, k, i):
        """Whether member k's spill buffer can hold a term of slot i."""
        return (i >= self.spill[k, 0]) & (i < self.spill[k, 1])

    @ti.func
    def clear_extra_forces(self, i):
        """Empty the spill buffers of sphere i for the next step."""
        if ti.static(self.team > 1):
            for k in ti.static(range(self.team - 1)):
                if self.in_spill(k, i):
                    if not is_zero(self.frc_extra[k, i]):
                        self.frc_extra[k, i] = ti.Vector([0.0, 0.0, 0.0], dt=self.dtype)

    @ti.func
    def total_force(self, i):
        """Sphere i's summed force, emptying the spill buffers for the next step."""
        f = self.force_sum(i)
        self.clear_extra_forces(i)
        return f

    @ti.func
    def init_force(self, i):
        """Start sphere i's force buffer with the flat-wall force (the first term of its sum);
        its drift reads its buffers from here on (``calm``)."""
        self.calm[i] = ti.cast(0, ti.i8)
        vy = self.dashpot_velocity(i)[1]
        self.frc[i] = ti.Vector([0.0, self.flat_wall_force(self.x[i][1], vy), 0.0], dt=self.dtype)

    @ti.func
    def flat_wall_reaction(self, sink, f_lo, f_hi):
        """Add minus the flat walls' y-forces on a sphere to the walls' sums (``sink``:
        :meth:`wall_add`)."""
        if ti.static(self.flat_walls):
            if f_lo != 0.0:
                self.wall_add(sink, BOTTOM, ti.Vector([0.0, -f_lo, 0.0]))
            if f_hi != 0.0:
                self.wall_add(sink, TOP, ti.Vector([0.0, -f_hi, 0.0]))

    @ti.func
    def pair_force(self, i, j, xi, react: ti.template(), t):
        """Contact force on flowing sphere i (position xi) from sphere j; zero when they do not
        touch.  With ``react`` (half list) f is also added to sphere i's buffer and -f to a
        flowing j's (team member t's buffers).  A contact makes both spheres not calm (a
        flowing j).  Velocities are read only for a contact (most listed pairs do not
        touch)."""
        f = ti.Vector([0.0, 0.0, 0.0], dt=self.dtype)
        xj = self.x[j]
        d = self.pair_displacement(xi, xj, t)
        r2 = d.norm_sqr()
        if r2 < self.sigma * self.sigma:
            r = ti.sqrt(r2)
            nij = d / r
            delta = self.sigma - r
            if delta > self.max_overlap:
                self.fail(ERR_OVERLAP, i, delta)
            gamma = self.coef[None].gamma_pp if j < self.n_flow else self.coef[None].gamma_wall
            vn = self.relative_velocity(self.dashpot_velocity(i), self.dashpot_velocity(j),
                                        xi, xj).dot(nij)
            f = normal_force(delta, vn, self.kn, gamma) * nij
            self.stir(i)
            if j >= self.n_flow:  # a wall sphere: its wall takes -f (time-summed for stresses)
                self.wall_add(t, self.wall_of[j - self.n_flow], -f)
            if ti.static(react):
                self.force_add(t, i, f)
                if j < self.n_flow:
                    self.stir(j)
                    self.force_add(t, j, -f)
        return f

    @ti.func
    def stir(self, i):
        """Flowing sphere i takes a contact force: its next drift reads its buffers (``calm``;
        the lazy schedule keeps no flags: Integrator.is_calm).  In a team two members may both
        write the same 0 (a member's pair and a spill)."""
        if ti.static(not self.lazy):
            if self.calm[i] != 0:
                self.calm[i] = ti.cast(0, ti.i8)

    @ti.func
    def row_force_full(self, i):
        """Full list: sphere i's started buffer plus the forces of its whole row."""
        xi = self.x[i]
        f = self.frc[i]
        for m in range(self.nl.count[i]):
            f += self.pair_force(i, self.nl.nbr[i, m], xi, False, 0)
        self.frc[i] = f

    @ti.func
    def listed_pair_force(self, p, t, c):
        """The force of listed pair p (half list, team member t's buffers), skipped while the
        pair provably cannot touch: its separation at its last check, less the closing travel
        since (neighbors.closing_step; ``c``, the sum ``closing`` read before the loop over the
        pairs, as drift_one's dt), is still above contact.  Contact forces of the pairs
        that are checked are the same as without the skip, and a skipped pair's force is
        zero, so the trajectory is bit for bit the same."""
        if ti.static(not self.pair_skip) or c >= self.nl.pair_arm[p]:
            i, j = self.nl.pair_i[p], self.nl.pair_j[p]
            xi = self.x[i]
            r2 = self.pair_displacement(xi, self.x[j], t).norm_sqr()
            if r2 < self.sigma * self.sigma:
                self.pair_force(i, j, xi, True, t)
            elif ti.static(self.pair_skip):
                self.nl.pair_arm[p] = c + (ti.sqrt(ti.cast(r2, ti.f64)) - self.sigma)

    @ti.func
    def forces_serial(self):
        """Half list, pair by pair in (i, j) order: the same summation order as the rows.  One
        thread, every force into frc (with a team, member 0 owns every slot meanwhile)."""
        if ti.static(self.team > 1):
            self.own_hi[0] = self.n_flow
        c = self.closing[None]
        for p in range(self.nl.n_pairs[None]):
            self.listed_pair_force(p, 0, c)
        if ti.static(self.team > 1):
            self.own_hi[0] = self.share(0, self.n_flow)[1]

    @ti.func
    def forces_member(self, t):
        """Team member t's run of the pairs: the rows of its share of the spheres (frc, and
        its spill buffer for partners past its share)."""
        c = self.closing[None]
        for p in range(self.pair_lo[t], self.pair_lo[t + 1]):
            self.listed_pair_force(p, t, c)
