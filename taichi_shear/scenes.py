"""Scenes (NumPy only): initial positions and velocities of flowing and wall spheres.

* ``shear_cell``: the paper's plane shear cell between bumpy walls (hexagonal or disordered), flat
  walls at y = -1 and y = H + 1, the top wall moving at +x.
* ``binary_collision``: one flowing sphere against a flowing sphere, a fixed wall sphere or a flat
  wall, head on (or with an impact parameter), in an otherwise empty cell.
* ``periodic_box``: N spheres in a fully periodic cube at a given volume fraction and temperature.
* ``simple_shear_box``: the same cube with Lees-Edwards (sliding) boundaries in y at a shear rate,
  started with the linear profile u = shear_rate (y - L/2) plus thermal noise.

In the shear cell the flowing spheres are placed at random by default (``placement = "random"``,
:func:`place_random`): centres drawn uniformly in the free region, then pushed apart until no two
overlap (and none overlaps a wall sphere), which gives a disordered packing like the paper's
random placement at any volume fraction well below jamming (0.64).  Random sequential addition,
the literal reading, would jam near 0.38, below the paper's 0.45; melting a lattice by an elastic
run would need the engine to build a scene.  ``placement = "lattice"`` (and the boxes) use a
staggered lattice fitted to the free region (square layers along y, alternate layers shifted by
half a spacing in x and z): a seeded random subset of its sites is kept and each sphere is
jittered inside a ball small enough that no two spheres can overlap.  From rest that start
crystallises (docs/reproduction.md, "Both initial states").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import walls as W
from .space import Box, displacement_np
from .units import (
    SPHERE_VOLUME,  # noqa: E402,F401
    WALL_SPEED,
)
from .walls import BumpyWall, FlatWall

"""Volume of a sphere of diameter 1 (d^3)."""

MAX_JITTER = 0.1
"""Largest random displacement (d) of a lattice site."""


@dataclass
class Scene:
    """Everything the engine needs to start: geometry (d) and the initial state (d, V).

    Spheres 0..n_flow-1 are flowing, the rest are wall spheres (``wall_id`` 0 = bottom, 1 = top).
    ``box`` = (Lx, Ly, Lz): Ly is the binned y extent, from y_lo to y_lo + Ly.
    """

    name: str
    box: tuple[float, float, float]
    y_lo: float
    y_hi: float
    periodic_y: bool
    flat_walls: bool
    x: np.ndarray
    v: np.ndarray
    n_flow: int
    wall_id: np.ndarray
    accessible_volume: float
    info: dict = field(default_factory=dict)

    @property
    def n_wall(self) -> int:
        return len(self.x) - self.n_flow

    @property
    def space(self) -> Box:
        """The periodic cell (space.Box) at t = 0: every minimum image and wrap goes through
        it (a sliding box's later offsets: ``Box.at_step``)."""
        return Box(tuple(float(b) for b in self.box), float(self.y_lo), bool(self.periodic_y),
                   self.shear_rate)

    @property
    def shear_rate(self) -> float:
        """Imposed shear rate of a sliding (Lees-Edwards) box (V/d); 0 for the other scenes."""
        return float(self.info.get("shear_rate", 0.0))

    @property
    def gap(self) -> float:
        """H, the gap between the bumpy walls' tops (d); the box height where there are none."""
        return float(self.info.get("H", self.box[1]))

    @property
    def wall_speed(self) -> float:
        """Speed of the moving wall (V); 1 where there is none (the unit)."""
        return float(self.info.get("wall_speed", WALL_SPEED))

    @property
    def bumpy_walls(self) -> tuple[BumpyWall, ...]:
        """The bumpy walls present (bottom first), each with its spheres and velocity."""
        walls = []
        xw, vw, wid = self.x[self.n_flow:], self.v[self.n_flow:], np.asarray(self.wall_id)
        for w, top in ((0, 0.0), (1, self.gap)):
            mine = wid == w
            if np.any(mine):
                vel = np.array([vw[mine][:, k].mean() for k in range(3)])
                walls.append(BumpyWall(w, xw[mine], top, vel))
        return tuple(walls)

    @property
    def flat_wall_planes(self) -> tuple[FlatWall, ...]:
        """The flat walls at y_lo and y_hi, if the scene has them."""
        return (FlatWall(float(self.y_lo), 1), FlatWall(float(self.y_hi), -1)) \
            if self.flat_walls else ()

    @classmethod
    def from_meta(cls, scene_meta: dict, state: dict) -> Scene:
        """The scene of a saved run: ``scene_meta`` is the ``scene`` entry of a state file's or
        summary's meta, ``state`` its arrays (x, v, n_flow, wall_id).  Files written before
        ``periodic_y`` and ``flat_walls`` were recorded get the values of their scene kind."""
        name = scene_meta["name"]
        info_keys = set(scene_meta) - {"name", "n_flow", "n_wall", "box", "y_lo", "y_hi",
                                       "accessible_volume", "mean_volume_fraction",
                                       "periodic_y", "flat_walls"}
        return cls(name, tuple(scene_meta["box"]), scene_meta["y_lo"], scene_meta["y_hi"],
                   bool(scene_meta.get("periodic_y", name in ("box", "simple_shear"))),
                   bool(scene_meta.get("flat_walls", name == "shear")),
                   np.asarray(state["x"]), np.asarray(state["v"]), int(state["n_flow"]),
                   np.asarray(state["wall_id"]), scene_meta["accessible_volume"],
                   info={k: scene_meta[k] for k in info_keys})

    @property
    def mean_volume_fraction(self) -> float:
        """Flowing-sphere volume over the accessible volume."""
        return self.n_flow * SPHERE_VOLUME / self.accessible_volume


def _lattice_shape(lx: float, ly: float, lz: float, periodic_y: bool, n: int):
    """The staggered lattice with at least n sites in [0,lx) x [0, ly] x [0,lz) whose
    nearest-neighbour distance is largest: (nn, nx, nz, nl, dy).  Every (nx, nz) up to
    (lx + 1, lz + 1) is tried at once; the first best in nx-major order wins, as a loop over nx
    then nz taking only a strictly larger distance would choose."""
    nx = np.arange(1, int(lx) + 2, dtype=np.float64)[:, None]
    nz = np.arange(1, int(lz) + 2, dtype=np.float64)[None, :]
    per_layer = nx * nz
    nl = np.maximum(1.0, np.ceil(n / per_layer))
    if periodic_y:
        nl = nl + nl % 2  # alternate layers must tile the periodic y direction
        dy = ly / nl
    else:
        with np.errstate(divide="ignore"):
            dy = np.where(nl > 1, ly / (nl - 1), np.inf)
    sx, sz = lx / nx, lz / nz
    nn = np.minimum(np.minimum(np.minimum(sx, sz), 2.0 * dy),
                    np.sqrt((sx / 2) ** 2 + (sz / 2) ** 2 + dy**2))
    nn = np.where(nl == 1, np.minimum(sx, sz), nn)
    i, j = np.unravel_index(int(np.argmax(nn)), nn.shape)
    return float(nn[i, j]), i + 1, j + 1, int(nl[i, j]), float(dy[i, j])


def _lattice(lx: float, ly: float, lz: float, y0: float, periodic_y: bool, n: int):
    """Best staggered lattice with at least n sites in [0,lx) x [y0, y0+ly] x [0,lz).

    Returns (sites (m, 3), nearest-neighbour distance); the distance is maximised.  Sites go
    layer by layer (y), then row by row (z), then along x.
    """
    nn, nx, nz, nl, dy = _lattice_shape(lx, ly, lz, periodic_y, n)
    sx, sz = lx / nx, lz / nz
    k, j, i = (a.ravel().astype(np.float64) for a in
               np.meshgrid(np.arange(nl), np.arange(nz), np.arange(nx), indexing="ij"))
    off = np.where(k % 2 == 1, 0.5, 0.0)
    if nl > 1:
        y = y0 + (k + (0.5 if periodic_y else 0.0)) * dy
    else:
        y = np.full_like(k, y0 + 0.5 * ly)
    return np.stack([(i + off + 0.25) * sx, y, (j + off + 0.25) * sz], axis=1), nn


def lattice_capacity(lx: float, ly: float, lz: float, periodic_y: bool) -> int:
    """Most spheres the placer can put without overlap in the given free region (y extent ly)."""
    lo, hi = 1, int(lx * (ly + 1) * lz * 2) + 2
    while lo < hi:  # largest n whose best lattice still has nn >= 1
        mid = (lo + hi + 1) // 2
        nn = _lattice_shape(lx, ly, lz, periodic_y, mid)[0]
        if nn >= 1.0:
            lo = mid
        else:
            hi = mid - 1
    return lo


def cube_root_draws(u: np.ndarray) -> np.ndarray:
    """u ** (1/3) elementwise, through the C library's pow (Python's math.pow), one element at
    a time.  NumPy's own ``u ** (1/3)`` takes a CPU-dispatched SIMD path on a CPU with AVX-512
    (numpy.lib.introspect.opt_func_info lists X86_V4 for float64 power), which differs from
    the C library's pow in the last bit for some u: the jittered lattice, and so every
    trajectory started from it, then depended on the CPU model.  math.pow gives the values
    NumPy gives on a CPU without AVX-512, on every x86-64 CPU."""
    return np.array([math.pow(float(x), 1.0 / 3.0) for x in u.ravel()]).reshape(u.shape)


def place_flowing(
    rng: np.random.Generator, n: int, lx: float, ly: float, lz: float, y0: float, periodic_y: bool,
    obstacles: np.ndarray | None = None, box=None, tries: int = 20,
) -> np.ndarray:
    """(n, 3) non-overlapping centres in the free region (see module doc); raises ValueError when
    n spheres do not fit.  ``obstacles`` (m, 3), e.g. wall spheres, must stay 1 away: a jitter that
    comes closer is drawn again (up to ``tries`` times, then the bare lattice site is kept, which
    the caller places 1 away from every obstacle)."""
    if n == 0:
        return np.zeros((0, 3))
    sites, nn = _lattice(lx, ly, lz, y0, periodic_y, n)
    if nn < 1.0:
        raise ValueError(f"{n} spheres do not fit in the free region (lattice spacing {nn:.3f} < 1)")
    p = sites[np.sort(rng.choice(len(sites), n, replace=False))]
    amp = min(MAX_JITTER, 0.5 * (nn - 1.0))
    todo = np.arange(n)
    base = p.copy()
    for _ in range(tries if amp > 0 else 0):
        u = rng.normal(size=(len(todo), 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        p[todo] = base[todo] + u * amp * cube_root_draws(rng.uniform(size=(len(todo), 1)))
        if obstacles is None or len(obstacles) == 0:
            break
        close = _near_obstacles(p[todo], obstacles, box)
        todo = todo[close]
        if len(todo) == 0:
            break
    else:
        p[todo] = base[todo]
    p[:, 0] %= lx
    p[:, 2] %= lz
    if periodic_y:
        p[:, 1] = y0 + (p[:, 1] - y0) % ly
    return p


CLEARANCE = 0.01
"""Least gap (d) :func:`place_random` leaves between two spheres (and a sphere and a wall
sphere): pairs closer than 1 + 2 CLEARANCE are pushed to that distance until every distance is
at least 1 + CLEARANCE, so that no two spheres start touching (a start with every sphere at
contact would open with a burst of collisions)."""

RANDOM_MAX_FRACTION = 0.58
"""Largest volume fraction of the gap (n pi/6 over lx lz H) that :func:`place_random` takes
on: below random close packing (0.64), with room for the push-off to converge (the paper's
cell: 0.456).  Denser starts need the lattice."""

PUSH_SWEEPS = 20_000
"""Most push-off sweeps :func:`place_random` makes before it gives up (a few hundred suffice
at the paper's volume fraction)."""


PUSH_REPORT_S = 5.0
"""Seconds between two reports of :func:`place_random`'s push-off."""


def random_capacity(lx: float, h: float, lz: float) -> int:
    """Most spheres :func:`place_random` takes on in a cell lx x h x lz (h: the gap)."""
    return int(RANDOM_MAX_FRACTION * lx * h * lz / SPHERE_VOLUME)


def place_random(
    rng: np.random.Generator, n: int, lx: float, lz: float, y_draw: tuple[float, float],
    y_keep: tuple[float, float], obstacles: np.ndarray, box, report=None,
) -> np.ndarray:
    """(n, 3) centres, periodic in x and z, at least 1 + CLEARANCE apart and from every
    obstacle: drawn uniformly in [0, lx) x y_draw x [0, lz), then pushed apart.  Each sweep
    finds the pairs closer than 1 + 2 CLEARANCE (scipy's k-d tree) and moves both spheres of a
    pair half the way to that separation along their line of centres (a sphere against an
    obstacle the whole way), keeping centres within y_keep.  Raises ValueError if PUSH_SWEEPS sweeps leave an
    overlap (n too large for the region).  ``report(text)``, if given, hears how the push-off
    goes about every PUSH_REPORT_S seconds (a placement of millions takes minutes)."""
    import time

    from scipy.spatial import cKDTree

    gap = y_draw[1] - y_draw[0] + 1.0  # the drawing region is the gap less a radius a side
    fraction = n * SPHERE_VOLUME / (lx * lz * gap)
    if fraction > RANDOM_MAX_FRACTION:
        raise ValueError(f"{n} spheres fill {fraction:.2f} of the gap, above the "
                         f"{RANDOM_MAX_FRACTION} the random placement takes on: use "
                         f"scene.placement = 'lattice' or fewer spheres")
    x = np.column_stack([rng.uniform(0.0, lx, n), rng.uniform(*y_draw, n),
                         rng.uniform(0.0, lz, n)])
    obstacles = np.zeros((0, 3)) if obstacles is None else obstacles
    lo = min(y_keep[0], float(obstacles[:, 1].min()) if len(obstacles) else y_keep[0]) - 2.0
    span = 2.0 * (max(y_keep[1], float(obstacles[:, 1].max()) if len(obstacles) else 0.0)
                  - lo) + 4.0
    period = np.array([lx, 0.0, lz])
    last = time.perf_counter()
    for sweep in range(PUSH_SWEEPS):
        allx = np.vstack([x, obstacles])
        folded = np.column_stack([allx[:, 0] % lx, allx[:, 1] - lo, allx[:, 2] % lz])
        tree = cKDTree(folded, boxsize=[lx, span, lz])
        pairs = tree.query_pairs(1.0 + 2.0 * CLEARANCE, output_type="ndarray")
        pairs = pairs[pairs[:, 0] < n]  # i < j: i is always a flowing sphere
        if len(pairs) == 0:
            break
        if report is not None and time.perf_counter() - last > PUSH_REPORT_S:
            last = time.perf_counter()
            report(f"pushing the spheres apart: sweep {sweep + 1}, {len(pairs):,} pairs "
                   f"still closer than {1.0 + 2.0 * CLEARANCE:g} d")
        d = allx[pairs[:, 0]] - allx[pairs[:, 1]]
        d -= np.round(d / np.where(period > 0, period, 1.0)) * period  # x, z minimum image
        dist = np.linalg.norm(d, axis=1)
        if dist.min() >= 1.0 + CLEARANCE:
            break
        gap = (1.0 + 2.0 * CLEARANCE - dist) / np.maximum(dist, 1e-12)
        both = pairs[:, 1] < n
        share = np.where(both, 0.5, 1.0)[:, None]
        move = np.zeros_like(x)
        np.add.at(move, pairs[:, 0], share * gap[:, None] * d)
        np.add.at(move, pairs[both, 1], -0.5 * gap[both, None] * d[both])
        x += move
        x[:, 1] = np.clip(x[:, 1], *y_keep)
        x[:, 0] %= lx
        x[:, 2] %= lz
    else:
        raise ValueError(f"{n} spheres could not be pushed apart in the free region within "
                         f"{PUSH_SWEEPS} sweeps (too dense: use placement = 'lattice')")
    return x


def _near_any(c: np.ndarray, others: np.ndarray, box) -> bool:
    d = displacement_np(c, others, box, False)
    return bool(np.min(np.einsum("ij,ij->i", d, d)) < 1.0)


CANDIDATE_MARGIN = 1e-6
"""Extra radius (d) of the k-d tree's candidate search, far above its rounding."""


def _near_obstacles(points: np.ndarray, obstacles: np.ndarray, box) -> np.ndarray:
    """For each point (m, 3), whether an obstacle centre is closer than 1 (periodic in x and z).

    A k-d tree (scipy's, toroidal in x and z) gives the obstacles within 1 + CANDIDATE_MARGIN of
    each point, and :func:`_near_any`'s own test decides on those candidates alone: the answer
    is the same as testing every obstacle, at O(m log n) instead of O(m n)."""
    from scipy.spatial import cKDTree

    lx, _, lz = box
    y_lo = min(float(np.min(obstacles[:, 1])), float(np.min(points[:, 1]))) - 2.0
    y_span = 2.0 * (max(float(np.max(obstacles[:, 1])), float(np.max(points[:, 1]))) - y_lo) + 4.0

    def fold(q):
        return np.column_stack([q[:, 0] % lx, q[:, 1] - y_lo, q[:, 2] % lz])

    tree = cKDTree(fold(obstacles), boxsize=[lx, y_span, lz])
    cands = tree.query_ball_point(fold(points), 1.0 + CANDIDATE_MARGIN)
    return np.array([bool(c) and _near_any(q, obstacles[c], box) for q, c in zip(points, cands)],
                    dtype=bool)


def min_distance(x: np.ndarray, box, periodic_y: bool, n_first: int | None = None) -> float:
    """Smallest centre distance between sphere i < n_first (default all) and any other sphere."""
    n_first = len(x) if n_first is None else n_first
    best = math.inf
    for i in range(n_first):
        d = displacement_np(x[i], x[i + 1 :], box, periodic_y)
        if len(d):
            best = min(best, float(np.sqrt(np.min(np.einsum("ij,ij->i", d, d)))))
    return best


def initial_velocities(
    rng: np.random.Generator, y: np.ndarray, h: float, init: str, fluct: float, wall_speed: float
) -> np.ndarray:
    """(n, 3) velocities: at rest or the linear profile u = wall_speed y / h, plus isotropic
    Gaussian noise of standard deviation ``fluct`` (V) per component."""
    v = rng.normal(0.0, fluct, (len(y), 3)) if fluct > 0 else np.zeros((len(y), 3))
    if init == "linear":
        v[:, 0] += wall_speed * np.clip(y / h, 0.0, 1.0)
    return v


def shear_cell(
    n: int,
    psi: float,
    lx: float = 20.0,
    lz: float = 10.0,
    h: float = 18.0,
    wall: str = "hex",
    init: str = "rest",
    init_fluct: float = 0.0,
    wall_speed: float = 1.0,
    seed: int = 0,
    flat_walls: bool = True,
    placement: str = "random",
    report=None,
) -> Scene:
    """The paper's plane shear cell (docs/physics.md): bumpy walls with tops at y = 0 and y = H, flat walls
    at y = -1 and y = H + 1, flowing spheres placed between y = 0.5 and H - 0.5 (at random or on
    a jittered lattice, see the module doc; either may let a sphere sink into the gaps between
    wall spheres, never into one or below a flat wall).  ``report``: as for
    :func:`place_random`."""
    rng = np.random.default_rng(seed)
    if wall == "hex":
        wxz = W.hex_wall_xz(psi, lx, lz)
        bottom_xz, top_xz = wxz, wxz
    else:
        target = W.disordered_wall_target(lx, lz)
        bottom_xz = W.disordered_wall_xz(rng, lx, lz, target)
        top_xz = W.disordered_wall_xz(rng, lx, lz, target)
    walls = [np.column_stack([bottom_xz[:, 0], np.full(len(bottom_xz), -0.5), bottom_xz[:, 1]]),
             np.column_stack([top_xz[:, 0], np.full(len(top_xz), h + 0.5), top_xz[:, 1]])]
    # outer layers touch the wall tops; the jitter may push a sphere into the gaps between wall
    # spheres (so the moving wall can set a packing at rest in motion), never into a wall sphere
    xw = np.vstack(walls)
    if placement == "random":
        xf = place_random(rng, n, lx, lz, (0.5, h - 0.5), (-0.5, h + 0.5), xw,
                          (lx, h + 2.0, lz), report)
    else:
        xf = place_flowing(rng, n, lx, h - 1.0, lz, 0.5, False, obstacles=xw,
                           box=(lx, h + 2.0, lz))
    vf = initial_velocities(rng, xf[:, 1], h, init, init_fluct, wall_speed)
    vw = np.zeros_like(xw)
    vw[len(bottom_xz):, 0] = wall_speed
    extra_b = W.accessible_extra_volume(bottom_xz, lx, lz)
    extra_t = W.accessible_extra_volume(top_xz, lx, lz)
    vol = lx * lz * h + extra_b + extra_t
    return Scene(
        name="shear",
        box=(lx, h + 2.0, lz),
        y_lo=-1.0,
        y_hi=h + 1.0,
        periodic_y=False,
        flat_walls=flat_walls,
        x=np.vstack([xf, xw]),
        v=np.vstack([vf, vw]),
        n_flow=n,
        wall_id=np.concatenate([np.zeros(len(bottom_xz), int), np.ones(len(top_xz), int)]),
        accessible_volume=vol,
        info={"walls": [len(bottom_xz), len(top_xz)], "psi": psi, "H": h, "wall": wall,
              "wall_speed": wall_speed, "placement": placement},
    )


def binary_collision(partner: str, speed: float = 1.0, impact: float = 0.0, gap: float = 0.01,
                     copies: int = 1, phase_span: float = 0.0, size: float = 8.0) -> Scene:
    """``copies`` independent head-on collisions side by side along x (3 d apart).

    In each, a flowing sphere moving at ``speed`` along -y meets its partner after an edge-to-edge
    gap of ``gap + k phase_span / copies`` (d), k = 0..copies-1: with phase_span = speed dt the
    onsets of contact sample every phase of the time step evenly.  partner: "sphere" (a free
    flowing sphere at rest), "wall_sphere" (fixed, infinite mass) or "flat_wall" (the plane
    y = y_lo).  ``impact`` offsets the moving sphere along x (d).  Flowing spheres come first:
    movers 0..copies-1, then (for "sphere") their partners.
    """
    lx = max(size, 3.0 * copies)
    cx = (np.arange(copies) + 0.5) * lx / copies
    gaps = gap + np.arange(copies) * phase_span / copies
    c = size / 2.0
    movers_v = np.tile([0.0, -speed, 0.0], (copies, 1))
    if partner == "flat_wall":
        x = np.column_stack([cx + impact, 0.5 + gaps, np.full(copies, c)])
        v = movers_v
        n_flow, wall_id, periodic_y, flat = copies, np.zeros(0, int), False, True
    else:
        movers = np.column_stack([cx + impact, c + 1.0 + gaps, np.full(copies, c)])
        partners = np.column_stack([cx, np.full(copies, c), np.full(copies, c)])
        x = np.vstack([movers, partners])
        v = np.vstack([movers_v, np.zeros((copies, 3))])
        n_flow = 2 * copies if partner == "sphere" else copies
        wall_id = np.zeros(0 if partner == "sphere" else copies, int)
        periodic_y, flat = True, False
    x[:, 0] %= lx
    return Scene("binary", (lx, size, size), 0.0, size, periodic_y, flat, x, v, n_flow,
                 wall_id, lx * size * size,
                 info={"partner": partner, "speed": speed, "copies": copies})


def periodic_box(n: int, phi: float, temperature: float = 1.0, seed: int = 0) -> Scene:
    """N spheres in a periodic cube of side (n (pi/6) / phi)^(1/3) with Gaussian velocities of
    temperature T (V^2, per component variance) and zero total momentum."""
    rng = np.random.default_rng(seed)
    side = (n * SPHERE_VOLUME / phi) ** (1.0 / 3.0)
    x = place_flowing(rng, n, side, side, side, 0.0, True)
    v = rng.normal(0.0, math.sqrt(temperature), (n, 3))
    v -= v.mean(axis=0)
    return Scene("box", (side, side, side), 0.0, side, True, False, x, v, n, np.zeros(0, int),
                 side**3, info={"phi": phi, "temperature": temperature})


def simple_shear_box(n: int, phi: float, shear_rate: float, init_fluct: float = 0.0,
                     seed: int = 0) -> Scene:
    """N spheres in a cube of side (n (pi/6) / phi)^(1/3) with Lees-Edwards boundaries in y
    (space.py: the images above and below slide at +-shear_rate L along x), placed as in
    :func:`periodic_box` and started on the imposed profile u = shear_rate (y - L/2) e_x plus
    Gaussian noise of ``init_fluct`` (V) per component, the noise's mean removed."""
    rng = np.random.default_rng(seed)
    side = (n * SPHERE_VOLUME / phi) ** (1.0 / 3.0)
    x = place_flowing(rng, n, side, side, side, 0.0, True)
    v = rng.normal(0.0, init_fluct, (n, 3)) if init_fluct > 0 else np.zeros((n, 3))
    v -= v.mean(axis=0)
    v[:, 0] += shear_rate * (x[:, 1] - 0.5 * side)
    return Scene("simple_shear", (side, side, side), 0.0, side, True, False, x, v, n,
                 np.zeros(0, int), side**3,
                 info={"phi": phi, "shear_rate": shear_rate, "init_fluct": init_fluct})
