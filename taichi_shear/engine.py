"""The Taichi time stepper: particle fields, contact forces and velocity-Verlet steps.

Layout: spheres 0..n_flow-1 are flowing; n_flow..n_all-1 are wall spheres, which have infinite mass
and move rigidly with their wall's prescribed velocity.  Flat walls (planes at y_lo and y_hi) act on
flowing spheres as infinite-mass partners.

One step (velocity Verlet; the dashpot sees the predicted velocity v_pred = v + dt/2 a ~ v(t+dt)):

1. drift, every sphere:  v <- v + dt/2 a;  x <- x + dt v.
   Guards: NaN/inf, a sphere leaving the cell, a one-step move longer than skin/2.
   A quiet sphere (no force, no acceleration, inside the cell, off the flat walls: most of
   them, most of the time) only moves; its test is one branch and its only store is x.
2. The list is rebuilt when a pair outside it could have closed in to contact: the bound
   (``age_list``) sums dt max_i |v_i - u_ref(y_i)| over the drifts since the build, with u_ref
   the straight shear profile between the walls (``reference_shear``), and allows for what
   u_ref itself does to a pair.  Rigid walls then do not age the list, and in a shear cell it
   lasts ~4x longer than with max_i |v_i| (conservative: never late).
3. forces, every flowing sphere: F(x, v_pred) with v_pred = v + dt/2 a_old;
   guard: an overlap beyond ``max_overlap``.
4. kick, every flowing sphere: a <- F/m;  v <- v + dt/2 a.  Within a launch this kick is fused
   with the next step's drift (one pass over the spheres); the last kick closes the launch, so
   between launches the state is at a step boundary.

Using v_pred rather than the half-step velocity in the dashpot brings the measured restitution of
a pair within 0.5 % of e at t_c/30 for e >= 0.5 (docs/accuracy.md; tests/test_contact.py).
The force of the flowing spheres on each wall is summed every step (``wall_force``) for the
wall stresses.

Two modes run the same per-sphere functions:

* ``serial`` (CPU default): ``advance(n)`` runs n whole steps inside one kernel whose outer loop is
  serialized, over a half neighbour list flattened into (i, j) pairs (each flowing pair once,
  Newton's third law).  On this CPU a parallel loop costs ~100 us to launch, more than a whole
  step of the paper's cell, so one launch per n steps on one thread beats parallel loops.
  With ``team`` > 1 threads the same kernel runs as one persistent team: each member drifts and
  kicks its share of the spheres and sums the forces of its share of the pairs into its own
  buffer; the members meet at spin barriers (two a step, ~0.04 us each here) instead of
  launching parallel loops.  A barrier that spins for seconds means the members are not running
  at the same time; the launch then stops with ``ERR_TEAM`` and the driver restarts from the
  last good state with one thread.
* ``parallel`` (GPU, or several CPU threads): one step is a few parallel top-level loops over a
  full neighbour list, each sphere summing its own force (no atomics, no races).

The trajectory is bit-identical run to run and between the two modes (serial with one thread):
rows of the list are sorted by index and every sphere receives its force terms in the same order
(flat walls, then partners by increasing index); the forces do not depend on when the list was
built, so neither the skin nor a restart from a checkpoint changes them.  A team of T threads
sums each sphere's force as (its member-0 buffer) + (member 1's) + ..., a fixed order for a
fixed T: bit-identical run to run for the same T, equal to one thread to rounding.
"""

import numpy as np
import taichi as ti

from .contact import SPHERE_MASS, normal_force
from .neighbors import NeighborList
from .space import displacement, wrap_position
from .units import DIAMETER, RADIUS
from .units import MODES as UNIT_MODES

# status codes written by the guards (0 = running normally)
OK = 0
ERR_NAN = 1
ERR_LEFT_CELL = 2
ERR_FAST = 3
ERR_OVERLAP = 4
OVERFLOW = 5
ERR_TEAM = 6
STATUS_TEXT = {
    ERR_NAN: "position or velocity is NaN or inf",
    ERR_LEFT_CELL: "sphere left the cell",
    ERR_FAST: "one-step displacement outran half the neighbour-list skin",
    ERR_OVERLAP: "overlap beyond the bound max_overlap",
    OVERFLOW: "neighbour-list capacity overflow",
    ERR_TEAM: "the threads of a serial team did not run concurrently",
}
MODES = UNIT_MODES  # the stepping modes (units.MODES)
# The team kernel's top-level loop gives each member TEAM_SLOT iterations (block_dim), of which
# only the first works: Taichi's CPU runtime ran two 1-iteration blocks on one thread, two
# 512-iteration blocks on two.
TEAM_SLOT = 512
QUIET_PATH = True  # False: every sphere's drift takes the full update (a reference for tests)
SPIN_LIMIT = 1 << 27  # barrier spins (~3 s) before a member concludes the team is not concurrent


