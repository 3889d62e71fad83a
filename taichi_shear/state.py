"""The engine's state (a part of :class:`taichi_shear.engine.Engine`): the Taichi fields of the
spheres, the last good copy and its restore, the wall sums, the guards' status, and copies in
and out as NumPy arrays.

Fields: x, v (n_all, 3; flowing spheres first, then wall spheres), acc and frc (n_flow, 3),
their last good copies, ``calm`` (n_flow: 1 where frc and acc are known to be zero),
``steps``, ``status`` / ``err_index`` / ``err_value`` (the first guard that fired),
``wall_force`` (the force of the flowing spheres on each wall, summed over every step since the
driver's :meth:`EngineState.reset_wall_sums`) and ``wall_of`` (each wall sphere's wall).
"""

import numpy as np
import taichi as ti

from . import reuse
from .oriented import data_oriented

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
BOTTOM, TOP = 0, 1
"""Indices of the two walls in ``wall_force`` and ``wall_of``."""
BLOW_UP = 1e30
"""|x| beyond this (or NaN, which fails every comparison) is a blow-up (d)."""


@ti.func
def any_differ(a, b):
    """Whether two vectors differ in any component (branch-free)."""
    return (a[0] != b[0]) | (a[1] != b[1]) | (a[2] != b[2])


@ti.func
def is_zero(a):
    """Whether every component of a vector is 0 (NaN is not)."""
    return (a[0] == 0.0) & (a[1] == 0.0) & (a[2] == 0.0)


def _padded(a: np.ndarray, n: int, dtype) -> np.ndarray:
    out = np.zeros((n, 3), dtype=np.float64 if dtype == ti.f64 else np.float32)
    out[: len(a)] = a
    return out



