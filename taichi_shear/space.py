"""Periodic geometry behind one displacement function, so kernels never do minimum-image
arithmetic inline (the habit of jax-md's ``space.py``): :class:`Box` on the NumPy side, the
``@ti.func`` :func:`displacement`, :func:`image_velocity_x` and :func:`wrap_position` in the
kernels.  Every minimum image of the package goes through here (the NumPy one through
:func:`minimum_image_1d` and :func:`displacement_np`).

x and z are always periodic; y is periodic only in the box scenes.  A *sliding* box (Lees-Edwards
boundaries, the ``simple_shear`` scene) is periodic in y with its images above and below moving
at +-U = +-shear_rate Ly along x: the image above is offset along x by the shift s(t) = U t
folded into [-Lx/2, Lx/2] (:func:`sliding_shift`).  So, for a pair whose nearest image in y is
j's image above (y_i - y_j > Ly/2), the displacement is (x_i - x_j - s, y_i - y_j - Ly, ...)
and j's image moves at v_j + U e_x; a sphere leaving through the top re-enters at the bottom
with x -= s and v_x -= U.  The force and neighbour code call these functions with the shift and
never ask whether the box slides.

The minimum image uses compare-and-select rather than ``floor`` (measured 1.4x faster on this
CPU); it is exact for displacements shorter than 1.5 box lengths, which holds for any two spheres
inside the cell (with the shift folded into [-Lx/2, Lx/2], also across a sliding boundary).
"""


import math
from dataclasses import dataclass, replace

import numpy as np
import taichi as ti

from . import reuse
from .oriented import data_oriented


@dataclass(frozen=True)
class Box:
    """The periodic cell: ``lengths`` (Lx, Ly, Lz) in d, y from ``y_lo`` to y_lo + Ly; x and z
    are periodic, y only when ``periodic_y`` (the box scenes).  ``shear_rate`` (V/d) > 0 makes
    it a sliding (Lees-Edwards) box, with the image offset ``shift`` (d) of the moment it
    describes (:meth:`at_step`)."""

    lengths: tuple[float, float, float]
    y_lo: float = 0.0
    periodic_y: bool = False
    shear_rate: float = 0.0
    shift: float = 0.0

    @property
    def periodic_axes(self) -> tuple[int, ...]:
        return (0, 1, 2) if self.periodic_y else (0, 2)

    @property
    def sliding(self) -> bool:
        return self.periodic_y and self.shear_rate != 0.0

    @property
    def image_speed(self) -> float:
        """U = shear_rate Ly (V): the x-velocity of the image above relative to the box."""
        return self.shear_rate * self.lengths[1] if self.sliding else 0.0

    def at_step(self, step: int, dt: float) -> "Box":
        """The same box after ``step`` steps of dt (d/V): its shift s = fold(U dt step)."""
        if not self.sliding:
            return self
        return replace(self, shift=sliding_shift(self.image_speed * dt, self.lengths[0], step))

    def displacement(self, xi: np.ndarray, xj: np.ndarray) -> np.ndarray:
        """Minimum-image vectors xi - xj (..., 3) (d)."""
        return displacement_np(xi, xj, self.lengths, self.periodic_y, self.shift)

    def image_velocity_x(self, xi: np.ndarray, xj: np.ndarray) -> np.ndarray:
        """x-velocity (V) to add to v_j for the image of j nearest to i (0 unless sliding)."""
        if not self.sliding:
            return np.zeros(np.broadcast_shapes(np.shape(xi), np.shape(xj))[:-1])
        dy = np.asarray(xi, float)[..., 1] - np.asarray(xj, float)[..., 1]
        return self.image_speed * np.round(dy / self.lengths[1])

    def wrap(self, x: np.ndarray, v: np.ndarray | None = None):
        """Positions (..., 3) folded into the cell along the periodic axes (a sliding box also
        shifts x by the image offset per y crossing); with ``v``, returns (x, v), v_x changed by
        U per crossing."""
        x = np.array(x, dtype=float, copy=True)
        v = None if v is None else np.array(v, dtype=float, copy=True)
        if self.periodic_y:
            ly = self.lengths[1]
            crossings = np.floor((x[..., 1] - self.y_lo) / ly)
            x[..., 1] -= crossings * ly
            if self.sliding:
                x[..., 0] -= crossings * self.shift
                if v is not None:
                    v[..., 0] -= crossings * self.image_speed
        for k in (0, 2):
            x[..., k] = x[..., k] % self.lengths[k]
        return x if v is None else (x, v)


def sliding_shift(speed_dt: float, lx: float, step: int) -> float:
    """The image offset (d) of a sliding box after ``step`` steps: a = U dt step folded into
    [-Lx/2, Lx/2] (NumPy twin of :func:`sliding_shift_ti`, the same operations in f64)."""
    a = speed_dt * float(step)
    return a - lx * math.floor(a / lx + 0.5)


@ti.func
def sliding_shift_ti(speed_dt, lx, step):
    """In kernels: the image offset (d, f64) after ``step`` steps (:func:`sliding_shift`)."""
    a = ti.cast(speed_dt, ti.f64) * ti.cast(step, ti.f64)
    return a - lx * ti.floor(a / lx + 0.5)


def minimum_image_1d(d: np.ndarray, length: float) -> np.ndarray:
    """One displacement component (array) folded to its nearest image along a periodic axis."""
    return d - length * np.round(d / length)


