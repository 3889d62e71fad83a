"""The integrator (a part of :class:`taichi_shear.engine.Engine`): velocity Verlet's drift and
kick of one sphere, the quiet path of a sphere that touches nothing, the moves of the rigid wall
spheres, and each sphere's deviation from the reference shear flow for the list's age.
"""

import taichi as ti

from .oriented import data_oriented
from .state import any_differ, is_zero


@data_oriented
class Integrator:
    """Drift and kick functions (a mixin of Engine)."""

    @ti.func
    def kick_one(self, i):
        """Second half-kick of flowing sphere i from its summed force: v <- v + dt/2 F/m.
        Written as a load and a store, not ``+=``: only i's own member kicks it, and in a
        team's parallel kernel ``+=`` on a field is an atomic add (three locked
        compare-and-swaps a sphere, ~4 % of the team's time in launches of 50 steps at
        N = 200,000)."""
        a = self.total_force(i) * self.inv_mass
        self.acc[i] = a
        self.v[i] = self.v[i] + self.coef[None].half_dt * a

    @ti.func
    def drift_flowing(self, i, kick, t, sink, dt):
        """:meth:`drift_one` of flowing sphere i; returns |v - u_ref(y)|^2 (V^2) for
        :meth:`age_list`."""
        x, v, _ = self.drift_one(i, kick, t, sink, dt)
        return self.flow_deviation2(x, v)

    @ti.func
    def drift_one(self, i, kick, t, sink, dt):
        """Flowing sphere i: optionally the kick closing the previous step (from its summed force),
        then the first half-kick and drift of the next, the guards, and its force buffer started
        with the flat-wall force at the new position.  One pass over memory for both halves.
        t: the team member doing it; sink: the wall sums that take the flat walls' reaction
        (ForceAssembly.wall_add); dt: the time step (d/V), read by the caller before its loop
        over the spheres (a field read inside the loop is read again every sphere in a team's
        parallel kernel, with the pointers to every field: the team's drift of a quiet sphere
        then took more instructions than one thread's).  Returns (x, v, quiet) after the drift.

        Most spheres touch nothing most of the time: no force, no acceleration, inside the cell
        and away from the flat walls.  Such a quiet sphere only moves (x += dt v: the same values
        the full update gives it), tested with one branch; the rest take :meth:`drift_busy`.
        Whether it has a force or an acceleration is its ``calm`` flag (one byte, kept by
        :meth:`drift_busy` and the contacts), so a quiet sphere's drift reads x, v and that
        byte, not its 48 bytes of force and acceleration: the drift streams every sphere
        through memory each step, and the step-by-step schedule ran 1.2-1.37x faster so, from
        the paper's cell to N = 10^6 (docs/benchmarks.md).  A flag of 0 on a
        sphere with neither (after a load) only sends it down the full update, which gives it
        the same values.  ``quiet`` says which path it took (the free flight of freeflight.py
        leaves a quiet sphere alone until something can change that)."""
        v = self.v[i]
        x = self.x[i] + self.step_by(v, dt)
        quiet = (self.is_calm(i) & self.in_quiet_region(x)
                 & (v.norm_sqr() * dt * dt <= self.half_skin * self.half_skin))
        if ti.static(self.quiet_path):
            if quiet:
                self.x[i] = x
            else:
                x, v = self.drift_busy(i, kick, t, sink, v)
        else:  # every sphere by the full update (QUIET_PATH off: the tests' reference)
            x, v = self.drift_busy(i, kick, t, sink, v)
            quiet = False
        return x, v, quiet

    @ti.func
    def step_of(self, v):
        """One drift's displacement dt v (d), on the position grid when positions are quantised
        (``quantum``, freeflight.position_quantum): then x + step_of(v) is exact, and n drifts
        of a sphere in free flight land where x + n step_of(v) does, bit for bit."""
        return self.step_by(v, self.coef[None].dt)

    @ti.func
    def step_by(self, v, dt):
        """:meth:`step_of` with the time step dt (d/V) read by the caller."""
        d = dt * v
        if ti.static(self.quantize):
            d = self.on_grid(d)
        return d

    @ti.func
    def on_grid(self, x):
        """x rounded to a nearest multiple of the position quantum (identity when it is one;
        floor(u + 1/2) compiles to one rounding instruction, where round() is a library call)."""
        return ti.floor(x * self.inv_quantum + 0.5) * self.quantum

    @ti.func
    def drift_busy(self, i, kick, t, sink, v):
        """:meth:`drift_flowing` of a sphere that is not quiet, from its loaded half-step
        velocity v; writes a field only where its value changes, and the sphere's ``calm``
        flag (not in the lazy schedule: :meth:`is_calm`): 1 when it leaves with no
        acceleration and no force started (the flat walls').
        Returns the new (x, v)."""
        a = self.acc[i]
        f = self.force_sum(i)
        self.clear_extra_forces(i)
        if kick:
            a_new = f * self.inv_mass
            if any_differ(a_new, a):
                self.acc[i] = a_new
            a = a_new
            v += self.coef[None].half_dt * a
        v += self.coef[None].half_dt * a
        x, v = self.wrap_state(self.x[i] + self.step_of(v), v, t)
        self.v[i] = v
        self.x[i] = x
        self.check_sphere(i, x, v.norm_sqr())
        fw = self.flat_wall_forces(x[1], self.dashpot_vy(v[1], a[1]))
        self.flat_wall_reaction(sink, fw[0], fw[1])
        f_start = ti.Vector([0.0, fw[0] + fw[1], 0.0], dt=self.dtype)
        if any_differ(f_start, self.frc[i]):
            self.frc[i] = f_start
        if ti.static(not self.lazy):
            calm = ti.cast(is_zero(a) & is_zero(f_start), ti.i8)
            if calm != self.calm[i]:
                self.calm[i] = calm
        return x, v

    @ti.func
    def is_calm(self, i):
        """Whether flowing sphere i has no force and no acceleration: its ``calm`` flag; in the
        free flight's lazy schedule (Engine.lazy: one thread, frc the only buffer) the two
        vectors themselves.  That schedule drifts only its active spheres, nearly all in
        contact, so it reads their force and acceleration anyway: a flag would save it no
        read and add a load and a store a drift and a contact, so it keeps none."""
        calm = False
        if ti.static(self.lazy):
            calm = is_zero(self.frc[i]) & is_zero(self.acc[i])
        else:
            calm = self.calm[i] != 0
        return calm

    @ti.func
    def in_quiet_region(self, x):
        """Whether a sphere at x needs no wrap and is clear of the flat walls (so inside the
        cell; NaN is not): :meth:`in_quiet_range` along every axis."""
        return (self.in_quiet_range(x[0], 0) & self.in_quiet_range(x[1], 1)
                & self.in_quiet_range(x[2], 2))

    @ti.func
    def in_quiet_range(self, c, k: ti.template()):
        """Whether coordinate c along axis k is in the quiet region: [0, L) along a periodic
        axis (no wrap needed); along y also clear of the flat walls, or inside [y_lo, y_hi]
        where y is bounded and there are none."""
        ok = True
        if ti.static(k != 1 or self.periodic_y):
            ok = (c >= 0.0) & (c < self.box[k])
        if ti.static(k == 1 and self.flat_walls):
            ok = ok & (c >= self.flat_lo + self.radius) & (c <= self.flat_hi - self.radius)
        elif ti.static(k == 1 and not self.periodic_y):
            ok = ok & (c >= self.y_lo) & (c <= self.y_hi)
        return ok

    @ti.func
    def drift_wall(self, i, t, dt):
        """Wall sphere i moves rigidly with its wall; returns |v - u_ref(y)|^2 (V^2)."""
        v = self.v[i]
        x, _ = self.wrap_state(self.x[i] + self.step_by(v, dt), v, t)
        self.x[i] = x
        return self.flow_deviation2(x, v)

    @ti.func
    def flow_deviation2(self, x, v):
        """|v - u_ref(y)|^2 for a sphere at x with velocity v (u_ref: :func:`reference_shear`)."""
        w = v
        w[0] -= self.ref_u0 + self.ref_rate * (x[1] - self.ref_y0)
        return w.norm_sqr()

    @ti.func
    def drift_range(self, lo, hi, wlo, whi, kick, t):
        """Drift of flowing spheres lo..hi-1 and wall spheres wlo..whi-1 by one thread (the serial
        mode; ``kick``: close the previous step first).  Returns the largest |v - u_ref(y)|^2
        (V^2, f64) for :meth:`age_list`."""
        w2 = ti.cast(0.0, self.dtype)
        dt = self.coef[None].dt
        for i in range(lo, hi):
            w2 = ti.max(w2, self.drift_flowing(i, kick, t, t, dt))
        for i in range(wlo, whi):
            w2 = ti.max(w2, self.drift_wall(i, t, dt))
        return ti.cast(w2, ti.f64)
