"""Read-only measurements on NumPy snapshots (docs/physics.md, "Measured fields").

They work the same on a live run (the driver hands them snapshots) and on saved states.  Units:
d = 1, rho_p = 1, V = 1; a sphere has volume pi/6 and mass pi/6.

* :func:`slab_volumes`: exact volume of each sphere inside each horizontal slab;
* :func:`slice_fields`: per-slice volume fraction, mass-weighted mean velocity, granular
  temperature and the stress tensor (kinetic + contact parts);
* :func:`mean_temperature`: the space-averaged granular temperature;
* :func:`block_average`: means with error bars that respect correlation in time;
* :func:`steady_index`: the paper's 10 % steady-state criterion;
* :func:`trapped_mask`, :func:`trapped_thickness_eq27`: flowing spheres caught between the wall
  spheres, and the paper's Eq. (27).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .units import RADIUS, SPHERE_MASS, SPHERE_VOLUME  # noqa: F401,E402

TEMPERATURE_SLICES = 20
"""Slices (by centre) whose mean velocities the space-averaged temperature subtracts."""

PROFILE_FIELDS = ("nu", "u", "T", "sigma_yy", "s", "sigma_yy_kinetic", "sigma_yy_contact",
                  "s_kinetic", "s_contact")
"""The slice fields of one profile sample, in the order the observers and the device's profile
rows keep them."""

FLAT_SEGMENT = 1e-12
"""A contact's branch vector with less y extent than this (d) goes wholly to the slab holding
it (its share of each slab would be 0/0)."""


def slice_edges(h: float, nslices: int) -> np.ndarray:
    """Edges (nslices + 1,) of equal slices across 0 <= y <= h."""
    return np.linspace(0.0, h, nslices + 1)


def _cap_volume(t: np.ndarray, r: float = RADIUS) -> np.ndarray:
    """Volume of a sphere of radius r below the plane at height t above its centre,
    pi (r^2 t - t^3/3) + 2 pi r^3 / 3, with t clipped to [-r, r]."""
    t = np.clip(t, -r, r)
    return np.pi * (r * r * t - t * t * t / 3.0) + 2.0 * np.pi * r * r * r / 3.0


def slab_volumes(y: np.ndarray, edges: np.ndarray, r: float = RADIUS) -> np.ndarray:
    """(n, k) exact volume of each sphere (centre heights y) inside each slab between edges."""
    below = _cap_volume(edges[None, :] - np.asarray(y)[:, None], r)
    return np.diff(below, axis=1)


def _segment_fractions(y1: np.ndarray, y2: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(m, k) fraction of each segment [y1, y2] (its y extent) inside each slab; a segment with
    no y extent goes wholly to the slab holding it."""
    lo, hi = np.minimum(y1, y2)[:, None], np.maximum(y1, y2)[:, None]
    inside = np.clip(np.minimum(hi, edges[None, 1:]) - np.maximum(lo, edges[None, :-1]), 0, None)
    length = (hi - lo)[:, 0]
    out = np.zeros_like(inside)
    ok = length > FLAT_SEGMENT
    out[ok] = inside[ok] / length[ok, None]
    flat = ~ok
    if np.any(flat):
        k = np.searchsorted(edges, lo[flat, 0], side="right") - 1
        good = (k >= 0) & (k < len(edges) - 1)
        rows = np.nonzero(flat)[0][good]
        out[rows, k[good]] = 1.0
    return out


@dataclass
class SliceFields:
    """One snapshot's slice fields: y (slice centres), nu, u (mean velocity vector per slice,
    (k, 3)), T, stress (k, 3, 3) = kinetic + contact, compressive positive, and its parts."""

    y: np.ndarray
    nu: np.ndarray
    u: np.ndarray
    T: np.ndarray
    stress: np.ndarray
    stress_kinetic: np.ndarray
    stress_contact: np.ndarray

    @property
    def normal_stress(self) -> np.ndarray:
        """sigma_yy: the normal stress a horizontal plane carries (the walls' pressure)."""
        return self.stress[:, 1, 1]

    @property
    def shear_stress(self) -> np.ndarray:
        """s = -sigma_xy (positive when the upper layers drag the lower ones along +x)."""
        return -self.stress[:, 0, 1]


