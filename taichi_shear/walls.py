"""Bumpy-wall geometry (NumPy only): wall-sphere lattices and the volume flowing spheres can reach.

Coordinates follow docs/physics.md: x is the flow direction (periodic, length Lx), z the
spanwise direction (periodic, length Lz), y the shear direction.  Wall spheres have diameter 1; the
bottom layer has centres at y = -0.5 (so their tops are at y = 0) and the top layer at y = H + 0.5.

Hexagonal lattice (paper Sec. II): neighbouring wall spheres are a = 2 sin(psi) apart centre to
centre (edge gap l = a - 1).  A perfect hexagonal lattice does not tile an Lx x Lz periodic wall in
general, so the lattice is fitted to it:

* rows run along x with ``nx = floor(Lx / a)`` spheres a row, spaced ``sx = Lx / nx`` (>= a);
* ``nz = round(Lz / (a sqrt(3)/2))`` rows, spaced ``sz = Lz / nz``;
* row j is shifted along x by ``((j * (nz // 2)) mod nz) / nz * sx``: a half spacing on alternate
  rows when nz is even (the exact hexagonal pattern), and the nearest periodic shift, k/nz of a
  spacing with k = nz // 2, when nz is odd.

This gives 17 x 10 = 170 spheres a wall at psi = pi/5 and 11 x 7 = 77 at psi = pi/3, the paper's
340 and 154 in all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .space import minimum_image_1d
from .units import DIAMETER

WALL_SPHERE_DIAMETER = DIAMETER
FLOW_SPHERE_DIAMETER = DIAMETER


@dataclass(frozen=True)
class HexLattice:
    """Fitted hexagonal lattice of one wall: counts, spacings (d) and row shifts (d)."""

    nx: int
    nz: int
    sx: float
    sz: float
    shifts: np.ndarray  # (nz,) x-shift of each row

    @property
    def count(self) -> int:
        return self.nx * self.nz


def hex_counts(psi: float, lx: float, lz: float) -> tuple[int, int]:
    """(nx, nz): spheres along x and rows along z of the hexagonal wall of bumpiness psi (rad)
    fitted to an lx x lz wall (see module doc); nothing is built."""
    a = 2.0 * math.sin(psi)
    nx = max(1, int(math.floor(lx / a + 1e-9)))
    nz = max(1, int(round(lz / (a * math.sqrt(3.0) / 2.0))))
    return nx, nz


def wall_sphere_count(wall: str, psi: float, lx: float, lz: float) -> int:
    """Spheres of one bumpy wall ("hex": the fitted lattice; "random": the monolayer's target,
    an upper bound of what it places), counted before anything is built."""
    if wall == "hex":
        nx, nz = hex_counts(psi, lx, lz)
        return nx * nz
    return disordered_wall_target(lx, lz)


def disordered_wall_target(lx: float, lz: float) -> int:
    """Spheres asked of a random wall monolayer: random sequential addition's jamming density
    of unit disks, 0.547 of a plane's 4/pi per unit area, over lx x lz."""
    return int(RSA_JAMMING * lx * lz / (math.pi / 4.0))


RSA_JAMMING = 0.547
"""Areal coverage at which random sequential addition of disks jams (Feder 1980)."""


def hex_lattice(psi: float, lx: float, lz: float) -> HexLattice:
    """Fit the hexagonal array of bumpiness psi (rad) to an lx x lz periodic wall (see module doc)."""
    nx, nz = hex_counts(psi, lx, lz)
    sx, sz = lx / nx, lz / nz
    k = nz // 2
    shifts = np.array([((j * k) % nz) / nz * sx for j in range(nz)])
    return HexLattice(nx, nz, sx, sz, shifts)


def hex_wall_xz(psi: float, lx: float, lz: float) -> np.ndarray:
    """(n, 2) x, z centres of one hexagonal wall layer, wrapped into [0, lx) x [0, lz)."""
    lat = hex_lattice(psi, lx, lz)
    i, j = np.meshgrid(np.arange(lat.nx), np.arange(lat.nz), indexing="xy")
    x = (i + 0.25) * lat.sx + lat.shifts[j]
    z = (j + 0.5) * lat.sz
    return np.stack([np.mod(x, lx).ravel(), np.mod(z, lz).ravel()], axis=1)


RSA_BATCH = 4096
"""Candidate centres drawn at once by :func:`disordered_wall_xz` (the draws it does not use are
given back to the generator)."""