@ti.data_oriented
class Engine:
    """Fields and kernels of one simulation.

    scene: a :class:`taichi_shear.scenes.Scene`; kn, gamma_pp, gamma_wall: contact stiffness and
    damping (pair and infinite-mass partner); dt: time step (d/V); skin: Verlet skin (d);
    max_overlap: the overlap guard (d); dtype: ti.f64 or ti.f32; mode: "serial" or "parallel";
    team: threads of the serial mode's persistent kernel (1 = one thread).
    """

    def __init__(
        self,
        scene,
        kn: float,
        gamma_pp: float,
        gamma_wall: float,
        dt: float,
        skin: float,
        max_overlap: float,
        dtype=ti.f64,
        mode: str = "serial",
        row_capacity: int = 48,
        team: int = 1,
    ):
        if mode not in MODES:
            raise ValueError(f"mode={mode!r} is not one of {MODES}")
        if team < 1 or (team > 1 and mode != "serial"):
            raise ValueError(f"team={team}: at least 1, and more only in serial mode")
        self.team = int(team)
        self.quiet_path = QUIET_PATH
        self.scene = scene
        self.mode = mode
        self.n_flow = scene.n_flow
        self.n_all = scene.n_flow + scene.n_wall
        self.dtype = dtype
        self.kn, self.gamma_pp, self.gamma_wall = float(kn), float(gamma_pp), float(gamma_wall)
        self.dt, self.half_dt = float(dt), 0.5 * float(dt)
        self.skin, self.max_overlap = float(skin), float(max_overlap)
        self.half_skin = 0.5 * self.skin
        self.inv_mass = 1.0 / SPHERE_MASS
        self.sigma = DIAMETER  # contact distance of two spheres (d)
        self.radius = RADIUS
        self.huge = 1e30  # |x| beyond this (or NaN, which fails every comparison) is a blow-up
        self.periodic_y = bool(scene.periodic_y)
        self.flat_walls = bool(scene.flat_walls)
        self.y_lo, self.y_hi = float(scene.y_lo), float(scene.y_hi)  # the cell's y bounds
        planes = scene.flat_wall_planes  # walls.FlatWall: the planes the flat-wall forces use
        self.flat_lo = planes[0].y if planes else self.y_lo
        self.flat_hi = planes[1].y if planes else self.y_hi
        self.box = ti.Vector(list(scene.box), dt=dtype)
        self.row_capacity = row_capacity
        n = max(1, self.n_all)
        self.x = ti.Vector.field(3, dtype, n)
        self.v = ti.Vector.field(3, dtype, n)
        self.acc = ti.Vector.field(3, dtype, max(1, self.n_flow))
        self.frc = ti.Vector.field(3, dtype, max(1, self.n_flow))
        # copy of the state at the start of the current launch (the "last good" state)
        self.x_good = ti.Vector.field(3, dtype, n)
        self.v_good = ti.Vector.field(3, dtype, n)
        self.acc_good = ti.Vector.field(3, dtype, max(1, self.n_flow))
        self.steps_good = ti.field(ti.i64, ())
        # force of the flowing spheres on each wall (0 bottom, 1 top), summed over the steps
        # since the run began (reset_wall_sums, the driver's): observers read differences
        self.wall_force = ti.Vector.field(3, ti.f64, 2)
        self.wall_good = ti.Vector.field(3, ti.f64, 2)  # wall_force at the last keep_good
        self.wall_steps0 = 0
        self.wall_of = ti.field(ti.i32, max(1, scene.n_wall))
        if scene.n_wall:
            self.wall_of.from_numpy(np.asarray(scene.wall_id, dtype=np.int32))
        # the neighbour list's age: drifts since its build, and the sum over those drifts of
        # dt max_i |v_i - u_ref(y_i)| (d), the bound of age_list
        self.since_build = ti.field(ti.i32, ())
        self.list_travel = ti.field(ti.f64, ())
        self.ref_u0, self.ref_y0, self.ref_rate = reference_shear(scene)
        self.status = ti.field(ti.i32, ())
        self.err_index = ti.field(ti.i32, ())
        self.err_value = ti.field(ti.f64, ())
        self.steps = ti.field(ti.i64, ())
        # the team: per-member force buffers (member 0 uses frc) and wall sums (member 0 uses
        # wall_force), the spin barrier, and the decisions every member reads after a barrier
        t = self.team
        self.frc_extra = ti.Vector.field(3, dtype, (max(1, t - 1), max(1, self.n_flow)))
        self.wall_extra = ti.Vector.field(3, ti.f64, (max(1, t - 1), 2))
        self.wmax_member = ti.field(ti.f64, t)  # each member's largest |v - u_ref|^2
        self.pair_lo = ti.field(ti.i32, t + 1)
        self.member_rows = ti.field(ti.i32, t)  # pairs in each member's rows (a team build)
        self.row_lo = ti.field(ti.i32, t + 1)  # where each member's rows start in the pairs
        self.bar_count = ti.field(ti.i32, ())
        self.bar_gen = ti.field(ti.i32, ())
        self.decision = ti.field(ti.i32, ())
        self.rebuild_now = ti.field(ti.i32, ())
        self.nl = NeighborList(
            self.n_flow,
            self.n_all,
            scene.box,
            scene.y_lo,
            1.0 + self.skin,
            self.periodic_y,
            row_capacity,
            half=(mode == "serial"),
        )

    # ------------------------------------------------------------------ guards
    @ti.func
    def fail(self, code, i, value):
        """Record the first failure (code, sphere, value); later ones keep the first."""
        if self.status[None] == OK:
            self.status[None] = code
            self.err_index[None] = i
            self.err_value[None] = ti.cast(value, ti.f64)

    @ti.func
    def check_sphere(self, i, x, v2):
        """Guards on flowing sphere i after its drift (x: new position, v2: squared drift speed).
        Checking x alone catches a NaN or inf velocity too: x + dt v is then NaN or inf."""
        if not (ti.abs(x[0]) < self.huge and ti.abs(x[1]) < self.huge and ti.abs(x[2]) < self.huge):
            self.fail(ERR_NAN, i, x[1])
        elif ti.static(not self.periodic_y) and (x[1] < self.y_lo or x[1] > self.y_hi):
            self.fail(ERR_LEFT_CELL, i, x[1])
        elif v2 * self.dt * self.dt > self.half_skin * self.half_skin:
            self.fail(ERR_FAST, i, ti.sqrt(v2) * self.dt)

    # ------------------------------------------------------------------ per-sphere bodies
    @ti.func
    def predicted_velocity(self, j):
        """v(t + dt) predicted from the half-step velocity and the old acceleration (wall spheres
        move at their constant wall velocity)."""
        v = self.v[j]
        if j < self.n_flow:
            v += self.half_dt * self.acc[j]
        return v

    @ti.func
    def flat_wall_forces(self, y, vy):
        """y-forces (rho_p d^2 V^2) of the bottom and top flat walls on a sphere at height y with
        predicted y-velocity vy (zero when it does not touch them); branch-free."""
        f_lo = ti.cast(0.0, self.dtype)
        f_hi = ti.cast(0.0, self.dtype)
        if ti.static(self.flat_walls):
            d_lo = self.radius - (y - self.flat_lo)
            f_lo = ti.select(d_lo > 0.0, normal_force(d_lo, vy, self.kn, self.gamma_wall), 0.0)
            d_hi = self.radius - (self.flat_hi - y)
            f_hi = ti.select(d_hi > 0.0, -normal_force(d_hi, -vy, self.kn, self.gamma_wall), 0.0)
        return ti.Vector([f_lo, f_hi])

    @ti.func
    def flat_wall_force(self, y, vy):
        f = self.flat_wall_forces(y, vy)
        return f[0] + f[1]

    @ti.func
    def wall_add(self, t, w, f):
        """Add f to wall w's force sum (team member t's own sum when t > 0)."""
        if ti.static(self.team == 1):
            self.wall_force[w] += ti.cast(f, ti.f64)
        else:
            if t == 0:
                self.wall_force[w] += ti.cast(f, ti.f64)
            else:
                self.wall_extra[t - 1, w] += ti.cast(f, ti.f64)

    @ti.func
    def force_add(self, t, i, f):
        """Add f to flowing sphere i's force buffer (team member t's own buffer when t > 0)."""
        if ti.static(self.team == 1):
            self.frc[i] += f
        else:
            if t == 0:
                self.frc[i] += f
            else:
                self.frc_extra[t - 1, i] += f

    @ti.func
    def force_sum(self, i):
        """(sphere i's summed force: member 0's buffer, then the other members' in order;
        whether every buffer is empty: a sum of 0 from buffers that cancel is not)."""
        f = self.frc[i]
        empty = is_zero(f)
        if ti.static(self.team > 1):
            for k in ti.static(range(self.team - 1)):
                fk = self.frc_extra[k, i]
                f += fk
                empty = empty & is_zero(fk)
        return f, empty

    @ti.func
    def clear_extra_forces(self, i):
        """Empty the other members' buffers of sphere i for the next step."""
        if ti.static(self.team > 1):
            for k in ti.static(range(self.team - 1)):
                if not is_zero(self.frc_extra[k, i]):
                    self.frc_extra[k, i] = ti.Vector([0.0, 0.0, 0.0], dt=self.dtype)

    @ti.func
    def total_force(self, i):
        """Sphere i's summed force, emptying the other members' buffers for the next step."""
        f, _ = self.force_sum(i)
        self.clear_extra_forces(i)
        return f

    @ti.func
    def init_force(self, i):
        """Start sphere i's force buffer with the flat-wall force (the first term of its sum)."""
        vy = self.predicted_velocity(i)[1]
        self.frc[i] = ti.Vector([0.0, self.flat_wall_force(self.x[i][1], vy), 0.0], dt=self.dtype)

    @ti.func
    def kick_one(self, i):
        """Second half-kick of flowing sphere i from its summed force: v <- v + dt/2 F/m."""
        a = self.total_force(i) * self.inv_mass
        self.acc[i] = a
        self.v[i] += self.half_dt * a

    @ti.func
    def drift_flowing(self, i, kick, t):
        """Flowing sphere i: optionally the kick closing the previous step (from its summed force),
        then the first half-kick and drift of the next, the guards, and its force buffer started
        with the flat-wall force at the new position.  One pass over memory for both halves.
        t: the team member doing it.  Returns |v - u_ref(y)|^2 (V^2) for :meth:`age_list`.

        Most spheres touch nothing most of the time: no force, no acceleration, inside the cell
        and away from the flat walls.  Such a quiet sphere only moves (x += dt v: the same values
        the full update gives it), tested with one branch; the rest take :meth:`drift_busy`."""
        v, a = self.v[i], self.acc[i]
        f, empty = self.force_sum(i)
        x = self.x[i] + self.dt * v
        quiet = (empty & is_zero(a) & self.inside_periodic(x) & self.off_flat_walls(x[1])
                 & (v.norm_sqr() * self.dt * self.dt <= self.half_skin * self.half_skin))
        if ti.static(self.quiet_path):
            if quiet:
                self.x[i] = x
            else:
                x, v = self.drift_busy(i, kick, t, v, a, f)
        else:  # every sphere by the full update (QUIET_PATH off: the tests' reference)
            x, v = self.drift_busy(i, kick, t, v, a, f)
        return self.flow_deviation2(x, v)

    @ti.func
    def drift_busy(self, i, kick, t, v, a, f):
        """:meth:`drift_flowing` of a sphere that is not quiet, from its loaded v, acc and summed
        force f; writes a field only where its value changes.  Returns the new (x, v)."""
        self.clear_extra_forces(i)
        if kick:
            a_new = f * self.inv_mass
            if any_differ(a_new, a):
                self.acc[i] = a_new
            a = a_new
            v += self.half_dt * a
        v += self.half_dt * a
        self.v[i] = v
        x = wrap_position(self.x[i] + self.dt * v, self.box, self.periodic_y)
        self.x[i] = x
        self.check_sphere(i, x, v.norm_sqr())
        fw = self.flat_wall_forces(x[1], v[1] + self.half_dt * a[1])
        self.flat_wall_reaction(t, fw[0], fw[1])
        f_start = ti.Vector([0.0, fw[0] + fw[1], 0.0], dt=self.dtype)
        if any_differ(f_start, self.frc[i]):
            self.frc[i] = f_start
        return x, v

    @ti.func
    def inside_periodic(self, x):
        """Whether x lies in [0, L) along every periodic axis (no wrap needed; NaN is not)."""
        ok = (x[0] >= 0.0) & (x[0] < self.box[0]) & (x[2] >= 0.0) & (x[2] < self.box[2])
        if ti.static(self.periodic_y):
            ok = ok & (x[1] >= 0.0) & (x[1] < self.box[1])
        return ok

    @ti.func
    def off_flat_walls(self, y):
        """Whether a sphere at height y is clear of the flat walls (and so inside the cell)."""
        ok = True
        if ti.static(self.flat_walls):
            ok = (y >= self.flat_lo + self.radius) & (y <= self.flat_hi - self.radius)
        elif ti.static(not self.periodic_y):
            ok = (y >= self.y_lo) & (y <= self.y_hi)
        return ok

    @ti.func
    def drift_wall(self, i):
        """Wall sphere i moves rigidly with its wall; returns |v - u_ref(y)|^2 (V^2)."""
        v = self.v[i]
        x = wrap_position(self.x[i] + self.dt * v, self.box, self.periodic_y)
        self.x[i] = x
        return self.flow_deviation2(x, v)

    @ti.func
    def flow_deviation2(self, x, v):
        """|v - u_ref(y)|^2 for a sphere at x with velocity v (u_ref: :func:`reference_shear`)."""
        w = v
        w[0] -= self.ref_u0 + self.ref_rate * (x[1] - self.ref_y0)
        return w.norm_sqr()

    @ti.func
    def flat_wall_reaction(self, t, f_lo, f_hi):
        """Add minus the flat walls' y-forces on a sphere to the walls' sums."""
        if ti.static(self.flat_walls):
            if f_lo != 0.0:
                self.wall_add(t, 0, ti.Vector([0.0, -f_lo, 0.0]))
            if f_hi != 0.0:
                self.wall_add(t, 1, ti.Vector([0.0, -f_hi, 0.0]))

    @ti.func
    def drift_range(self, lo, hi, wlo, whi, kick, t):
        """Drift of flowing spheres lo..hi-1 and wall spheres wlo..whi-1 by one thread (the serial
        mode; ``kick``: close the previous step first).  Returns the largest |v - u_ref(y)|^2
        (V^2, f64) for :meth:`age_list`."""
        w2 = ti.cast(0.0, self.dtype)
        for i in range(lo, hi):
            w2 = ti.max(w2, self.drift_flowing(i, kick, t))
        for i in range(wlo, whi):
            w2 = ti.max(w2, self.drift_wall(i))
        return ti.cast(w2, ti.f64)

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
        self.list_travel[None] += self.dt * ti.sqrt(w2max)
        at = ti.abs(self.ref_rate) * self.dt * ti.cast(self.since_build[None], ti.f64)
        left = self.nl.r_list * (1.0 - at) - 2.0 * self.list_travel[None] * (1.0 + at)
        return 1 if left <= self.sigma else 0

    @ti.func
    def pair_force(self, i, j, xi, react: ti.template(), t):
        """Contact force on flowing sphere i (position xi) from sphere j; zero when they do not
        touch.  With ``react`` (half list) f is also added to sphere i's buffer and -f to a
        flowing j's (team member t's buffers).  Velocities are read only for a contact (most
        listed pairs do not touch)."""
        f = ti.Vector([0.0, 0.0, 0.0], dt=self.dtype)
        d = displacement(xi, self.x[j], self.box, self.periodic_y)
        r2 = d.norm_sqr()
        if r2 < self.sigma * self.sigma:
            r = ti.sqrt(r2)
            nij = d / r
            delta = self.sigma - r
            if delta > self.max_overlap:
                self.fail(ERR_OVERLAP, i, delta)
            gamma = self.gamma_pp if j < self.n_flow else self.gamma_wall
            vn = (self.predicted_velocity(i) - self.predicted_velocity(j)).dot(nij)
            f = normal_force(delta, vn, self.kn, gamma) * nij
            if j >= self.n_flow:  # a wall sphere: its wall takes -f (time-summed for stresses)
                self.wall_add(t, self.wall_of[j - self.n_flow], -f)
            if ti.static(react):
                self.force_add(t, i, f)
                if j < self.n_flow:
                    self.force_add(t, j, -f)
        return f

    @ti.func
    def row_force_full(self, i):
        """Full list: sphere i's started buffer plus the forces of its whole row."""
        xi = self.x[i]
        f = self.frc[i]
        for m in range(self.nl.count[i]):
            f += self.pair_force(i, self.nl.nbr[i, m], xi, False, 0)
        self.frc[i] = f

    # ------------------------------------------------------------------ list builds
    @ti.func
    def rebuild_body(self):
        """Bin every sphere and rebuild every row (serial inside a serial kernel; as parallel
        top-level loops when called directly from a kernel)."""
        self.bin_spheres()
        for i in range(self.n_flow):
            self.nl.build_row(i, self.x, self.box)
        if self.nl.overflowed_ti():
            self.status[None] = OVERFLOW
        elif ti.static(self.mode == "serial"):
            self.nl.flatten_rows()
            self.split_pairs()

    @ti.func
    def bin_spheres(self):
        """Start a list build: reset the list's age and bin every sphere into its cell."""
        self.nl.reset_needs()
        self.since_build[None] = 0
        self.list_travel[None] = 0.0
        for c in range(self.nl.ncell):
            self.nl.cell_count[c] = 0
        for i in range(self.n_all):
            self.nl.count_one(i, self.x[i])
        for _ in range(1):  # one thread (a single iteration), also inside a parallel kernel
            self.nl.prefix_sum()
        for i in range(self.n_all):
            self.nl.scatter_one(i)

    @ti.func
    def split_pairs(self):
        """Share the flattened pairs among the team members in equal contiguous runs."""
        n = self.nl.n_pairs[None]
        for k in range(self.team + 1):
            self.pair_lo[k] = ti.cast(ti.cast(n, ti.i64) * k // self.team, ti.i32)

    @ti.func
    def forces_serial(self):
        """Half list, pair by pair in (i, j) order: the same summation order as the rows."""
        for p in range(self.nl.n_pairs[None]):
            i = self.nl.pair_i[p]
            self.pair_force(i, self.nl.pair_j[p], self.x[i], True, 0)

    @ti.func
    def forces_member(self, t):
        """Team member t's run of the pairs, into its own buffers."""
        for p in range(self.pair_lo[t], self.pair_lo[t + 1]):
            i = self.nl.pair_i[p]
            self.pair_force(i, self.nl.pair_j[p], self.x[i], True, t)

    @ti.func
    def share(self, t, n):
        """[lo, hi) of n items for team member t."""
        return n * t // self.team, n * (t + 1) // self.team

    # ------------------------------------------------------------------ the team's barrier
    @ti.func
    def at_barrier(self, kind: ti.template()):
        """What the last member to reach a barrier does before releasing the others: after
        the drift (kind 1) the list-rebuild decision from the members' largest speeds; after
        the forces (kind 3) the step count; after the rows of a build (4) the overflow check and
        the flattening offsets; after the flattening (5) the pairs' shares; always the decision
        every member reads next."""
        if ti.static(kind == 1):
            wmax = self.wmax_member[0]
            for k in ti.static(range(1, self.team)):
                wmax = ti.max(wmax, self.wmax_member[k])
            self.rebuild_now[None] = self.age_list(wmax)
        if ti.static(kind == 3):
            self.steps[None] += 1
        if ti.static(kind == 4):  # rows built: overflow, or each member's offset for flattening
            if self.nl.overflowed_ti():
                self.status[None] = OVERFLOW
            self.row_lo[0] = 0
            for k in ti.static(range(self.team)):
                self.row_lo[k + 1] = self.row_lo[k] + self.member_rows[k]
        if ti.static(kind == 5):  # rows flattened: share the pairs out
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

    @ti.func
    def member_rebuild(self, t, lo, hi, gen):
        """The team's list build: member 0 bins the spheres, each member builds and then
        flattens its own rows (at the offset of the rows before them), and the pairs are
        shared out again.  The same list as rebuild_body, in the same order."""
        if t == 0:
            self.bin_spheres()
        gen = self.barrier(gen, 0)
        n = 0
        for i in range(lo, hi):
            self.nl.build_row(i, self.x, self.box)
            n += self.nl.count[i]
        self.member_rows[t] = n
        gen = self.barrier(gen, 4)
        if self.decision[None] == OK:
            self.nl.flatten_range(lo, hi, self.row_lo[t])
        return self.barrier(gen, 5)

    @ti.func
    def member_steps(self, t, nsteps):
        """Team member t's share of nsteps whole steps (all of them with one member)."""
        lo, hi = self.share(t, self.n_flow)
        wlo, whi = self.share(t, self.n_all - self.n_flow)
        gen = ti.atomic_add(self.bar_gen[None], 0)
        for s in range(nsteps):
            if self.decision[None] == OK:
                self.wmax_member[t] = self.drift_range(lo, hi, self.n_flow + wlo,
                                                       self.n_flow + whi, s > 0, t)
                gen = self.barrier(gen, 1)
                if self.decision[None] == OK and self.rebuild_now[None] != 0:
                    gen = self.member_rebuild(t, lo, hi, gen)
                if self.decision[None] == OK:
                    self.forces_member(t)
                    gen = self.barrier(gen, 3)
                    if self.decision[None] == OK and s == nsteps - 1:
                        for i in range(lo, hi):
                            self.kick_one(i)
        if ti.static(self.team > 1):
            if t == 0:  # every member's wall sums were written before its last barrier
                for k in ti.static(range(self.team - 1)):
                    for w in range(2):
                        self.wall_force[w] += self.wall_extra[k, w]
                        self.wall_extra[k, w] = ti.Vector([0.0, 0.0, 0.0], dt=ti.f64)

    # ------------------------------------------------------------------ serial kernels (CPU)
    @ti.kernel
    def _advance_serial(self, nsteps: ti.i32):
        """nsteps whole steps, by one thread or a team; the kick of each step is fused with the
        next step's drift and the last kick closes the launch, so between launches the state is
        at a step boundary."""
        ti.loop_config(serialize=self.team == 1, block_dim=TEAM_SLOT)
        for slot in range(self.team * TEAM_SLOT):
            if slot % TEAM_SLOT == 0:
                self.member_steps(slot // TEAM_SLOT, nsteps)

    @ti.kernel
    def _prime_serial(self):
        ti.loop_config(serialize=True)
        for _ in range(1):
            self.rebuild_body()
            if self.status[None] == OK:
                for i in range(self.n_flow):
                    self.init_force(i)
                self.forces_serial()
                for i in range(self.n_flow):
                    self.acc[i] = self.frc[i] * self.inv_mass

    @ti.kernel
    def _finish_serial(self):
        ti.loop_config(serialize=True)
        for _ in range(1):
            self.rebuild_body()
            if self.status[None] == OK:
                for i in range(self.n_flow):
                    self.init_force(i)  # the buffers did not survive the reallocation
                self.forces_serial()
                for i in range(self.n_flow):
                    self.kick_one(i)
                self.steps[None] += 1

    # ------------------------------------------------------------------ parallel kernels (GPU)
    @ti.kernel
    def _kick_drift_parallel(self, kick: ti.i32) -> ti.i32:
        """One drift of every sphere; returns 1 when the list must be rebuilt."""
        w2 = 0.0
        for i in range(self.n_all):
            d2 = 0.0
            if i < self.n_flow:
                d2 = ti.cast(self.drift_flowing(i, kick != 0, 0), ti.f64)
            else:
                d2 = ti.cast(self.drift_wall(i), ti.f64)
            ti.atomic_max(w2, d2)
        return self.age_list(w2)

    @ti.kernel
    def _rebuild_parallel(self):
        self.rebuild_body()

    @ti.kernel
    def _forces_parallel(self):
        for i in range(self.n_flow):
            self.row_force_full(i)
        self.steps[None] += 1

    @ti.kernel
    def _kick_parallel(self):
        for i in range(self.n_flow):
            self.kick_one(i)

    @ti.kernel
    def _init_forces_parallel(self):
        for i in range(self.n_flow):
            self.init_force(i)

    @ti.kernel
    def _acc_from_forces(self):
        for i in range(self.n_flow):
            self.acc[i] = self.frc[i] * self.inv_mass

    def _advance_parallel(self, nsteps: int) -> int:
        done = 0
        for s in range(nsteps):
            expired = self._kick_drift_parallel(1 if s > 0 else 0)
            if self.status[None] != OK:
                break
            if expired:
                self._rebuild_parallel()
                if self.status[None] != OK:
                    break
            self._forces_parallel()
            done += 1
        if done and self.status[None] == OK:
            self._kick_parallel()
        return done

    # ------------------------------------------------------------------ public driver API
    def prime(self) -> None:
        """Build the list and the t = 0 accelerations (v_pred = v: acc is zero before this)."""
        self.acc.fill(0.0)
        if self.mode == "serial":
            self._prime_serial()
        else:
            self._rebuild_parallel()
            if self.status[None] == OK:
                self._init_forces_parallel()
                self._forces_parallel()
                self.steps[None] -= 1  # priming is not a step
                self._acc_from_forces()

    @ti.kernel
    def _rebuild_serial(self):
        ti.loop_config(serialize=True)
        for _ in range(1):
            self.rebuild_body()

    def rebuild(self) -> None:
        """Rebuild the neighbour list now (nothing else changes)."""
        if self.mode == "serial":
            self._rebuild_serial()
        else:
            self._rebuild_parallel()

    def advance(self, nsteps: int) -> int:
        """Run up to nsteps steps; stops early when a guard fires (see ``status``). Returns the
        number of steps completed."""
        if nsteps <= 0:
            if self.mode == "serial":
                self._advance_serial(0)  # compiles the kernel
            return 0
        if self.mode == "serial":
            before = int(self.steps[None])
            self.decision[None] = self.status[None]
            self._advance_serial(nsteps)
            return int(self.steps[None]) - before
        return self._advance_parallel(nsteps)

    def finish_interrupted_step(self) -> None:
        """Complete a step whose list build overflowed (after the driver reallocated): rebuild,
        then forces and the closing kick (the drift and the force buffers' start were done)."""
        if self.mode == "serial":
            self._finish_serial()
        else:
            self._rebuild_parallel()
            if self.status[None] == OK:
                self._init_forces_parallel()  # the buffers did not survive the reallocation
                self._forces_parallel()
                self._kick_parallel()

    @ti.kernel
    def keep_good(self):
        """Copy the current state into the backup fields, on the device (no transfer to NumPy);
        serialized in serial mode, where a parallel loop's launch would cost more than the copy."""
        ti.loop_config(serialize=self.mode == "serial")
        for i in range(self.n_all):
            self.x_good[i] = self.x[i]
            self.v_good[i] = self.v[i]
            if i < self.n_flow:
                self.acc_good[i] = self.acc[i]
        self.steps_good[None] = self.steps[None]
        for w in ti.static(range(2)):
            self.wall_good[w] = self.wall_force[w]

    def listed_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """(i, j) of the neighbour list, each flowing pair once (j > i) plus the wall partners."""
        nl = self.nl
        if self.mode == "serial":
            n = int(nl.n_pairs[None])
            pi, pj = np.empty(n, dtype=np.int32), np.empty(n, dtype=np.int32)
            if n:
                self._copy_pairs(n, pi, pj)
            return pi.astype(np.int64), pj.astype(np.int64)
        count, nbr = nl.count.to_numpy()[: self.n_flow], nl.nbr.to_numpy()[: self.n_flow]
        i = np.repeat(np.arange(self.n_flow), count)
        j = nbr[np.arange(nbr.shape[1])[None, :] < count[:, None]]
        keep = j > i
        return i[keep], j[keep]

    def wall_sums(self) -> tuple[np.ndarray, int]:
        """(summed force (2, 3) of the flowing spheres on the bottom and top walls, number of
        steps summed) since the last :meth:`reset_wall_sums`; read only."""
        total = np.empty((2, 3), dtype=np.float64)
        self._read_wall(total)
        return total, int(self.steps[None]) - self.wall_steps0

    def reset_wall_sums(self) -> None:
        """Start the wall sums again from zero at this step (the driver's call, at set-up)."""
        self.wall_force.from_numpy(np.zeros((2, 3)))
        self.wall_steps0 = int(self.steps[None])

    def good_state(self) -> dict:
        """The state saved by the last :meth:`keep_good` as NumPy arrays."""
        return {"x": self.x_good.to_numpy()[: self.n_all].astype(np.float64),
                "v": self.v_good.to_numpy()[: self.n_all].astype(np.float64),
                "acc": self.acc_good.to_numpy()[: self.n_flow].astype(np.float64),
                "step": int(self.steps_good[None]),
                "wall_force": self.wall_good.to_numpy().astype(np.float64)}

    # ------------------------------------------------------------------ state in and out
    def load(self, x: np.ndarray, v: np.ndarray, acc: "np.ndarray | None" = None) -> None:
        """Copy positions and velocities (n_all, 3) (and optionally accelerations) in."""
        self.x.from_numpy(_padded(x, self.x.shape[0], self.dtype))
        self.v.from_numpy(_padded(v, self.v.shape[0], self.dtype))
        if acc is not None:
            self.acc.from_numpy(_padded(acc, self.acc.shape[0], self.dtype))

    # Copies out go through small kernels writing into NumPy arrays (serialized in serial
    # mode): Field.to_numpy launches a parallel loop, which costs ~0.5 ms a call on this CPU.
    @ti.kernel
    def _copy_vectors(self, src: ti.template(), n: ti.i32, out: ti.types.ndarray()):
        ti.loop_config(serialize=self.mode == "serial")
        for i in range(n):
            for k in ti.static(range(3)):
                out[i, k] = src[i][k]

    @ti.kernel
    def _copy_pairs(self, n: ti.i32, out_i: ti.types.ndarray(), out_j: ti.types.ndarray()):
        ti.loop_config(serialize=True)
        for p in range(n):
            out_i[p] = self.nl.pair_i[p]
            out_j[p] = self.nl.pair_j[p]

    @ti.kernel
    def _read_wall(self, out: ti.types.ndarray()):
        ti.loop_config(serialize=True)
        for w in range(2):
            for k in ti.static(range(3)):
                out[w, k] = self.wall_force[w][k]

    def _vectors(self, field, n: int) -> np.ndarray:
        out = np.empty((n, 3), dtype=np.float64 if self.dtype == ti.f64 else np.float32)
        if n:
            self._copy_vectors(field, n, out)
        return out.astype(np.float64, copy=False)

    def positions(self) -> np.ndarray:
        return self._vectors(self.x, self.n_all)

    def velocities(self) -> np.ndarray:
        return self._vectors(self.v, self.n_all)

    def accelerations(self) -> np.ndarray:
        return self._vectors(self.acc, self.n_flow)

    def forces(self) -> np.ndarray:
        """Contact forces (n_flow, 3) of the last force evaluation."""
        return self._vectors(self.frc, self.n_flow)


@ti.func
def any_differ(a, b):
    """Whether two vectors differ in any component (branch-free)."""
    return (a[0] != b[0]) | (a[1] != b[1]) | (a[2] != b[2])


@ti.func
def is_zero(a):
    """Whether every component of a vector is 0 (NaN is not)."""
    return (a[0] == 0.0) & (a[1] == 0.0) & (a[2] == 0.0)


def reference_shear(scene) -> "tuple[float, float, float]":
    """(u0, y0, a) of the reference flow u_ref(y) = u0 + a (y - y0) along x that the neighbour
    list's displacements are measured against: the straight line through the two walls' mean
    heights and x-velocities (the rigid walls then do not age the list), or no flow where
    there are not two walls or y is periodic.  Any (u0, y0, a) keeps the list correct; this
    one keeps it valid longest in a shear cell."""
    walls = scene.bumpy_walls
    if scene.periodic_y or len(walls) != 2:
        return 0.0, 0.0, 0.0
    y0, y1 = walls[0].height, walls[1].height
    u0, u1 = walls[0].velocity[0], walls[1].velocity[0]
    if not y1 > y0:
        return 0.0, 0.0, 0.0
    return float(u0), float(y0), float((u1 - u0) / (y1 - y0))


def _padded(a: np.ndarray, n: int, dtype) -> np.ndarray:
    out = np.zeros((n, 3), dtype=np.float64 if dtype == ti.f64 else np.float32)
    out[: len(a)] = a
    return out
