"""Read-only measurements on NumPy snapshots (PHYSICS.md, "Measured fields").

These work the same on a live run (the driver hands them a snapshot) and on saved states.
Slices here bin spheres by their centres; the exact sphere-slab volume fractions belong to the
measurements module of the next stage and will replace :func:`slice_profile`'s ``nu_centres``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SPHERE_VOLUME = np.pi / 6.0


@dataclass
class Profile:
    """Slice profile across 0 <= y <= H: slice centres y (d), number of centres, mean x-velocity u
    (V), granular temperature T (V^2) and the centre-count volume fraction estimate."""

    y: np.ndarray
    count: np.ndarray
    u: np.ndarray
    T: np.ndarray
    nu_centres: np.ndarray


def slice_index(y: np.ndarray, h: float, nslices: int) -> np.ndarray:
    """Slice of each centre height (spheres below 0 or above H go to the end slices)."""
    k = np.floor(y / h * nslices).astype(int)
    return np.clip(k, 0, nslices - 1)


def slice_profile(x: np.ndarray, v: np.ndarray, h: float, lx: float, lz: float,
                  nslices: int = 20) -> Profile:
    """Per-slice mean x-velocity u and T = <|v - u_slice e_x|^2>/3 of flowing spheres x, v (n, 3).

    T is the fluctuation about the slice's mean velocity vector (all three components), so a
    uniform drift in any direction does not count as temperature.
    """
    k = slice_index(x[:, 1], h, nslices)
    count = np.bincount(k, minlength=nslices).astype(float)
    safe = np.maximum(count, 1.0)
    mean_v = np.stack([np.bincount(k, v[:, c], nslices) for c in range(3)], axis=1) / safe[:, None]
    fluct = v - mean_v[k]
    T = np.bincount(k, np.einsum("ij,ij->i", fluct, fluct), nslices) / (3.0 * safe)
    dy = h / nslices
    nu = count * SPHERE_VOLUME / (lx * lz * dy)
    y = (np.arange(nslices) + 0.5) * dy
    empty = count == 0
    u = np.where(empty, np.nan, mean_v[:, 0])
    return Profile(y, count, u, np.where(empty, np.nan, T), nu)


def mean_temperature(x: np.ndarray, v: np.ndarray, h: float, nslices: int = 20) -> float:
    """Space-averaged granular temperature (V^2): the mean over flowing spheres of
    |v_i - u(y_i)|^2 / 3, u the slice-mean velocity (PHYSICS.md's reading of the paper's formula).
    For a box (no walls) pass h = the box height."""
    if len(x) == 0:
        return 0.0
    k = slice_index(x[:, 1], h, nslices)
    count = np.maximum(np.bincount(k, minlength=nslices), 1)
    mean_v = np.stack([np.bincount(k, v[:, c], nslices) for c in range(3)], axis=1) / count[:, None]
    fluct = v - mean_v[k]
    return float(np.einsum("ij,ij->", fluct, fluct) / (3.0 * len(x)))


class ProfileAverager:
    """Running average of slice profiles (prepare / per-sample / conclude)."""

    def __init__(self, h: float, lx: float, lz: float, nslices: int):
        self.h, self.lx, self.lz, self.nslices = h, lx, lz, nslices
        self.samples = 0
        self._sum = None

    def sample(self, x: np.ndarray, v: np.ndarray) -> None:
        p = slice_profile(x, v, self.h, self.lx, self.lz, self.nslices)
        vals = np.stack([p.count, np.nan_to_num(p.u) * p.count, np.nan_to_num(p.T) * p.count,
                         p.nu_centres])
        self._sum = vals if self._sum is None else self._sum + vals
        self.samples += 1

    def result(self) -> Profile | None:
        if not self.samples:
            return None
        c, cu, cT, nu = self._sum
        safe = np.maximum(c, 1e-300)
        y = (np.arange(self.nslices) + 0.5) * self.h / self.nslices
        u = np.where(c > 0, cu / safe, np.nan)
        T = np.where(c > 0, cT / safe, np.nan)
        return Profile(y, c / self.samples, u, T, nu / self.samples)