def disordered_wall_xz(
    rng: np.random.Generator, lx: float, lz: float, target_count: int, max_tries: int = 200_000
) -> np.ndarray:
    """(n, 2) x, z centres of a seeded random monolayer (random sequential addition in the plane,
    minimum centre distance 1) of up to ``target_count`` spheres glued to one wall.

    The paper's disordered wall (after Silbert et al. 2001) is a random packing glued to the wall;
    here it is a random monolayer at the same height as the ordered one, so the two walls differ only
    in their order.  Random sequential addition of unit disks jams near an areal density of 0.547 x
    (4/pi) per unit area, so the count actually placed can be lower than asked; it is returned.

    The candidates are drawn RSA_BATCH at a time and tested against the centres placed before
    the batch all at once, then in turn against those the batch placed: the same centres, and
    the generator left where one draw per try leaves it, as
    :func:`_disordered_wall_xz_reference` (tests/test_geometry.py).  A wall that jams tries all
    200,000: a 20 x 10 one took 17.4 s one try at a time, 2.2 s in batches (docs/benchmarks.md).
    """
    box = np.array([lx, lz])
    placed = np.empty((0, 2))
    tries = 0
    while tries < max_tries and len(placed) < target_count:
        start = rng.bit_generator.state
        batch = rng.uniform((0.0, 0.0), (lx, lz), size=(min(RSA_BATCH, max_tries - tries), 2))
        free = _apart_from(batch, placed, box)
        new, used = [], len(batch)
        for k in np.flatnonzero(free):
            if new and not _apart_from(batch[k:k + 1], np.array(new), box)[0]:
                continue
            new.append(batch[k])
            if len(placed) + len(new) >= target_count:
                used = k + 1
                break
        if new:
            placed = np.vstack([placed, new])
        if used < len(batch):  # hand the unused draws back: 2 doubles, 2 outputs, a try
            rng.bit_generator.state = start
            rng.bit_generator.advance(int(2 * used))
        tries += int(used)
    return placed