@ti.func
def wrap_component(d, length):
    """Fold one displacement component into [-length/2, length/2]."""
    half = 0.5 * length
    if d > half:
        d -= length
    elif d < -half:
        d += length
    return d


@ti.func
def displacement(xi, xj, box, shift, periodic_y: ti.template(), sliding: ti.template()):
    """Minimum-image vector xi - xj (d) for box = (Lx, Ly, Lz); ``shift``: the image offset of a
    sliding box (ignored unless ``sliding``)."""
    d = xi - xj
    if ti.static(periodic_y):
        half = 0.5 * box[1]
        if d[1] > half:
            d[1] -= box[1]
            if ti.static(sliding):
                d[0] -= shift
        elif d[1] < -half:
            d[1] += box[1]
            if ti.static(sliding):
                d[0] += shift
    d[0] = wrap_component(d[0], box[0])
    d[2] = wrap_component(d[2], box[2])
    return d


@ti.func
def image_velocity_x(yi, yj, box, speed, sliding: ti.template()):
    """x-velocity (V) of the image of j nearest to i relative to j itself: +U for the image
    above, -U below, 0 otherwise (the same comparisons as :func:`displacement`)."""
    w = ti.cast(0.0, ti.f64)
    if ti.static(sliding):
        dy = yi - yj
        if dy > 0.5 * box[1]:
            w = speed
        elif dy < -0.5 * box[1]:
            w = -speed
    return w


@ti.func
def wrap_position(x, v, box, shift, speed, periodic_y: ti.template(), sliding: ti.template()):
    """Fold a position back into [0, L) along the periodic axes (one fold: a sphere moves far
    less than a box length per step); a sliding box's y crossing also moves x by -+shift and
    v_x by -+speed (the image the sphere came from).  Returns (x, v)."""
    if ti.static(periodic_y):
        if x[1] >= box[1]:
            x[1] -= box[1]
            if ti.static(sliding):
                x[0] -= shift
                v[0] -= speed
        elif x[1] < 0.0:
            x[1] += box[1]
            if ti.static(sliding):
                x[0] += shift
                v[0] += speed
    for k in ti.static((0, 2)):
        if x[k] >= box[k]:
            x[k] -= box[k]
        elif x[k] < 0.0:
            x[k] += box[k]
    return x, v


def displacement_np(xi: np.ndarray, xj: np.ndarray, box, periodic_y: bool,
                    shift: float = 0.0) -> np.ndarray:
    """NumPy reference of :func:`displacement` for arrays of shape (..., 3); ``shift``: the
    image offset of a sliding box (0: not sliding)."""
    d = np.asarray(xi, dtype=float) - np.asarray(xj, dtype=float)
    if periodic_y:
        ny = np.round(d[..., 1] / box[1])
        d[..., 1] -= box[1] * ny
        d[..., 0] -= shift * ny
    for k in (0, 2):
        d[..., k] -= box[k] * np.round(d[..., k] / box[k])
    return d


@data_oriented
class EngineSpace:
    """The engine's view of its box (a mixin of Engine): every displacement, relative velocity
    and wrap of the kernels goes through these functions, which add a sliding box's image offset
    and velocity.  Each team member t keeps its own copy of the offset (``shift_of[t]``), set at
    the start of each of its steps, so no member reads a value another is writing."""

    def _alloc_space(self, scene) -> None:
        box = scene.space
        self.sliding = box.sliding
        self.image_speed = box.image_speed  # U (V)
        self.shift_of = reuse.field(ti.f64, max(1, self.team))

    def space_at(self, step: int) -> Box:
        """The NumPy :class:`Box` of the state after ``step`` steps (its image offset)."""
        return self.scene.space.at_step(step, self.dt)

    @ti.func
    def set_shift(self, t, step):
        """Member t's image offset for the positions after ``step`` steps."""
        if ti.static(self.sliding):
            self.shift_of[t] = sliding_shift_ti(self.coef[None].slide_per_step, self.box[0], step)

    @ti.func
    def member_shift(self, t):
        """Member t's image offset (d; 0 when the box does not slide)."""
        s = ti.cast(0.0, self.dtype)
        if ti.static(self.sliding):
            s = ti.cast(self.shift_of[t], self.dtype)
        return s

    @ti.func
    def pair_displacement(self, xi, xj, t):
        """Minimum-image xi - xj (d) as member t sees the box now."""
        return displacement(xi, xj, self.box, self.member_shift(t), self.periodic_y, self.sliding)

    @ti.func
    def relative_velocity(self, vi, vj, xi, xj):
        """vi minus the velocity of the image of j nearest to i (V)."""
        w = vi - vj
        if ti.static(self.sliding):
            w[0] -= ti.cast(image_velocity_x(xi[1], xj[1], self.box, self.image_speed, True),
                            self.dtype)
        return w

    @ti.func
    def wrap_state(self, x, v, t):
        """(x, v) of a sphere folded back into the cell as member t sees the box now (on the
        position grid when positions are quantised: a fold by a box length need not land on it)."""
        x, v = wrap_position(x, v, self.box, self.member_shift(t),
                             ti.cast(self.image_speed, self.dtype), self.periodic_y, self.sliding)
        if ti.static(self.quantize):
            x = self.on_grid(x)
        return x, v