def slice_fields(x: np.ndarray, v: np.ndarray, h: float, lx: float, lz: float,
                 nslices: int = 20, contacts: tuple | None = None) -> SliceFields:
    """Fields of flowing spheres x, v (n, 3) across 0 <= y <= h in ``nslices`` slices.

    Weights are the exact sphere-slab intersection volumes.  nu: flowing volume over slab volume.
    u: volume- (= mass-) weighted mean velocity.  T = <|v - u|^2>/3 with the same weights.
    Stress (compressive positive), per unit slab volume:
    kinetic  sum_i m (w_i / V_sphere) (v_i - u)(v_i - u),
    contact  sum_c r_c (x) f_c times the fraction of the branch vector r_c inside the slab
    (``contacts`` = (r (m, 3), f (m, 3), y_i (m,), y_j (m,)) from :func:`contact_list`).
    """
    edges = slice_edges(h, nslices)
    w = slab_volumes(x[:, 1], edges)  # (n, k)
    slab = lx * lz * (h / nslices)
    mass_w = w.sum(axis=0)
    safe = np.where(mass_w > 0, mass_w, 1.0)
    u = (w.T @ v) / safe[:, None]
    nu = mass_w / slab
    # sum_i w_ik (v_i - u_k)(v_i - u_k) = sum_i w_ik v_i v_i - W_k u_k u_k (W_k u_k = sum w v)
    vv = (w.T @ (v[:, :, None] * v[:, None, :]).reshape(len(v), 9)).reshape(-1, 3, 3)
    second = vv - mass_w[:, None, None] * u[:, :, None] * u[:, None, :]
    T = np.where(mass_w > 0, np.trace(second, axis1=1, axis2=2) / (3.0 * safe), np.nan)
    kin = second * (SPHERE_MASS / SPHERE_VOLUME) / slab
    con = np.zeros_like(kin)
    if contacts is not None and len(contacts[0]):
        r, f, yi, yj = contacts
        frac = _segment_fractions(yj, yi, edges)
        con = np.einsum("mk,ma,mb->kab", frac, r, f) / slab
    y = 0.5 * (edges[1:] + edges[:-1])
    return SliceFields(y, nu, u, T, kin + con, kin, con)


