"""Wall lattices and the accessible mean volume fraction of the paper's cells."""

import math

import numpy as np
import pytest

from taichi_shear import scenes, walls


@pytest.mark.parametrize("psi, per_wall, nu_paper", [(math.pi / 5, 170, 0.45),
                                                     (math.pi / 3, 77, 0.44)])
def test_wall_counts_and_mean_volume_fraction(psi, per_wall, nu_paper):
    sc = scenes.shear_cell(3132, psi, seed=0)
    assert sc.info["walls"] == [per_wall, per_wall]
    assert sc.n_wall == 2 * per_wall
    assert abs(sc.mean_volume_fraction - nu_paper) < 0.01


@pytest.mark.parametrize("psi", [math.pi / 5, math.pi / 3, 0.9])
def test_lattice_tiles_the_periodic_wall(psi):
    """Nearest wall-sphere distances, across the periodic faces too, are close to the ideal
    hexagonal spacing a = 2 sin(psi): no seam where the lattice wraps."""
    lx, lz = 20.0, 10.0
    xz = walls.hex_wall_xz(psi, lx, lz)
    d = xz[:, None, :] - xz[None, :, :]
    d[..., 0] -= lx * np.round(d[..., 0] / lx)
    d[..., 1] -= lz * np.round(d[..., 1] / lz)
    r = np.sqrt((d**2).sum(-1))
    np.fill_diagonal(r, np.inf)
    nearest = r.min(axis=1)
    a = 2 * math.sin(psi)
    assert np.ptp(nearest) < 1e-9  # every sphere sees the same nearest distance
    assert 0.9 * a < nearest[0] < 1.1 * a


def test_accessible_volume_flat_limit_and_resolution():
    """Without gaps (touching wall spheres in a dense square-free limit the extra is small) and,
    for the paper's walls, the grid result is converged at the default resolution."""
    xz = walls.hex_wall_xz(math.pi / 5, 20.0, 10.0)
    coarse = walls.accessible_extra_volume(xz, 20.0, 10.0, res=0.05)
    fine = walls.accessible_extra_volume(xz, 20.0, 10.0, res=0.02)
    assert coarse == pytest.approx(fine, rel=1e-3)
    # a flat wall (no wall spheres, centres stop 0.5 above the flat wall at y = -1): centres reach
    # y = -0.5, so the gap region adds exactly one unit of height over the wall's area
    empty = walls.accessible_extra_volume(np.zeros((0, 2)), 20.0, 10.0)
    assert empty == pytest.approx(20.0 * 10.0 * 1.0)


@pytest.mark.parametrize("placement", ["random", "lattice"])
def test_initial_placement_has_no_overlap(placement):
    for psi in (math.pi / 5, math.pi / 3):
        sc = scenes.shear_cell(3132, psi, seed=2, placement=placement)
        assert scenes.min_distance(sc.x, sc.box, False, sc.n_flow) >= 1.0
        y = sc.x[: sc.n_flow, 1]
        # the outer layers may sink into the gaps between wall spheres, never below the flat walls
        assert y.min() >= sc.y_lo + 0.5 and y.max() <= sc.y_hi - 0.5
        assert y.min() < 0.5 and y.max() > sc.info["H"] - 0.5
    box = scenes.periodic_box(500, 0.5, seed=1)
    assert scenes.min_distance(box.x, box.box, True) >= 1.0


def test_random_placement_is_disordered():
    """The default placement has no layers: the sphere counts in thin horizontal bins of the
    core scatter as Poisson counts do (coefficient of variation 1/sqrt(mean), 0.23 here; a
    bound of 0.3 leaves room for the push-off's short-range order), where the lattice's sit on
    its layers (about 1.7 here); and every sphere stays above the flat walls."""
    def spread(placement):
        sc = scenes.shear_cell(3132, math.pi / 5, seed=0, placement=placement)
        y = sc.x[: sc.n_flow, 1]
        counts, _ = np.histogram(y, bins=np.arange(3.0, 15.0 + 1e-9, 0.1))
        assert y.min() >= sc.y_lo + 0.5 and y.max() <= sc.y_hi - 0.5
        return counts.std() / counts.mean(), 1.0 / math.sqrt(counts.mean())

    cv, poisson = spread("random")
    assert cv < 0.3 and abs(cv - poisson) < 0.07
    assert spread("lattice")[0] > 1.0


def test_random_placement_refuses_a_region_too_full(monkeypatch):
    # 1.16 of the drawing region: refused at once, naming the lattice
    with pytest.raises(ValueError, match="placement = 'lattice'"):
        scenes.shear_cell(160, math.pi / 5, lx=6.0, lz=4.0, h=4.0, seed=0)
    # 0.44, within the bound (0.58), but given too few sweeps: refused after them
    monkeypatch.setattr(scenes, "PUSH_SWEEPS", 2)
    with pytest.raises(ValueError, match="could not be pushed apart"):
        scenes.shear_cell(200, math.pi / 5, lx=8.0, lz=6.0, h=6.0, seed=0)


