"""Periodic geometry behind one displacement function, so kernels never do minimum-image
arithmetic inline (the habit of jax-md's ``space.py``): :class:`Box` on the NumPy side, the
``@ti.func`` :func:`displacement` and :func:`wrap_position` in the kernels.  Every minimum image
of the package goes through here (the NumPy one through :func:`minimum_image_1d`).  A sliding
(Lees-Edwards) box will add its image offset and velocity to :class:`Box` and to these two
functions, and nothing else needs to know.

x and z are always periodic; y is periodic only in the fully periodic box scene.  The minimum image
uses compare-and-select rather than ``floor`` (measured 1.4x faster on this CPU,
../shared/peers/TAICHI-CPU-NOTES.md); it is exact for displacements shorter than 1.5 box lengths,
which holds for any two spheres inside the cell.
"""


from dataclasses import dataclass

import numpy as np
import taichi as ti


@dataclass(frozen=True)
class Box:
    """The periodic cell: ``lengths`` (Lx, Ly, Lz) in d, y from ``y_lo`` to y_lo + Ly; x and z
    are periodic, y only when ``periodic_y`` (the box scene)."""

    lengths: tuple[float, float, float]
    y_lo: float = 0.0
    periodic_y: bool = False

    @property
    def periodic_axes(self) -> tuple[int, ...]:
        return (0, 1, 2) if self.periodic_y else (0, 2)

    def displacement(self, xi: np.ndarray, xj: np.ndarray) -> np.ndarray:
        """Minimum-image vectors xi - xj (..., 3) (d)."""
        return displacement_np(xi, xj, self.lengths, self.periodic_y)

    def wrap(self, x: np.ndarray) -> np.ndarray:
        """Positions (..., 3) folded into the cell along the periodic axes."""
        x = np.array(x, dtype=float, copy=True)
        for k in self.periodic_axes:
            lo = self.y_lo if k == 1 else 0.0
            x[..., k] = lo + (x[..., k] - lo) % self.lengths[k]
        return x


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
def displacement(xi, xj, box, periodic_y: ti.template()):
    """Minimum-image vector xi - xj (d) for box = (Lx, Ly, Lz)."""
    d = xi - xj
    d[0] = wrap_component(d[0], box[0])
    d[2] = wrap_component(d[2], box[2])
    if ti.static(periodic_y):
        d[1] = wrap_component(d[1], box[1])
    return d


@ti.func
def wrap_position(x, box, periodic_y: ti.template()):
    """Fold a position back into [0, L) along the periodic axes (one fold: a sphere moves far
    less than a box length per step)."""
    for k in ti.static(range(3)):
        if ti.static(k != 1 or periodic_y):
            if x[k] >= box[k]:
                x[k] -= box[k]
            elif x[k] < 0.0:
                x[k] += box[k]
    return x


def displacement_np(xi: np.ndarray, xj: np.ndarray, box, periodic_y: bool) -> np.ndarray:
    """NumPy reference of :func:`displacement` for arrays of shape (..., 3)."""
    d = np.asarray(xi, dtype=float) - np.asarray(xj, dtype=float)
    axes = (0, 1, 2) if periodic_y else (0, 2)
    for k in axes:
        d[..., k] -= box[k] * np.round(d[..., k] / box[k])
    return d
