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
   guard: an overlap beyond ``max_overlap``.  In the serial mode a listed pair is skipped
   while it provably cannot touch: the list sums, drift by drift, a bound on how much any
   listed pair's separation can shrink (``closing_step``); a pair found apart by g at a check
   is not looked at again until that sum has grown by g.  A skipped pair's force is zero, so
   the trajectory is bit for bit the one that checks every pair (tests/test_pair_skip.py);
   between list builds nearly every pair is skipped.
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
  kicks its share of the spheres (slabs in y: ordering.py) and sums the forces of their rows,
  into the spheres' own buffer frc and, for a partner past its share's end (a thin band of
  slots), into its spill buffer; the drift goes in blocks of DRIFT_BLOCK spheres, and a
  member done with its own share takes its partner's remaining blocks (Team.drift_shared);
  the members meet at spin barriers (two a step, ~0.04 us each here) instead
  of launching parallel loops.  A barrier that spins for seconds means the members are not running
  at the same time; the launch then stops with ``ERR_TEAM`` and the driver restarts from the
  last good state with one thread.
* ``parallel`` (GPU, or several CPU threads): one step is a few parallel top-level loops over a
  full neighbour list, each sphere summing its own force (no atomics, no races).

With ``free_flight`` (``run.free_flight``, the default) positions live on a grid of the cell
(Integrator.step_of) and the serial mode with one thread runs the lazy schedule of
freeflight.py (``lazy``): the same steps, bit for bit, touching only the spheres and pairs that
can change (a few dozen of each a step in the paper's cell).

The trajectory is bit-identical run to run and between the two modes (serial with one thread):
rows of the list are sorted by index and every sphere receives its force terms in the same order
(flat walls, then partners by increasing index); the forces do not depend on when the list was
built, so neither the skin nor a restart from a checkpoint changes them.  A team of T threads
sums each sphere's force as (its buffer, summed by its own member) + (the spills of the
members before it, in order), a fixed order for a fixed T: bit-identical run to run for the
same T, equal to one thread to rounding.
"""

import taichi as ti

from . import freeflight
from .contact import SPHERE_MASS
from .forces import ForceAssembly
from .freeflight import FreeFlight, position_quantum
from .integrate import Integrator
from .neighbors import ListLifecycle, reference_shear  # noqa: F401  (re-exported)
from .ordering import SphereOrder
from .oriented import data_oriented
from .space import EngineSpace
from .state import (  # noqa: F401  (re-exported: the driver and the tests read them here)
    ERR_FAST,
    ERR_LEFT_CELL,
    ERR_NAN,
    ERR_OVERLAP,
    ERR_TEAM,
    OK,
    OVERFLOW,
    STATUS_TEXT,
    EngineState,
    any_differ,
    is_zero,
)
from .team import BINNED, DRIFTED, FLATTENED, FORCES, ROWS, SPIN_LIMIT, TEAM_SLOT, Team  # noqa: F401
from .units import DASHPOT_VELOCITIES, DIAMETER, RADIUS
from .units import MODES as UNIT_MODES

MODES = UNIT_MODES  # the stepping modes (units.MODES)
SAMPLE_NONE, SAMPLE_SERIES, SAMPLE_PROFILE = 0, 1, 2
"""What a lazy launch samples at its end (Engine.advance): nothing, a series row, a series row
with its profile row."""

QUIET_PATH = True  # False: every sphere's drift takes the full update (a reference for tests)


@data_oriented
class Engine(EngineState, SphereOrder, EngineSpace, ForceAssembly, Integrator, ListLifecycle, Team,
             FreeFlight):
    """One simulation's engine: its parts (state.py, forces.py, integrate.py, the list's
    lifecycle in neighbors.py, team.py) and, here, the schedules that put them together: the
    serial mode's persistent kernel (one thread or a team) and the parallel mode's loops.

    scene: a :class:`taichi_shear.scenes.Scene`; kn, gamma_pp, gamma_wall: contact stiffness and
    damping (pair and infinite-mass partner); dt: time step (d/V); skin: Verlet skin (d);
    max_overlap: the overlap guard (d); dtype: ti.f64 or ti.f32; mode: "serial" or "parallel";
    team: threads of the serial mode's persistent kernel (1 = one thread); dashpot: the
    velocity the dashpot reads (ForceAssembly.dashpot_velocity); free_flight: positions on a
    grid (f64) and, in the serial mode with one thread on a box that does not slide, the lazy
    schedule of freeflight.py (``lazy``).

    Built through :func:`taichi_shear.reuse.make`, a finished simulation's engine is set up
    again for the next one of the same configuration (its compiled kernels reused); only
    Python reads the attributes in ``PER_RUN``.
    """

    PER_RUN = ("scene", "dt")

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
        dashpot: str = "predicted",
        free_flight: bool = False,
    ):
        if mode not in MODES:
            raise ValueError(f"mode={mode!r} is not one of {MODES}")
        if team < 1 or (team > 1 and mode != "serial"):
            raise ValueError(f"team={team}: at least 1, and more only in serial mode")
        if dashpot not in DASHPOT_VELOCITIES:
            raise ValueError(f"dashpot={dashpot!r} is not one of {DASHPOT_VELOCITIES}")
        self.predict_dashpot = dashpot == "predicted"
        self.team = int(team)
        self.quiet_path = QUIET_PATH
        self.scene = scene
        self.mode = mode
        self.n_flow = scene.n_flow
        self.n_all = scene.n_flow + scene.n_wall
        self.dtype = dtype
        self.kn = float(kn)
        self.dt = float(dt)  # the kernels read it, and the dashpots, from self.coef
        self.skin, self.max_overlap = float(skin), float(max_overlap)
        self.half_skin = 0.5 * self.skin
        self.inv_mass = 1.0 / SPHERE_MASS
        self.sigma = DIAMETER  # contact distance of two spheres (d)
        self.radius = RADIUS
        self.periodic_y = bool(scene.periodic_y)
        self.flat_walls = bool(scene.flat_walls)
        self.y_lo, self.y_hi = float(scene.y_lo), float(scene.y_hi)  # the cell's y bounds
        planes = scene.flat_wall_planes  # walls.FlatWall: the planes the flat-wall forces use
        self.flat_lo = planes[0].y if planes else self.y_lo
        self.flat_hi = planes[1].y if planes else self.y_hi
        self.box = ti.Vector(list(scene.box), dt=dtype)
        self.row_capacity = row_capacity
        self.quantize = bool(free_flight) and dtype == ti.f64
        self.quantum = position_quantum(scene)
        self.inv_quantum = 1.0 / self.quantum
        self.lazy = (self.quantize and freeflight.LAZY and mode == "serial" and self.team == 1
                     and not scene.space.sliding)
        # the parts' fields, each allocated by its part
        self._alloc_state(scene, dtype)
        self._alloc_order()
        self._alloc_space(scene)
        self._alloc_coefficients(dtype, gamma_pp, gamma_wall)
        self._alloc_list(scene, row_capacity)
        self._alloc_team_buffers(dtype)
        self._alloc_team()
        self._alloc_freeflight()
        self.members[None] = self.team

    @ti.func
    def member_rebuild(self, t, lo, hi, gen):
        """The team's list build: member 0 bins the spheres, each member builds and then
        flattens its own rows (at the offset of the rows before them), and the pairs are
        shared out again.  The same list as rebuild_body, in the same order."""
        if t == 0:
            self.bin_spheres(True)
        gen = self.barrier(gen, BINNED, t)
        n, longest = 0, 0
        for i in range(lo, hi):
            longest = ti.max(longest, self.nl.build_row(i, self.x, self.box,
                                                         self.member_shift(t)))
            n += self.nl.count[i]
        self.nl.note_row(longest)
        self.member_rows[t] = n
        self.set_reach(t)
        gen = self.barrier(gen, ROWS, t)
        if self.decision[None] == OK:
            self.nl.flatten_range(lo, hi, self.row_lo[t])
        return self.barrier(gen, FLATTENED, t)

    @ti.func
    def member_steps(self, t, nsteps):
        """Team member t's share of nsteps whole steps (all of them with one member)."""
        lo, hi = self.share(t, self.n_flow)
        wlo, whi = self.share(t, self.n_all - self.n_flow)
        gen = ti.atomic_add(self.bar_gen[None], 0)
        step0 = self.steps[None]  # read before any member's first FORCES barrier counts a step
        for s in range(nsteps):
            if self.decision[None] == OK:
                self.set_shift(t, step0 + s + 1)
                if ti.static(self.team > 1):
                    w2 = self.drift_shared(t, s > 0)
                    dt = self.coef[None].dt
                    for i in range(self.n_flow + wlo, self.n_flow + whi):
                        w2 = ti.max(w2, self.drift_wall(i, t, dt))
                    self.wmax_member[t] = ti.cast(w2, ti.f64)
                else:
                    self.wmax_member[t] = self.drift_range(lo, hi, self.n_flow + wlo,
                                                           self.n_flow + whi, s > 0, t)
                gen = self.barrier(gen, DRIFTED, t)
                if self.decision[None] == OK and self.rebuild_now[None] != 0:
                    gen = self.member_rebuild(t, lo, hi, gen)
                if self.decision[None] == OK:
                    self.forces_member(t)
                    gen = self.barrier(gen, FORCES, t)
                    if self.decision[None] == OK and s == nsteps - 1:
                        for i in range(lo, hi):
                            self.kick_one(i)
        if ti.static(self.team > 1):
            if t == 0:  # every member's wall sums were written before its last barrier
                for k in range(self.wall_sinks - 1):  # in sink order: the same run to run
                    for w in range(2):
                        if not is_zero(self.wall_extra[k, w]):
                            self.wall_force[w] += self.wall_extra[k, w]
                            self.wall_extra[k, w] = ti.Vector([0.0, 0.0, 0.0], dt=ti.f64)

    @ti.kernel
    def _advance_serial(self, nsteps: ti.i32):
        """nsteps whole steps, by one thread or a team; the kick of each step is fused with the
        next step's drift and the last kick closes the launch, so between launches the state is
        at a step boundary."""
        ti.loop_config(serialize=self.team == 1, block_dim=TEAM_SLOT)
        for slot in range(self.members[None] * TEAM_SLOT):
            if slot % TEAM_SLOT == 0:
                self.member_steps(slot // TEAM_SLOT, nsteps)

    @ti.kernel
    def _advance_lazy(self, nsteps: ti.i32) -> (ti.i64, ti.i32):
        """:meth:`lazy_launch` alone (no measurement row); returns (steps done, status).  A
        launch with a row is the sampler's kernel (DeviceSampler._advance_engine)."""
        self.lazy_launch(nsteps)
        return self.steps[None] - self.steps_good[None], self.status[None]

    @ti.func
    def lazy_launch(self, nsteps):
        """At a kernel's top level: the state backed up (keep_good's copy; steps_good is then
        the launch's first step), then nsteps whole steps of the lazy schedule
        (freeflight.py), one thread, going on from the last launch's lazy state where it
        can (FreeFlight.ff_steps).  The launch's arguments are only what changes from launch
        to launch: on the host each costs ~4 us, and a kernel's template argument ~11 us, per
        launch of ~2 ms; its results come back as the kernel's return values, not as field
        reads (~6 us each), and the backup is no launch of keep_good's own (~30 us)."""
        ti.loop_config(serialize=True)
        for _ in range(1):
            self.keep_state()
            self.decision[None] = self.status[None]
            self.ff_steps(nsteps)

    @ti.kernel
    def _restart_serial(self, close: ti.template()):
        """The one copy of the serial restart sequence: rebuild the list, start every force
        buffer (with the flat walls), sum the pair forces, then either the t = 0 accelerations
        (``close`` False: priming) or the closing kick of an interrupted step and its count
        (``close`` True: after a reallocation, whose buffers did not survive)."""
        ti.loop_config(serialize=True)
        for _ in range(1):
            ahead = 0
            if ti.static(close):
                ahead = 1  # the interrupted step's drift was done
            self.set_shift(0, self.steps[None] + ahead)
            self.rebuild_body()
            if self.status[None] == OK:
                for i in range(self.n_flow):
                    self.init_force(i)
                self.forces_serial()
                if ti.static(close):
                    for i in range(self.n_flow):
                        self.kick_one(i)
                    self.steps[None] += 1
                else:
                    for i in range(self.n_flow):
                        self.acc[i] = self.frc[i] * self.inv_mass

    @ti.kernel
    def _kick_drift_parallel(self, kick: ti.i32) -> ti.i32:
        """One drift of every sphere; returns 1 when the list must be rebuilt."""
        self.set_shift(0, self.steps[None] + 1)
        w2 = 0.0
        for i in range(self.n_all):
            d2 = 0.0
            if i < self.n_flow:
                d2 = ti.cast(self.drift_flowing(i, kick != 0, 0, 0, self.coef[None].dt), ti.f64)
            else:
                d2 = ti.cast(self.drift_wall(i, 0, self.coef[None].dt), ti.f64)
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

    @ti.kernel
    def _set_shift_now(self, ahead: ti.i32):
        self.set_shift(0, self.steps[None] + ahead)

    def _restart(self, close: bool) -> None:
        """Rebuild, start the buffers, sum the forces, then prime (``close`` False) or close
        the interrupted step (True): :meth:`_restart_serial`, or the same in parallel loops."""
        self.ff_forget()
        if self.mode == "serial":
            self._restart_serial(close)
            return
        self._set_shift_now(1 if close else 0)
        self._rebuild_parallel()
        if self.status[None] == OK:
            self._init_forces_parallel()
            self._forces_parallel()  # counts a step
            if close:
                self._kick_parallel()
            else:
                self.steps[None] -= 1  # priming is not a step
                self._acc_from_forces()

    def prime(self) -> None:
        """Build the list and the t = 0 accelerations (v_pred = v: acc is zero before this)."""
        self.acc.fill(0.0)
        self._restart(close=False)

    @ti.kernel
    def _rebuild_serial(self):
        ti.loop_config(serialize=True)
        for _ in range(1):
            self.set_shift(0, self.steps[None])
            self.rebuild_body()

    def rebuild(self) -> None:
        """Rebuild the neighbour list now, at a step boundary (nothing else changes)."""
        self.ff_forget()
        if self.mode == "serial":
            self._rebuild_serial()
        else:
            self._set_shift_now(0)
            self._rebuild_parallel()

    def advance(self, nsteps: int, sample: int = 0, sampler=None) -> int:
        """Back up the state (keep_good: what a run that fails goes back to), then run up to
        nsteps steps; stops early when a guard fires (see ``status``; its code after the
        launch is ``launch_status``). Returns the number of steps completed.  The lazy
        schedule only: ``sampler`` (a DeviceSampler of this engine) fills a row at the
        launch's end if ``sample`` (SAMPLE_SERIES or SAMPLE_PROFILE) and the steps completed
        with no guard fired (``status`` OK); pass the same sampler for every launch of a run
        (each sampler compiles its own variant of the kernel, the first time it is passed;
        None: the variant without).  nsteps 0 compiles the kernel."""
        if nsteps <= 0:
            if self.mode == "serial":
                self._step_kernel(0, 0, sampler)  # compiles the kernel
            return 0
        if self.mode == "serial" and self.lazy:
            done, self.launch_status = self._step_kernel(nsteps, sample, sampler)
            return done
        self.keep_good()
        if self.mode == "serial":
            before = int(self.steps[None])
            self.decision[None] = self.status[None]
            self._step_kernel(nsteps, sample, sampler)
            done = int(self.steps[None]) - before
        else:
            done = self._advance_parallel(nsteps)
        self.launch_status = self.status_code()
        return done

    def _step_kernel(self, nsteps: int, sample: int, sampler):
        """The serial mode's launch: the lazy schedule's (the engine's kernel, or with a row the
        sampler's; either returns (steps done, status)) or the team's."""
        if self.lazy:
            if sampler is None:
                return self._advance_lazy(nsteps)
            return sampler._advance_engine(nsteps, sample)
        self._advance_serial(nsteps)
        return None

    def finish_interrupted_step(self) -> None:
        """Complete a step whose list build overflowed (after the driver reallocated): rebuild,
        then forces and the closing kick (the drift and the force buffers' start were done)."""
        self._restart(close=True)