def candidate_pairs(x_all: np.ndarray, n_flow: int, box, periodic_y: bool):
    """(i, j) of every flowing i and sphere j (flowing j > i, or wall) closer than 1, from a
    k-d tree: independent of the engine's neighbour list (for saved snapshots)."""
    from scipy.spatial import cKDTree

    big = 1e6  # a y extent that makes the tree's y axis effectively non-periodic
    size = np.array([box[0], box[1] if periodic_y else big, box[2]])
    pts = np.array(x_all, dtype=float)
    pts[:, 1] = pts[:, 1] % size[1] if periodic_y else pts[:, 1] + big / 2
    pts[:, 0] %= size[0]
    pts[:, 2] %= size[2]
    pairs = cKDTree(pts, boxsize=size).query_pairs(1.0, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    i, j = pairs.min(axis=1), pairs.max(axis=1)
    keep = i < n_flow
    return i[keep], j[keep]


def contact_list(x_all: np.ndarray, v_all: np.ndarray, n_flow: int, box, periodic_y: bool,
                 kn: float, gamma_pp: float, gamma_wall: float, pairs=None, space=None,
                 dissipation: bool = False):
    """Contacts of flowing spheres i with spheres j (flowing j > i, or wall):
    (r_ij (m, 3), f_ij (m, 3) force on i, y_i, y_j), the dashpot taken with the snapshot's
    velocities.  ``pairs`` = candidate (i, j) arrays (e.g. the engine's list; needed for a
    sliding box); default: a k-d tree search (:func:`candidate_pairs`).  ``space``: a
    :class:`taichi_shear.space.Box` at the snapshot's step (a sliding box's image offset and
    velocity); default the plain box.  With ``dissipation``, a fifth item: each contact's
    dashpot power gamma_n v_n^2 (rho_p d^3 V^3 / d)."""
    from .contact import normal_force_np
    from .space import Box

    if space is None:
        space = Box(tuple(box), 0.0, periodic_y)
    i, j = pairs if pairs is not None else candidate_pairs(x_all, n_flow, box, periodic_y)
    d = space.displacement(x_all[i], x_all[j])
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    touch = r < 1.0
    i, j, d, r = i[touch], j[touch], d[touch], r[touch]
    n = d / r[:, None]
    dv = v_all[i] - v_all[j]
    dv[:, 0] -= space.image_velocity_x(x_all[i], x_all[j])
    vn = np.einsum("ij,ij->i", dv, n)
    gamma = np.where(j < n_flow, gamma_pp, gamma_wall)
    fmag = normal_force_np(1.0 - r, vn, kn, gamma)
    out = (d, fmag[:, None] * n, x_all[i, 1], x_all[i, 1] - d[:, 1])
    return out + (gamma * vn * vn,) if dissipation else out


def local_mean_velocity(x: np.ndarray, v: np.ndarray, h: float,
                        nslices: int = TEMPERATURE_SLICES):
    """(n, 3) mean velocity of the slice holding each sphere's centre (slices across 0..h;
    centres outside go to the end slices)."""
    k = np.clip(np.floor(x[:, 1] / h * nslices).astype(int), 0, nslices - 1)
    count = np.maximum(np.bincount(k, minlength=nslices), 1)
    mean_v = np.stack([np.bincount(k, v[:, c], nslices) for c in range(3)], axis=1) / count[:, None]
    return mean_v[k]


def mean_temperature(x: np.ndarray, v: np.ndarray, h: float,
                     nslices: int = TEMPERATURE_SLICES) -> float:
    """Space-averaged granular temperature (V^2): the mean over flowing spheres of
    |v_i - u(y_i)|^2 / 3, u the mean velocity of the slice holding the centre (docs/physics.md's
    reading of the paper's garbled formula).  For a box pass h = its height."""
    if len(x) == 0:
        return 0.0
    fluct = v - local_mean_velocity(x, v, h, nslices)
    return float(np.einsum("ij,ij->", fluct, fluct) / (3.0 * len(x)))


def block_average(samples: np.ndarray, n_blocks: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Mean over axis 0 and its standard error from ``n_blocks`` contiguous blocks: each block
    is averaged first, so samples correlated within a block count once.  Blocks must be longer
    than the correlation time; :func:`blocking_error` checks that."""
    s = np.asarray(samples, dtype=float)
    nb = min(n_blocks, len(s))
    if nb < 2:
        return s.mean(axis=0), np.full(s.shape[1:], np.nan)
    usable = (len(s) // nb) * nb
    blocks = s[len(s) - usable:].reshape(nb, -1, *s.shape[1:]).mean(axis=1)
    return s.mean(axis=0), blocks.std(axis=0, ddof=1) / np.sqrt(nb)


def blocking_error(series: np.ndarray) -> tuple[float, list[float]]:
    """Flyvbjerg-Petersen blocking of a 1-D series: the standard error of the mean at each level
    of pairwise block merging; returns (plateau estimate = the largest over levels with at least
    8 blocks, all levels)."""
    s = np.asarray(series, dtype=float)
    errs = []
    while len(s) >= 8:
        errs.append(float(s.std(ddof=1) / np.sqrt(len(s))))
        s = 0.5 * (s[: len(s) // 2 * 2: 2] + s[1: len(s) // 2 * 2: 2])
    return (max(errs) if errs else float("nan")), errs


def steady_index(series: np.ndarray, window: int, tol: float = 0.1,
                 drift: float | None = None, first: int = 0, fraction: float = 0.0,
                 accept=None) -> int | None:
    """First sample index k (the end of a window) such that every value in the last ``window``
    samples lies within ``tol`` (relative) of their mean: the paper's criterion that fluctuations
    of the space-averaged temperature about its time average stay below 10 %.  With ``drift``,
    the means of the window's two halves must also differ by at most ``drift`` (relative), which
    rejects a slow monotone relaxation that the 10 % band alone lets through.  With
    ``fraction`` > 0 the window ending at k is at least ``fraction * (k + 1)`` samples long (0.5:
    the last half of the series so far), so a power-law decay T ~ t^-a, whose relative change
    over [t/2, t] never shrinks, is never called steady however slow it is.  Windows ending
    before sample ``first`` are not examined (a caller that already checked them).  ``accept``
    (i0, i1) -> bool, if given, must also pass for the window of samples i0..i1 (e.g. the
    profile's own drift).  None if never."""
    s = np.asarray(series, dtype=float)
    for k in range(max(window, first + 1), len(s) + 1):
        n = max(window, int(fraction * k))
        w = s[k - n:k]
        m = w.mean()
        if not (m > 0 and np.all(np.abs(w - m) <= tol * m)):
            continue
        half = n // 2
        if drift is not None and abs(w[half:].mean() - w[:half].mean()) > drift * m:
            continue
        if accept is not None and not accept(k - n, k - 1):
            continue
        return k - 1
    return None


def trapped_mask(y: np.ndarray, h: float, depth: float = 0.0) -> np.ndarray:
    """(n,) 0 for free spheres, 1 for spheres trapped at the bottom wall (centre below
    y = depth, i.e. sunk into the gaps between wall spheres whose tops are at y = 0), 2 at the
    top wall (centre above H - depth)."""
    out = np.zeros(len(y), dtype=int)
    out[y < depth] = 1
    out[y > h - depth] = 2
    return out


def trapped_thickness_eq27(n: int, lx: float, lz: float, nu_dem: float, nu_ref: float = 0.44):
    """Eq. (27): Delta = N / (2 Lx Lz) (1 - nu_DEM / nu_ref), the trapped spheres per unit wall
    area implied by the drop of the measured mean volume fraction below nu_ref."""
    if nu_ref <= 0:
        return float("nan")  # an empty cell
    return n / (2.0 * lx * lz) * (1.0 - nu_dem / nu_ref)


def slip_velocities(y: np.ndarray, u: np.ndarray, h: float, wall_speed: float = 1.0):
    """(bottom, top) slip: the profile extrapolated linearly from the two outer slices to y = 0
    and y = H, relative to each wall's speed."""
    u0 = u[0] - (u[1] - u[0]) * (y[0] - 0.0) / (y[1] - y[0])
    uh = u[-1] + (u[-1] - u[-2]) * (h - y[-1]) / (y[-1] - y[-2])
    return float(u0), float(wall_speed - uh)


def cell_variance_ratio(x: np.ndarray, side: float, per_cell: float = 10.0) -> float:
    """Variance over mean of the sphere counts in cubic cells holding ``per_cell`` spheres on
    average (a cube of side ``side``): about S(0) (< 1) for a homogeneous fluid, well above 1
    for clusters."""
    k = max(1, int(round((len(x) / per_cell) ** (1.0 / 3.0))))
    idx = np.floor(np.mod(x, side) / side * k).astype(int).clip(0, k - 1)
    counts = np.bincount((idx[:, 0] * k + idx[:, 1]) * k + idx[:, 2], minlength=k**3)
    return float(counts.var() / counts.mean())


def y_images(x: np.ndarray, v: np.ndarray | None, space, reach: float):
    """Positions and velocities (n, 3) of the spheres of a y-periodic box plus the images
    (above and below) of those within ``reach`` of its y faces: an image above sits at
    (x + shift, y + Ly) and moves at v + U e_x (space.Box; U = 0 unless sliding).  Returns
    (x, v, index of the sphere each row is); v is None when given as None."""
    lx, ly, _ = space.lengths
    lo, hi = x[:, 1] - space.y_lo < reach, x[:, 1] - space.y_lo > ly - reach
    up, down = x[lo].copy(), x[hi].copy()
    up[:, 0], up[:, 1] = (up[:, 0] + space.shift) % lx, up[:, 1] + ly
    down[:, 0], down[:, 1] = (down[:, 0] - space.shift) % lx, down[:, 1] - ly
    idx = np.concatenate([np.arange(len(x)), np.nonzero(lo)[0], np.nonzero(hi)[0]])
    if v is None:
        return np.vstack([x, up, down]), None, idx
    vu, vd = v[lo].copy(), v[hi].copy()
    vu[:, 0] += space.image_speed
    vd[:, 0] -= space.image_speed
    return np.vstack([x, up, down]), np.vstack([v, vu, vd]), idx


def pair_distance_counts(x: np.ndarray, space, edges: np.ndarray) -> np.ndarray:
    """Ordered pairs (i, j != i) of spheres x (n, 3) of a y-periodic (possibly sliding) box
    whose minimum-image distance falls in each shell [edges[k], edges[k+1]) (edges > 0, below
    half the box): a k-d tree over the spheres and their y images (:func:`y_images`), periodic
    in x and z."""
    from scipy.spatial import cKDTree

    lx, ly, lz = space.lengths
    reach = float(edges[-1])
    xa, _, _ = y_images(x, None, space, reach)
    big = 4.0 * ly + 4.0 * reach  # y is not periodic for the tree: the images stand in for it
    size = [lx, big, lz]

    def fold(q):
        return np.column_stack([q[:, 0] % lx, q[:, 1] - space.y_lo + reach + 1.0, q[:, 2] % lz])

    real, every = cKDTree(fold(x), boxsize=size), cKDTree(fold(xa), boxsize=size)
    below = real.count_neighbors(every, np.nextafter(np.asarray(edges, float), 0.0))
    return np.diff(below).astype(np.int64)


def contact_value(edges: np.ndarray, counts: np.ndarray, n: int, volume: float,
                  fit_bins: int | None = None) -> float:
    """g(r -> 1+), the radial distribution at contact, of n spheres in ``volume`` (d^3) from
    the mean ordered pair counts per snapshot in the shells between ``edges``
    (:func:`pair_distance_counts`), extrapolated to r = 1 by a least-squares line through
    ln g(r) over the first ``fit_bins`` shells (all by default), weighted by the counts: near
    contact g falls off about exponentially, steeply in dense flows."""
    edges = np.asarray(edges, float)
    shell = 4.0 / 3.0 * np.pi * (edges[1:] ** 3 - edges[:-1] ** 3)
    ideal = n * (n / volume) * shell  # ordered pairs of an ideal gas in each shell
    g = np.asarray(counts, float) / ideal
    k = len(g) if fit_bins is None else fit_bins
    r = 0.5 * (edges[1:] + edges[:-1])[:k]
    ok = g[:k] > 0
    if ok.sum() < 2:
        return float("nan")
    w = np.sqrt(np.asarray(counts, float)[:k][ok])  # Poisson: sd(ln g) ~ 1 / sqrt(count)
    a, b = np.polyfit(r[ok] - 1.0, np.log(g[:k][ok]), 1, w=w)
    return float(np.exp(b))
