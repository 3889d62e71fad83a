"""The Verlet list equals the brute-force O(N^2) pair set, on dense random configurations that
cross the periodic boundaries and in the sheared cell (walls included), in both stepping modes."""

import numpy as np
import pytest
import taichi as ti
from conftest import make_sim

from taichi_shear.neighbors import brute_force_pairs


def random_dense(rng, n, side, min_dist):
    """Random sequential addition with a minimum distance below 1 (the spheres overlap: the list
    must not care), uniform over the whole periodic box, so many pairs straddle its faces."""
    pts = []
    while len(pts) < n:
        p = rng.uniform(0, side, 3)
        if pts:
            d = np.array(pts) - p
            d -= side * np.round(d / side)
            if np.min(np.einsum("ij,ij->i", d, d)) < min_dist**2:
                continue
        pts.append(p)
    return np.array(pts)


def listed_pairs(sim):
    nl = sim.engine.nl
    count, nbr = nl.count.to_numpy(), nl.nbr.to_numpy()
    return {(i, int(j)) for i in range(sim.scene.n_flow) for j in nbr[i, : count[i]]}


def expected(sim, x):
    sc = sim.scene
    pairs = brute_force_pairs(x, sc.n_flow, sc.box, 1.0 + sim.params.list_skin(), sc.periodic_y)
    if sim.mode == "serial":  # half list: each flowing pair once, in the row of its lower index
        pairs = {(i, j) for i, j in pairs if j > i}
    return pairs


@pytest.mark.parametrize("mode", ["serial", "parallel"])
@pytest.mark.parametrize("seed", [1, 2])
def test_list_matches_brute_force_dense_periodic(mode, seed):
    sim = make_sim({"kind": "box", "n": 600, "phi": 0.55, "seed": seed},
                   run={"mode": mode, "max_overlap": 0.45, "skin": 0.1})
    side = sim.scene.box[0]
    x = random_dense(np.random.default_rng(seed), 600, side, 0.6)
    sim.set_state(x, np.zeros_like(x))
    got, want = listed_pairs(sim), expected(sim, x)
    assert len(want) > 600 * 2.5  # dense: many neighbours each
    # pairs across a face: the minimum image differs from the plain difference
    cross = sum(1 for i, j in want if np.any(np.abs(x[i] - x[j]) > side / 2))
    assert cross > 100
    assert got == want


@pytest.mark.parametrize("mode", ["serial", "parallel"])
def test_list_matches_brute_force_shear_cell(mode):
    sim = make_sim({"n": 500, "lx": 10.0, "lz": 6.0, "h": 8.0, "init": "linear",
                    "init_fluct": 0.2}, run={"mode": mode})
    sim.run(3000)
    sim.engine.prime()  # rebuild now, then compare with the current positions
    x = sim.engine.positions()
    got, want = listed_pairs(sim), expected(sim, x)
    assert any(j >= sim.scene.n_flow for _, j in want)  # wall spheres are listed
    assert got == want


@ti.kernel
def _rows_from_the_full_stencil(e: ti.template()):
    """Every row rebuilt the way the team's members and the parallel mode build theirs: each
    flowing sphere scans all 27 cells around it (NeighborList.build_row)."""
    ti.loop_config(serialize=True)
    for _ in range(1):
        e.bin_spheres(False)
        for i in range(e.n_flow):
            e.nl.build_row(i, e.x, e.box, e.member_shift(0))


def _rows(sim):
    nl = sim.engine.nl
    count, nbr = nl.count.to_numpy(), nl.nbr.to_numpy()
    return [nbr[i, : count[i]].copy() for i in range(sim.scene.n_flow)]


@pytest.mark.parametrize("scene, steps", [
    ({"n": 500, "lx": 10.0, "lz": 6.0, "h": 8.0, "init": "linear", "init_fluct": 0.2}, 2000),
    ({"n": 150, "lx": 3.4, "lz": 3.4, "h": 30.0, "init": "linear", "init_fluct": 0.2}, 2000),
    ({"kind": "box", "n": 36, "phi": 0.5, "seed": 3}, 500),     # 3 cells a side: every face
    ({"kind": "box", "n": 600, "phi": 0.55, "seed": 1}, 500),
])
def test_the_half_stencil_build_gives_the_full_stencils_rows(scene, steps):
    """The serial build scans half the cells around each sphere (build_rows_half) and files
    each pair in the row of its lower index: its rows equal the full stencil's, partner for
    partner in the same (sorted) order, so the force sums run in the same order."""
    sim = make_sim(scene, run={"skin": 0.1, "max_overlap": 0.45})
    assert sim.mode == "serial"
    sim.run(steps)
    sim.engine.rebuild()
    half = _rows(sim)
    assert min(sim.engine.nl.dims) >= 3 and sum(len(r) for r in half) > sim.scene.n_flow
    if scene.get("kind") == "box" and scene["n"] == 36:
        assert sim.engine.nl.dims == (3, 3, 3)
    _rows_from_the_full_stencil(sim.engine)
    full = _rows(sim)
    for i, (a, b) in enumerate(zip(half, full)):
        assert np.array_equal(a, b), f"row {i}: {a} against {b}"
        assert np.all(np.diff(a) > 0)


def test_the_half_stencils_columns_are_the_documented_ones():
    """forward_column (arithmetic, for a runtime column index) gives the own column's next
    cell along z, then FORWARD_COLUMNS, each from the cell below up by three; with
    their mirror images and the own column they make the 3 x 3 columns around a cell once."""
    from taichi_shear import backend
    from taichi_shear.neighbors import FORWARD_COLUMNS, HALF_COLUMNS, forward_column

    backend.init("cpu", "f64", 1)  # the suite's settings (a no-op when they are in force)
    out = ti.field(ti.i32, (HALF_COLUMNS, 4))

    @ti.kernel
    def columns(cz: ti.i32):
        for q in range(HALF_COLUMNS):
            ox, oy, z0, nc = forward_column(q, cz)
            out[q, 0], out[q, 1], out[q, 2], out[q, 3] = ox, oy, z0, nc

    columns(5)
    got = [tuple(int(v) for v in row) for row in out.to_numpy()]
    assert got == [(0, 0, 6, 1)] + [(ox, oy, 4, 3) for ox, oy in FORWARD_COLUMNS]
    both = set(FORWARD_COLUMNS) | {(-ox, -oy) for ox, oy in FORWARD_COLUMNS} | {(0, 0)}
    assert len(both) == 9 == len(FORWARD_COLUMNS) * 2 + 1