def test_seeded_placement_is_reproducible():
    a = scenes.shear_cell(500, math.pi / 5, lx=10, lz=6, h=8, seed=7, init="linear",
                          init_fluct=0.1)
    b = scenes.shear_cell(500, math.pi / 5, lx=10, lz=6, h=8, seed=7, init="linear",
                          init_fluct=0.1)
    c = scenes.shear_cell(500, math.pi / 5, lx=10, lz=6, h=8, seed=8)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v)
    assert not np.array_equal(a.x, c.x)


def test_disordered_wall_is_random_monolayer():
    sc = scenes.shear_cell(3132, math.pi / 5, wall="disordered", seed=3)
    bottom = sc.x[sc.n_flow:][sc.wall_id == 0]
    assert len(bottom) > 100
    assert scenes.min_distance(bottom, sc.box, False) >= 1.0 - 1e-12
    assert 0.3 < sc.mean_volume_fraction < 0.5


@pytest.mark.parametrize("psi, wall", [(math.pi / 5, "hex"), (math.pi / 3, "hex"),
                                       (math.pi / 5, "disordered")])
def test_fast_accessible_volume_and_placement_equal_the_direct_ones(psi, wall):
    """The windowed height field and the k-d tree placement give the paper's cells bit for bit
    as the direct O(walls x grid) and O(spheres x walls) codes did."""
    import numpy as np

    from taichi_shear import scenes
    from taichi_shear import walls as W

    rng = np.random.default_rng(4)
    xz = W.hex_wall_xz(psi, 20.0, 10.0) if wall == "hex" else \
        W.disordered_wall_xz(rng, 20.0, 10.0, 278)
    fast = W._centre_height_field(xz, 20.0, 10.0, 0.05, -0.5)
    slow = W._centre_height_field_reference(xz, 20.0, 10.0, 0.05, -0.5)
    assert np.array_equal(fast[0], slow[0]) and fast[1:] == slow[1:]
    pts = np.column_stack([rng.uniform(0, 20, 3000), rng.uniform(-0.2, 1.5, 3000),
                           rng.uniform(0, 10, 3000)])
    obstacles = np.column_stack([xz[:, 0], np.full(len(xz), -0.5), xz[:, 1]])
    box = (20.0, 20.0, 10.0)
    near = scenes._near_obstacles(pts, obstacles, box)
    direct = np.array([scenes._near_any(q, obstacles, box) for q in pts])
    assert np.array_equal(near, direct) and 0 < near.sum() < len(pts)


def test_typed_geometry_of_the_paper_cell():
    """Scene.space (Box), bumpy_walls and flat_wall_planes describe the cell the engine runs:
    170 + 170 wall spheres at psi = pi/5 (340 in all), tops at 0 and H, the top wall moving at
    V, flat walls 1 below and above the tops; the Box's minimum image and wrap."""
    import numpy as np

    from taichi_shear.params import Params
    from taichi_shear.simulation import build_scene
    from taichi_shear.space import Box

    sc = build_scene(Params().validate())
    bottom, top = sc.bumpy_walls
    assert (bottom.side, top.side) == ("bottom", "top")
    assert len(bottom.centres) == len(top.centres) == 170 and sc.n_wall == 340
    assert bottom.height == -0.5 and top.height == sc.gap + 0.5 == 18.5
    assert list(bottom.velocity) == [0, 0, 0] and list(top.velocity) == [1, 0, 0]
    assert [(w.y, w.normal) for w in sc.flat_wall_planes] == [(-1.0, 1), (19.0, -1)]
    box = sc.space
    assert box.lengths == (20.0, 20.0, 10.0) and not box.periodic_y
    d = box.displacement(np.array([[19.9, 1.0, 0.1]]), np.array([[0.1, 5.0, 9.9]]))
    np.testing.assert_allclose(d, [[-0.2, -4.0, 0.2]], atol=1e-12)  # y is not periodic here
    np.testing.assert_allclose(box.wrap(np.array([[20.5, 25.0, -0.5]])), [[0.5, 25.0, 9.5]])
    cube = Box((4.0, 4.0, 4.0), 0.0, True)
    np.testing.assert_allclose(cube.wrap(np.array([[4.5, -0.5, 8.25]])), [[0.5, 3.5, 0.25]])


@pytest.mark.parametrize("lx, lz, target, tries", [(20.0, 10.0, 100, 200_000),
                                                    (7.0, 5.0, 60, 20_000),
                                                    (12.0, 9.0, 1000, 30_000)])
def test_batched_random_wall_equals_one_try_at_a_time(lx, lz, target, tries):
    """The batched random sequential addition places the same centres as one try at a time
    (a wall that reaches its count, and two that jam first) and leaves the generator where the
    one-at-a-time code leaves it, so the flowing spheres placed after it do not change."""
    import numpy as np

    from taichi_shear import walls as W

    fast_rng, ref_rng = np.random.default_rng(11), np.random.default_rng(11)
    fast = W.disordered_wall_xz(fast_rng, lx, lz, target, tries)
    ref = W._disordered_wall_xz_reference(ref_rng, lx, lz, target, tries)
    assert len(ref) > 0 and np.array_equal(fast, ref)
    assert np.array_equal(fast_rng.random(4), ref_rng.random(4))
