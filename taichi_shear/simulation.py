"""The driver: parameters -> scene -> engine -> launches, with read-only observers on triggers.

Schedule of :meth:`Simulation.run` (the driver owns it, as in HOOMD-blue):

1. Before each launch, the state is copied on the device as the last good state.
2. A launch runs ``min(run.steps_per_launch, steps left, steps to the next trigger)`` steps.
3. After it: a neighbour-list overflow is handled (capacities grown, fields reallocated, the
   interrupted step finished); any other guard writes the last good state to ``last_good.npz``
   in the output folder and raises :class:`SimulationError` naming the step, sphere and cause.
4. Observers whose interval divides the step count are called with the simulation; they read
   snapshots and never change the state.
5. A progress line (steps/s, simulated time, mean granular temperature) goes to stderr about once
   a second when ``run.progress`` is on.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable

import numpy as np

from . import backend, jit, reuse, scenes
from . import contact as C
from . import engine as E
from .measure import mean_temperature
from .params import ParameterError, Params
from .snapshot import Snapshot
from .team import team_is_losing

TEAM_PATIENCE = 3
"""Launches in a row the team must lose to one thread (team.team_is_losing) before the run
goes on with one thread: one slow launch (a page fault, another process's burst) is not enough,
a machine that stays busy is (three launches: a few tenths of a second at 1000 steps each)."""

GROWTH = 1.5
"""Factor by which a capacity that overflowed is grown beyond the size the build needed."""


class RunInterrupted(RuntimeError):
    """SIGINT or SIGTERM asked the run to stop; it stopped at a step boundary (``step``)."""

    def __init__(self, step: int, signal_name: str):
        self.step, self.signal_name = step, signal_name
        super().__init__(f"{signal_name} at step {step}")


class SimulationError(RuntimeError):
    """A guard stopped the run: ``step`` (the step that failed), ``sphere``, ``cause``, ``value``;
    ``saved`` is the path of the last good state, if one was written."""

    def __init__(self, step: int, sphere: int, cause: str, value: float, saved: str | None):
        self.step, self.sphere, self.cause, self.value, self.saved = step, sphere, cause, value, saved
        where = f"; last good state saved to {saved}" if saved else ""
        super().__init__(f"run stopped at step {step}: sphere {sphere}: {cause} "
                         f"(value {value:.6g}){where}")


BYTES_PER_SPHERE = 2500
"""Host memory (bytes) a CPU run takes per sphere, flowing or wall: measured as the peak
resident size of a periodic box at N = 10^5 and 4 x 10^5, (1015 - 382) MB / 3 x 10^5 = 2.1 kB,
rounded up (the neighbour rows, the state, the measurements, the NumPy scene)."""
BYTES_BASE = 400e6
"""Host memory (bytes) a CPU run takes whatever its size: the interpreter, Taichi, NumPy."""


def memory_estimate(p: Params) -> float:
    """Bytes of host memory a CPU run of ``p`` will need, from its sphere count alone."""
    s = p.scene
    n = 2 * s.copies if s.kind == "binary" else s.n
    if s.kind == "shear":
        from .walls import wall_sphere_count

        n += 2 * wall_sphere_count(s.wall, s.psi, s.lx, s.lz)
    return BYTES_BASE + n * BYTES_PER_SPHERE


def available_memory() -> float | None:
    """Bytes of memory this machine can give now (MemAvailable of /proc/meminfo), or None."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_memory(p: Params) -> None:
    """Refuse, before anything is placed or allocated, a CPU run that cannot fit in memory."""
    if p.run.arch != "cpu":
        return
    need, have = memory_estimate(p), available_memory()
    if have is not None and need > have:
        raise ParameterError(
            f"scene.n = {p.scene.n:,}: this scene needs about {need / 1e9:.1f} GB of memory "
            f"({BYTES_PER_SPHERE / 1e3:g} kB a sphere, walls included), and this machine has "
            f"{have / 1e9:.1f} GB available; allowed here: about "
            f"{max(0, int((have - BYTES_BASE) / BYTES_PER_SPHERE)):,} spheres in all")


def build_scene(p: Params, report=None) -> scenes.Scene:
    """The NumPy scene for the validated parameters (``report(text)``: how a slow placement
    goes, scenes.place_random)."""
    s = p.scene
    if s.kind == "shear":
        return scenes.shear_cell(s.n, s.psi, s.lx, s.lz, s.h, s.wall, s.init, s.init_fluct,
                                 s.wall_speed, s.seed, s.flat_walls, s.placement, report)
    if s.kind == "binary":
        return scenes.binary_collision(s.partner, s.speed, s.impact, copies=s.copies,
                                       phase_span=s.speed * p.time_step())
    if s.kind == "simple_shear":
        return scenes.simple_shear_box(s.n, s.phi, s.shear_rate, s.init_fluct, s.seed)
    return scenes.periodic_box(s.n, s.phi, s.temperature, s.seed)


def scene_key(scene: scenes.Scene) -> tuple:
    """What of a scene fixes an engine's compiled code, besides its state: the sizes, the box,
    the walls' ids and the flags (the engine's full configuration is compared as well)."""
    return (scene.name, scene.n_flow, scene.n_wall, tuple(float(b) for b in scene.box),
            float(scene.y_lo), float(scene.y_hi), bool(scene.periodic_y), bool(scene.flat_walls),
            scene.shear_rate, hash(np.asarray(scene.wall_id).tobytes()))


def derived_contact(p: Params) -> dict:
    """Contact values the run uses, in the units of the README."""
    g_pp, g_w = p.contact.damping()
    tc = p.contact.contact_time()
    return {
        "gamma_n": g_pp,
        "gamma_n_wall": g_w,
        "t_c": tc,
        "t_c_wall": C.contact_time(p.contact.kn, g_w, C.WALL_REDUCED_MASS),
        "dt": p.time_step(),
        "t_c_over_dt": tc / p.time_step(),
        "dt_stability_bound": C.stable_dt_bound(p.contact.kn),
        "e": p.contact.e,
        "e_wall": p.contact.wall_restitution(),
    }


class Simulation:
    """One run of one scene.  ``params`` are validated here, before any work."""

    def __init__(self, params: Params, out: str | None = None,
                 scene: scenes.Scene | None = None):
        """``scene``: the scene :func:`build_scene` made of ``params``, where the caller has it
        already (else it is built here)."""
        self.params = params.validate()
        check_memory(params)
        self.out = out
        r = params.run
        self.backend = backend.init(r.arch, r.precision, r.threads)
        self._clock0 = jit.CLOCK.reading()  # the compiles this simulation causes count as JIT
        self.optimised = params.optimised_kernels()  # run.kernels: its kernels' build
        backend.optimise_kernels(self.optimised)
        note = _SetupNotes(r.progress and params.scene.n >= LARGE_SCENE)
        if scene is None:
            note(f"placing {params.scene.n:,} spheres and the walls")
            scene = build_scene(params, note if note.on else None)
        self.scene = scene
        note(f"allocating the engine for {len(self.scene.x):,} spheres and compiling it")
        self.contact = derived_contact(params)
        self.dt = self.contact["dt"]
        self.mode = params.resolved_mode()
        self.observers: list[tuple[int, Callable]] = []
        # run_s: inside the stepping launches; observers_s: in the observers (measurements,
        # writers) between launches; steps: steps run; neither counts a kernel's compile, which
        # the compile clock gives (timing_summary: jit_s, kernels compiled and from the cache)
        self.timings = {"run_s": 0.0, "observers_s": 0.0, "steps": 0}
        self._observed_step: int | None = None  # the step count during an observer dispatch
        self.overflows = 0
        self.stop_requested: str | None = None  # set by a signal handler; checked between launches
        self.row_capacity = 48
        self.team = r.threads if self.mode == "serial" else 1
        self.team_losses = 0  # launches in a row in which the team was slower than one thread
        self.sort_every = params.resolved_sort_every()
        self._sorted_at: int | None = None  # the step of the last spatial sort
        self.engine = self._new_engine(self.row_capacity)
        self.engine.load(self.scene.x, self.scene.v)
        self.engine.prime()
        self._compiled: set = set()  # (engine, sampler) ids whose stepping kernel was compiled
        if not self.engine.lazy:  # the free flight's is compiled by the first run, with the
            self._compile(None)   # sampler its measurements give it (one compile, not two)
        note("ready")
        self.engine.reset_wall_sums()  # priming is not a step: start the wall sums empty
        self.engine.keep_good()
        self._raise_on_guard()

    # ------------------------------------------------------------------ engine
    def _new_engine(self, row_cap: int) -> E.Engine:
        """The engine for this run: a finished run's engine of the same configuration set up
        again where this process has one (taichi_shear.reuse: its kernels are not compiled
        again), else a new one."""
        g_pp, g_w = self.params.contact.damping()
        r, c = self.params.run, self.params.contact
        dtype = backend.dtype(r.precision)
        skin = self.params.list_skin()
        key = (scene_key(self.scene), c.kn, skin, r.max_overlap, str(dtype), self.mode,
               row_cap, self.team, c.dashpot, r.free_flight, self.optimised)
        return reuse.make(E.Engine, key, self.scene, c.kn, g_pp, g_w, self.dt, skin,
                          r.max_overlap, dtype, self.mode, row_cap, self.team, c.dashpot,
                          r.free_flight)

    def _grow(self) -> None:
        """Reallocate with room for what the overflowing build needed, then finish its step."""
        old = self.engine
        self.row_capacity = max(self.row_capacity, int(math.ceil(old.list_need() * GROWTH)))
        self.overflows += 1
        good = old.good_state()  # the new backup: the last good state and its wall sums
        now = {"x": old.positions(), "v": old.velocities(), "acc": old.accelerations(),
               "step": old.step_count(), "wall": old.wall_sums()[0]}
        new = self._new_engine(self.row_capacity)
        new.take_over(old, good, good["wall_force"], now)
        self.engine = new
        new.finish_interrupted_step()

    def _one_thread(self) -> None:
        """The team's threads did not run concurrently: go on with one thread from the state
        and wall sums at the start of the failed launch."""
        import warnings

        step = self.use_one_thread()
        warnings.warn(f"run.threads = {self.params.run.threads}: the threads did not run "
                      f"concurrently; continuing on one thread from step {step}",
                      RuntimeWarning, stacklevel=2)

    def use_one_thread(self) -> int:
        """Go on with a one-thread engine (its own kernel, not the team's with one member) from
        the last good state and its wall sums (the state at the start of the last launch, or
        of the run); returns that step.  The engine of a team that failed, and the bench's
        one-thread reference beside a team in the same process (taichi_shear.team_bench)."""
        old = self.engine
        good = old.good_state()
        self.team = 1
        self.engine = new = self._new_engine(self.row_capacity)
        new.take_over(old, good, good["wall_force"])
        new.rebuild()
        new.keep_good()
        return int(good["step"])

    def _watch_team(self, launch_s: float) -> None:
        """After a good launch of a team: if the longest barrier wait of a member says one
        thread would have been faster (team.team_is_losing) in TEAM_PATIENCE launches in a row,
        go on with one thread from here."""
        wait = float(self.engine.take_spins().max()) * self.engine.spin_seconds()
        self.team_losses = self.team_losses + 1 if team_is_losing(launch_s, wait, self.team) else 0
        if self.team_losses >= TEAM_PATIENCE:
            import warnings

            self.engine.one_member()
            self.team = 1
            warnings.warn(f"run.threads = {self.params.run.threads}: a member waited "
                          f"{wait / launch_s:.0%} of a launch at the barriers, slower than one "
                          f"thread would be; continuing on one thread from step {self.step}",
                          RuntimeWarning, stacklevel=3)

    # ------------------------------------------------------------------ state
    def set_state(self, x: np.ndarray, v: np.ndarray) -> None:
        """Replace positions and velocities (n_all, 3) at a step boundary and recompute the
        list and accelerations (wall spheres keep the velocities given here)."""
        self.engine.load(np.asarray(x, float), np.asarray(v, float))
        self.engine.keep_good()
        self.engine.prime()
        self._raise_on_guard()

    def restore(self, x: np.ndarray, v: np.ndarray, acc: np.ndarray, step: int,
                wall_force: np.ndarray | None = None, wall_steps: int = 0,
                order: np.ndarray | None = None) -> None:
        """Continue from a checkpointed step boundary: the state exactly as saved (the
        accelerations are not recomputed) and a fresh neighbour list.  The forces do not depend
        on when the list was built, so the run goes on bit for bit as if never interrupted.
        ``order``: the spheres' order in memory at the checkpoint (the engine's ``order``; None:
        their ids' order), so that the force sums keep their order too."""
        eng = self.engine
        eng.set_order(order)
        eng.load(np.asarray(x), np.asarray(v), np.asarray(acc))
        eng.steps[None] = int(step)
        eng.rebuild()
        eng.wall_force.from_numpy(np.zeros((2, 3)) if wall_force is None else wall_force)
        eng.wall_steps0 = int(step) - int(wall_steps)
        eng.keep_good()
        self._raise_on_guard()

    @property
    def step(self) -> int:
        """Steps completed (while the observers run, the count the run loop already holds: a
        read of the engine's counter costs a field read, ~7 us here, and observers only read)."""
        if self._observed_step is not None:
            return self._observed_step
        return self.engine.step_count()

    @property
    def time(self) -> float:
        return self.step * self.dt

    def snapshot(self, pairs: bool = False, acc: bool = True) -> Snapshot:
        """Copy of the state at a step boundary (the one place a Snapshot of a live run is
        built): positions, velocities, the wall sums, the accelerations (unless ``acc`` is
        False: the measurements do not need them) and, if ``pairs``, the neighbour list's
        candidate pairs."""
        eng = self.engine
        sums, steps = eng.wall_sums()
        step = self.step
        return Snapshot(eng.positions(), eng.velocities(), self.scene.n_flow, step,
                        step * self.dt, eng.accelerations() if acc else None, sums, steps,
                        eng.listed_pairs() if pairs else None)

    def wall_impulse(self) -> tuple[np.ndarray, int]:
        """(force (2, 3) of the flowing spheres on each wall summed over every step since the
        run began, steps summed): the driver's counter, read only; an observer takes the
        difference of two readings for an interval's mean force."""
        return self.engine.wall_sums()

    def flowing(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities of the flowing spheres."""
        n = self.scene.n_flow
        return self.engine.positions()[:n], self.engine.velocities()[:n]

    def mean_temperature(self) -> float:
        x, v = self.flowing()
        return mean_temperature(x, v, self.scene.gap)

    # ------------------------------------------------------------------ observers
    def attach(self, every: int, fn: Callable[[Simulation], None]) -> None:
        """Call fn(sim) every ``every`` steps (fn must only read)."""
        if every < 1:
            raise ValueError(f"observer interval every = {every} must be >= 1")
        self.observers.append((int(every), fn))

    def _steps_to_trigger(self, step: int) -> int:
        """Steps from ``step`` to the next observer's trigger."""
        return min((every - step % every for every, _ in self.observers), default=10**18)

    # ------------------------------------------------------------------ running
    def advance(self, steps: int) -> dict:
        """Advance exactly ``steps`` steps (observers called on their triggers); returns the
        timing summary.  The same as :meth:`run` with a step count."""
        return self.run(int(steps))

    def _compile(self, sampler) -> None:
        """Compile the stepping kernel (with ``sampler``'s row code: Engine.advance) unless this
        run did; the time counts as JIT."""
        key = (id(self.engine), id(sampler))
        if key not in self._compiled:
            say = self.params.run.progress
            if say:
                sys.stderr.write("compiling the stepping kernel ...")
                sys.stderr.flush()
            seconds, compiled, _ = jit.CLOCK.reading()
            self.engine.advance(0, 0, sampler)
            self._compiled.add(key)
            if say:
                took = jit.CLOCK.seconds - seconds
                how = ("compiled; Taichi's offline cache keeps it for later runs"
                       if jit.CLOCK.compiled > compiled else "from the cache")
                sys.stderr.write(f" {took:.1f} s ({how})\n")
                sys.stderr.flush()

    def _row_filler(self):
        """The first observer that lets the free flight's launches fill its rows
        (``launch_sampler``: Measurements), or None."""
        for _, fn in self.observers:
            if getattr(fn, "launch_sampler", None) is not None:
                return fn
        return None

    def run(self, steps: int | None = None) -> dict:
        """Advance ``steps`` steps (default run.steps). Returns the timing summary.  A launch
        that ends where a device Measurements samples fills its row itself, where the engine
        steps by the free flight (Engine.advance: no launch of the sampler's own)."""
        steps = self.params.run.steps if steps is None else int(steps)
        target = self.step + steps
        backend.optimise_kernels(self.optimised)  # what this run compiles: its own build
        filler = self._row_filler()
        self._compile(filler.launch_sampler(self) if filler is not None else None)
        progress = Progress(self, target) if self.params.run.progress else None  # after it
        step = self.step  # the engine's counter is read once a launch (a field read each)
        while step < target:
            sampler = filler.launch_sampler(self) if filler is not None else None
            self._sort_if_due(step)
            chunk = min(self.params.run.steps_per_launch, target - step,
                        self._steps_to_trigger(step), self._steps_to_sort(step))
            sample = filler.launch_sample(step + chunk) if sampler is not None else 0
            t0, c0 = time.perf_counter(), jit.CLOCK.seconds
            done = self.engine.advance(chunk, sample, sampler)  # it backs the state up first
            launch_s = time.perf_counter() - t0 - (jit.CLOCK.seconds - c0)  # less any compile
            self.timings["run_s"] += launch_s
            self.timings["steps"] += done
            code = self.engine.launch_status
            if sample and code == E.OK and done == chunk:
                filler.filled(step + done)
            if code == E.OVERFLOW:
                self.engine.clear_status()
                self._grow()  # it completes the interrupted step
                step, code = self.step, self.engine.status_code()
            elif code == E.ERR_TEAM:
                self._one_thread()
                step = self.step
                continue
            else:
                step += done
            if code != E.OK:
                self._raise_on_guard()
            if self.team > 1 and self.params.run.team_watch:
                self._watch_team(launch_s)
            if self.observers:
                t1, c1 = time.perf_counter(), jit.CLOCK.seconds
                self._observed_step = step
                try:
                    for every, fn in self.observers:
                        if step % every == 0:
                            fn(self)
                finally:
                    self._observed_step = None
                self.timings["observers_s"] += (time.perf_counter() - t1
                                                - (jit.CLOCK.seconds - c1))
            if progress:
                progress.update()
            if self.stop_requested:
                if progress:
                    progress.close()
                raise RunInterrupted(self.step, self.stop_requested)
        if progress:
            progress.close()
        return self.timing_summary()

    def _steps_to_sort(self, step: int) -> int:
        """Steps from ``step`` to the next multiple of the sort interval (launches end there)."""
        every = self.sort_every
        return every - step % every if every else 10**18

    def _sort_if_due(self, step: int) -> None:
        """Sort the spheres in memory (ordering.SphereOrder) at each multiple of the sort
        interval, once, before the launch that starts there (``step``: the step count now): a
        resumed run sorts at the same steps as an uninterrupted one."""
        if self.sort_every and step % self.sort_every == 0 and self._sorted_at != step:
            self.engine.sort_spheres()
            self._sorted_at = step

    def _raise_on_guard(self) -> None:
        code = self.engine.status_code()
        if code == E.OK:
            return
        good = self.engine.good_state()
        snap = Snapshot(good["x"], good["v"], self.scene.n_flow, good["step"],
                        good["step"] * self.dt, good["acc"], good["wall_force"])
        saved = None
        if self.out:
            from .io import write_state

            saved = os.path.join(self.out, "last_good.npz")
            write_state(saved, self.state_arrays(snap), self.meta())
        _, sphere, value = self.engine.failure()
        raise SimulationError(self.step + 1, sphere, E.STATUS_TEXT.get(code, f"status {code}"),
                              value, saved)

    # ------------------------------------------------------------------ reporting
    def state_arrays(self, snap: Snapshot) -> dict:
        return snap.arrays(self.scene)

    def timing_summary(self) -> dict:
        """Seconds and rates: run_s (stepping), observers_s, steps, steps_per_s,
        particle_steps_per_s, and jit_s with kernels_compiled and kernels_from_cache (what
        this simulation's kernels cost to make ready: jit.CompileClock)."""
        t = dict(self.timings)
        seconds, compiled, cached = jit.CLOCK.reading()
        t["jit_s"] = seconds - self._clock0[0]
        t["kernels_compiled"] = compiled - self._clock0[1]
        t["kernels_from_cache"] = cached - self._clock0[2]
        rate = t["steps"] / t["run_s"] if t["run_s"] > 0 else None  # None: no step was run
        t["steps_per_s"] = rate
        t["particle_steps_per_s"] = None if rate is None else rate * self.scene.n_flow
        return t

    def meta(self) -> dict:
        from . import __version__
        from .io import machine_info

        sc = self.scene
        return {
            "version": __version__,
            "params": self.params.to_dict(),
            "contact": self.contact,
            "scene": {"name": sc.name, "n_flow": sc.n_flow, "n_wall": sc.n_wall, "box": sc.box,
                      "y_lo": sc.y_lo, "y_hi": sc.y_hi, "periodic_y": sc.periodic_y,
                      "flat_walls": sc.flat_walls,
                      "accessible_volume": sc.accessible_volume,
                      "mean_volume_fraction": sc.mean_volume_fraction, **sc.info},
            "backend": self.backend,
            "kernel_build": "full" if self.optimised else "quick",  # run.kernels, resolved
            "mode": self.mode,
            "neighbor_list": {"skin": self.engine.skin, "builds": self.engine.list_builds(),
                              "row_capacity": self.row_capacity, "overflows": self.overflows},
            "step": self.step,
            "time": self.time,
            "timings": self.timing_summary(),
            "machine": machine_info(),
        }


LARGE_SCENE = 20_000
"""Flowing spheres from which the set-up (seconds to tens of seconds) reports its stages."""


class _SetupNotes:
    """Stage lines of a long set-up on stderr, each with the seconds since the first."""

    def __init__(self, on: bool):
        self.on, self.t0 = on, time.perf_counter()

    def __call__(self, stage: str) -> None:
        if self.on:
            sys.stderr.write(f"set-up ({time.perf_counter() - self.t0:5.1f} s): {stage}\n")
            sys.stderr.flush()


class Progress:
    """A one-line progress report on stderr, refreshed about once a second."""

    INTERVAL_S = 1.0

    def __init__(self, sim: Simulation, target: int):
        self.sim, self.target = sim, target
        self.start_step, self.t0 = sim.step, time.perf_counter()
        self.jit0 = jit.CLOCK.seconds  # the rate leaves out kernels compiled during the run
        self.last = 0.0
        self.tty = sys.stderr.isatty()

    def update(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self.last < self.INTERVAL_S:
            return
        self.last = now
        sim = self.sim
        done = sim.step - self.start_step
        total = self.target - self.start_step
        compiling = jit.CLOCK.seconds - self.jit0
        rate = done / max(now - self.t0 - compiling, 1e-9)
        eta = (self.target - sim.step) / rate if rate > 0 else float("inf")
        line = (f"step {sim.step}/{self.target} ({100.0 * done / max(total, 1):3.0f}%) | "
                f"{rate:,.0f} steps/s | t = {sim.time:.4g} d/V | "
                f"T = {sim.mean_temperature():.4g} V^2 | ETA {eta:5.0f} s")
        if compiling >= 0.05:
            line += f" | compile {compiling:.1f} s"
        sys.stderr.write(("\r" + line) if self.tty else (line + "\n"))
        sys.stderr.flush()

    def close(self) -> None:
        self.update(force=True)
        if self.tty:
            sys.stderr.write("\n")