def _apart_from(cand: np.ndarray, placed: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Whether each candidate centre (m, 2) is at least 1 from every placed one (periodic in x
    and z), with the reference's arithmetic (difference, nearest image, einsum of squares)."""
    if len(placed) == 0:
        return np.ones(len(cand), dtype=bool)
    d = placed[None, :, :] - cand[:, None, :]
    d[..., 0] -= box[0] * np.round(d[..., 0] / box[0])
    d[..., 1] -= box[1] * np.round(d[..., 1] / box[1])
    return np.min(np.einsum("kij,kij->ki", d, d), axis=1) >= 1.0


def _disordered_wall_xz_reference(rng, lx, lz, target_count, max_tries=200_000):
    """One try at a time: the definition :func:`disordered_wall_xz` reproduces (for tests)."""
    pts: list[tuple[float, float]] = []
    arr = np.empty((0, 2))
    for _ in range(max_tries):
        if len(pts) >= target_count:
            break
        p = rng.uniform((0.0, 0.0), (lx, lz))
        if len(pts):
            d = arr - p
            d[:, 0] -= lx * np.round(d[:, 0] / lx)
            d[:, 1] -= lz * np.round(d[:, 1] / lz)
            if np.min(np.einsum("ij,ij->i", d, d)) < 1.0:
                continue
        pts.append((p[0], p[1]))
        arr = np.array(pts)
    return arr


def _centre_height_field(wall_xz: np.ndarray, lx: float, lz: float, res: float, floor_y: float,
                         chunk: int = 512):
    """Lowest height a flowing-sphere centre can take above each grid point of the bottom wall.

    Grid points are cell centres of spacing ``res``; the wall spheres are centred at y = -0.5 and a
    flowing centre must stay 1 away from each, and ``floor_y`` above the flat wall.  Each wall
    sphere visits only the grid points of the square window that holds its reach (O(wall
    spheres x window), not O(wall spheres x grid)), ``chunk`` spheres at a time; every value
    is computed with the same operations as :func:`_centre_height_field_reference`, so the
    field is equal to it bit for bit (tests/test_geometry.py).
    """
    nx, nz = max(1, int(round(lx / res))), max(1, int(round(lz / res)))
    sx, sz = lx / nx, lz / nz
    gx = (np.arange(nx) + 0.5) * lx / nx
    gz = (np.arange(nz) + 0.5) * lz / nz
    h = np.full((nx, nz), floor_y)
    reach = 0.5 * (WALL_SPHERE_DIAMETER + FLOW_SPHERE_DIAMETER)
    wx, wz = int(math.ceil(reach / sx)) + 1, int(math.ceil(reach / sz)) + 1
    off_x, off_z = np.arange(-wx, wx + 1), np.arange(-wz, wz + 1)
    wall_xz = np.asarray(wall_xz, float).reshape(-1, 2)
    for k in range(0, len(wall_xz), chunk):
        cx, cz = wall_xz[k:k + chunk, 0], wall_xz[k:k + chunk, 1]
        ii = (np.floor(cx / sx).astype(int)[:, None] + off_x) % nx   # (m, window x)
        jj = (np.floor(cz / sz).astype(int)[:, None] + off_z) % nz   # (m, window z)
        dx = minimum_image_1d(gx[ii] - cx[:, None], lx)
        dz = minimum_image_1d(gz[jj] - cz[:, None], lz)
        r2 = dx[:, :, None] * dx[:, :, None] + dz[:, None, :] * dz[:, None, :]
        inside = r2 < reach * reach
        m, a, b = np.nonzero(inside)
        np.maximum.at(h, (ii[m, a], jj[m, b]), -0.5 + np.sqrt(reach * reach - r2[inside]))
    return h, sx, sz


def _centre_height_field_reference(wall_xz: np.ndarray, lx: float, lz: float, res: float,
                                   floor_y: float):
    """:func:`_centre_height_field` the direct way, every wall sphere against every grid point
    (O(wall spheres x grid): 40 s at 63 x 32 d); the reference of its test."""
    nx, nz = max(1, int(round(lx / res))), max(1, int(round(lz / res)))
    gx = (np.arange(nx) + 0.5) * lx / nx
    gz = (np.arange(nz) + 0.5) * lz / nz
    xx, zz = np.meshgrid(gx, gz, indexing="ij")
    h = np.full(xx.shape, floor_y)
    reach = 0.5 * (WALL_SPHERE_DIAMETER + FLOW_SPHERE_DIAMETER)
    for cx, cz in wall_xz:
        dx = minimum_image_1d(xx - cx, lx)
        dz = minimum_image_1d(zz - cz, lz)
        r2 = dx * dx + dz * dz
        inside = r2 < reach * reach
        h[inside] = np.maximum(h[inside], -0.5 + np.sqrt(reach * reach - r2[inside]))
    return h, lx / nx, lz / nz


def accessible_extra_volume(
    wall_xz: np.ndarray, lx: float, lz: float, res: float = 0.05, flat_gap: float = 0.5
) -> float:
    """Extra volume (d^3) that the gaps between one wall's spheres add to the cell.

    The accessible volume of the cell is the volume open to flowing-sphere centres, widened by one
    radius at each wall: ``V = integral over the wall of (y_c,max - y_c,min + 1) dx dz``.  With the
    centres free between y = 0.5 and H - 0.5 on a flat-topped wall this is Lx Lz H; the gaps let
    centres sink to h(x, z) < 0.5 (1 from every wall centre, and at least 0.5 above the flat wall at
    y = -0.5 - flat_gap), which adds ``integral of max(0, 0.5 - h)`` per wall.  This reading of the
    paper's "extra-space accessible to any flow particle" gives its mean volume fractions (0.450 at
    psi = pi/5, 0.443 at psi = pi/3 for N = 3132); counting instead every material point a sphere
    can cover gives 0.448 and 0.427.  Midpoint rule on a grid of spacing ``res``.
    """
    floor_y = -0.5 - flat_gap + 0.5 * FLOW_SPHERE_DIAMETER
    h, dx, dz = _centre_height_field(wall_xz, lx, lz, res, floor_y)
    return float(np.sum(np.maximum(0.0, 0.5 - h)) * dx * dz)


@dataclass(frozen=True)
class BumpyWall:
    """One bumpy wall: ``index`` 0 (bottom) or 1 (top); ``centres`` (m, 3) of its spheres (d);
    ``top`` the height its spheres' tops reach towards the flow (0 or H); ``velocity`` (3,) of
    the rigid wall (V)."""

    index: int
    centres: np.ndarray
    top: float
    velocity: np.ndarray

    @property
    def side(self) -> str:
        return ("bottom", "top")[self.index]

    @property
    def height(self) -> float:
        """Mean height of the wall spheres' centres (d)."""
        return float(np.mean(self.centres[:, 1])) if len(self.centres) else float("nan")


@dataclass(frozen=True)
class FlatWall:
    """A flat wall: the plane y = ``y`` (d), with ``normal`` +1 (bottom: the flow is above) or
    -1 (top)."""

    y: float
    normal: int