@data_oriented
class EngineState:
    """State fields and their copies in and out (a mixin of Engine)."""

    def _alloc_state(self, scene, dtype) -> None:
        n = max(1, self.n_all)
        self.x = reuse.vector(3, dtype, n)
        self.v = reuse.vector(3, dtype, n)
        self.acc = reuse.vector(3, dtype, max(1, self.n_flow))
        self.frc = reuse.vector(3, dtype, max(1, self.n_flow))
        # copy of the state at the start of the current launch (the "last good" state)
        self.x_good = reuse.vector(3, dtype, n)
        self.v_good = reuse.vector(3, dtype, n)
        self.acc_good = reuse.vector(3, dtype, max(1, self.n_flow))
        self.steps_good = reuse.field(ti.i64, ())
        # force of the flowing spheres on each wall (BOTTOM, TOP), summed over the steps
        # since the run began (reset_wall_sums, the driver's): observers read differences
        self.wall_force = reuse.vector(3, ti.f64, 2)
        self.wall_good = reuse.vector(3, ti.f64, 2)  # wall_force at the last keep_good
        self.wall_steps0 = 0
        self.launch_status = OK  # the status after the last Engine.advance (host copy)
        self.wall_of = reuse.field(ti.i32, max(1, scene.n_wall))
        if scene.n_wall:
            self.wall_of.from_numpy(np.asarray(scene.wall_id, dtype=np.int32))
        self.status = reuse.field(ti.i32, ())
        self.err_index = reuse.field(ti.i32, ())
        self.err_value = reuse.field(ti.f64, ())
        self.steps = reuse.field(ti.i64, ())
        # 1: flowing sphere i has no force and no acceleration (frc, acc and every spill buffer
        # exactly zero), so its drift need not read them (Integrator.drift_one); 0: it may have
        # (the safe value: a new field, and every load from the host).  Allocated after the
        # others, which keep their places in memory (placed after frc, the free flight, which
        # keeps no flags, ran 3-7 % slower at N = 200,000; here within 1-4 %, the noise)
        self.calm = reuse.field(ti.i8, max(1, self.n_flow))

    def _alloc_coefficients(self, dtype, gamma_pp: float, gamma_wall: float) -> None:
        """The coefficients that change with the restitution e, read by the kernels at run
        time: the time step (d/V) and its half, the pair and wall dashpots gamma_n
        (rho_p d^2 V) and a sliding box's image offset per step (d, f64).  A kernel is compiled
        from the shapes and the constants that do not change with e (k_n, the skin, the
        geometry), so the cases of a sweep over e share its compiled code in Taichi's offline
        cache, where a new configuration cost about 8 s of LLVM here; the values, and so the
        f64 arithmetic, are the same as constants'."""
        self.coef = reuse.struct({"dt": dtype, "half_dt": dtype, "gamma_pp": dtype,
                                  "gamma_wall": dtype, "slide_per_step": ti.f64}, ())
        c = self.coef[None]
        c.dt, c.half_dt = self.dt, 0.5 * self.dt
        c.gamma_pp, c.gamma_wall = float(gamma_pp), float(gamma_wall)
        c.slide_per_step = self.image_speed * self.dt  # U dt (d)
        self.coef[None] = c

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
        if not (ti.abs(x[0]) < BLOW_UP and ti.abs(x[1]) < BLOW_UP and ti.abs(x[2]) < BLOW_UP):
            self.fail(ERR_NAN, i, x[1])
        elif ti.static(not self.periodic_y) and (x[1] < self.y_lo or x[1] > self.y_hi):
            self.fail(ERR_LEFT_CELL, i, x[1])
        elif v2 * self.coef[None].dt * self.coef[None].dt > self.half_skin * self.half_skin:
            self.fail(ERR_FAST, i, ti.sqrt(v2) * self.coef[None].dt)

    @ti.kernel
    def keep_good(self):
        """Copy the current state into the backup fields, on the device (no transfer to NumPy);
        serialized in serial mode, where a parallel loop's launch would cost more than the copy.
        (The free flight's launch makes this copy itself, at its start.)"""
        ti.loop_config(serialize=self.mode == "serial")  # (it applies to keep_state's loop)
        self.keep_state()

    @ti.func
    def keep_state(self):
        """keep_good's copy: at a kernel's top level a loop of its own (parallel unless
        serialized), inside a serial task (the free flight's launch) part of that task."""
        for i in range(self.n_all):
            self.keep_sphere(i)
        self.keep_sums()

    @ti.func
    def keep_sphere(self, i):
        """Sphere i's state into the backup fields."""
        self.x_good[i] = self.x[i]
        self.v_good[i] = self.v[i]
        if i < self.n_flow:
            self.acc_good[i] = self.acc[i]

    @ti.func
    def keep_sums(self):
        """The step counter and the walls' sums into the backup fields."""
        self.steps_good[None] = self.steps[None]
        for w in ti.static(range(2)):
            self.wall_good[w] = self.wall_force[w]

    def good_state(self) -> dict:
        """The state saved by the last :meth:`keep_good` as NumPy arrays."""
        return {"x": self.to_ids(self.x_good.to_numpy()[: self.n_all].astype(np.float64)),
                "v": self.to_ids(self.v_good.to_numpy()[: self.n_all].astype(np.float64)),
                "acc": self.to_ids(self.acc_good.to_numpy()[: self.n_flow].astype(np.float64)),
                "step": int(self.steps_good[None]),
                "wall_force": self.wall_good.to_numpy().astype(np.float64)}

    def load(self, x: np.ndarray, v: np.ndarray, acc: "np.ndarray | None" = None) -> None:
        """Copy positions and velocities (n_all, 3) (and optionally accelerations) in, each
        sphere in its slot (ordering.SphereOrder: rows are in id order)."""
        self._load_slots(self.to_slots(np.asarray(x)), self.to_slots(np.asarray(v)),
                         None if acc is None else self.to_slots(np.asarray(acc)))

    def _load_slots(self, x: np.ndarray, v: np.ndarray, acc: "np.ndarray | None") -> None:
        """Copy rows already in slot order in (positions put on the grid when they are
        quantised: freeflight.position_quantum)."""
        self.ff_forget()
        if self.quantize:
            x = np.round(np.asarray(x, dtype=np.float64) / self.quantum) * self.quantum
        self.x.from_numpy(_padded(x, self.x.shape[0], self.dtype))
        self.v.from_numpy(_padded(v, self.v.shape[0], self.dtype))
        if acc is not None:
            self.acc.from_numpy(_padded(acc, self.acc.shape[0], self.dtype))
        self.calm.fill(0)  # the forces and accelerations are the host's now

    @ti.kernel
    def _copy_vectors(self, src: ti.template(), n: ti.i32, out: ti.types.ndarray()):
        ti.loop_config(serialize=self.mode == "serial")
        for i in range(n):
            for k in ti.static(range(3)):
                out[i, k] = src[i][k]

    @ti.kernel
    def _read_wall(self, out: ti.types.ndarray()):
        ti.loop_config(serialize=True)
        for w in range(2):
            for k in ti.static(range(3)):
                out[w, k] = self.wall_force[w][k]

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

    def _vectors(self, field, n: int) -> np.ndarray:
        out = np.empty((n, 3), dtype=np.float64 if self.dtype == ti.f64 else np.float32)
        if n:
            self._copy_vectors(field, n, out)
        return out.astype(np.float64, copy=False)

    def positions(self) -> np.ndarray:
        """Positions (n_all, 3) in id order (d)."""
        return self.to_ids(self._vectors(self.x, self.n_all))

    def velocities(self) -> np.ndarray:
        """Velocities (n_all, 3) in id order (V)."""
        return self.to_ids(self._vectors(self.v, self.n_all))

    def accelerations(self) -> np.ndarray:
        """Accelerations (n_flow, 3) of the flowing spheres in id order."""
        return self.to_ids(self._vectors(self.acc, self.n_flow))

    def forces(self) -> np.ndarray:
        """Contact forces (n_flow, 3) of the last force evaluation, in id order."""
        return self.to_ids(self._vectors(self.frc, self.n_flow))

    # ------------------------------------------------------------------ the driver's view
    def step_count(self) -> int:
        """Steps completed."""
        return int(self.steps[None])

    def status_code(self) -> int:
        """The first guard that fired since the last clear (OK = 0 when none)."""
        return int(self.status[None])

    def failure(self) -> tuple[int, int, float]:
        """(status code, sphere id, value) of the guard that fired."""
        return (int(self.status[None]), int(self.id_of(int(self.err_index[None]))),
                float(self.err_value[None]))

    def clear_status(self) -> None:
        """Back to OK (after the driver has handled an overflow)."""
        self.status[None] = OK

    def take_over(self, other, state: dict, wall: np.ndarray, now: dict | None = None) -> None:
        """Carry a run over from ``other`` (an engine of the same scene with another capacity or
        team): ``state`` (x, v, acc, step) and the wall sums ``wall`` become this engine's last
        good state, ``now`` (the same keys and ``wall``) its current one if given (else the good
        one), with other's list-build count and wall-sum start.  Taichi compiles an engine's
        kernels for its own fields, so a new list capacity means a new engine; this is the one
        place its state moves across (in other's slot order)."""
        self.set_order(other.order)
        self.load(state["x"], state["v"], state["acc"])
        self.steps[None] = state["step"]
        self.nl.builds[None] = other.nl.builds[None]
        self.wall_force.from_numpy(wall)
        self.wall_steps0 = other.wall_steps0
        if now is not None:
            self.keep_good()
            self.load(now["x"], now["v"], now["acc"])
            self.steps[None] = now["step"]
            self.wall_force.from_numpy(now["wall"])
