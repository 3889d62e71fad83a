"""The headless renderer: pixels where the geometry says, depth order, movies, no display."""

import os
import subprocess
import sys

import numpy as np
import pytest

from taichi_shear import backend


@pytest.fixture(scope="module")
def raster():
    backend.init("cpu", "f64", 1)
    from render.raster import Raster

    return Raster(160, 120, 8)


def test_sphere_lands_on_the_expected_pixel_with_its_colour(raster):
    # orthographic, 10 px per d: a sphere 2 d right of and 1 d above the axis
    img = raster.draw(np.array([[2.0, 1.0, 5.0]]), np.array([[1.0, 0.0, 0.0]]), np.array([0.5]),
                      False, 0.0, 10.0, light=(0.0, 0.0, 1.0))
    assert img.shape == (120, 160, 3)
    cx, cy = 80 + 20, 60 - 10  # column, row of the centre
    # at the centre the normal faces the light: full colour (the pixel centre is 0.05 d off)
    assert img[cy, cx, 0] >= 250 and img[cy, cx, 1] == 0 and img[cy, cx, 2] == 0
    assert tuple(img[cy, cx + 7]) == (255, 255, 255)  # 0.7 d from the centre: background
    assert img[cy, cx + 4, 0] < 255 and img[cy, cx + 4, 1] == 0  # shaded towards the rim
    covered = np.argwhere(np.any(img != 255, axis=2))
    assert covered[:, 1].min() >= cx - 5 and covered[:, 1].max() <= cx + 5


def test_the_nearer_of_two_overlapping_spheres_wins_in_any_order(raster):
    near = [0.0, 0.0, 5.0]
    far = [0.2, 0.0, 5.6]
    red, blue = [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]
    for order in ((0, 1), (1, 0)):
        c = np.array([near, far])[list(order)]
        col = np.array([red, blue])[list(order)]
        img = raster.draw(c, col, np.array([0.5, 0.5]), False, 0.0, 10.0, light=(0, 0, 1))
        assert img[60, 80, 0] > 200 and img[60, 80, 2] == 0  # red (nearer) at the centre
        assert img[60, 86, 2] > 0  # the far sphere shows where the near one ends


def test_perspective_projection(raster):
    focal = 100.0
    img = raster.draw(np.array([[1.0, 0.0, 10.0]]), np.array([[0.0, 1.0, 0.0]]),
                      np.array([0.5]), True, focal, 0.0, light=(0, 0, 1))
    # x = 1 at depth 10 -> 10 px right of the centre; radius 0.5 d -> 5 px
    assert img[60, 80 + 10, 1] >= 250 and img[60, 80 + 10, 0] == 0
    assert img[60, 80 + 16, 0] == 255 and img[60, 80 + 3, 0] == 255  # background either side


def test_views_of_the_shear_cell_show_spheres():
    backend.init("cpu", "f64", 1)
    from render.views import VIEWS, Renderer
    from taichi_shear.scenes import shear_cell

    sc = shear_cell(300, np.pi / 3, lx=8.0, lz=6.0, h=6.0, seed=1, init="linear")
    r = Renderer(sc, 320, 180)
    for view in VIEWS:
        img = r.frame(sc.x, sc.v, view, "vx")
        drawn = np.mean(np.any(img[:, :320 - 70] != 255, axis=2))
        assert drawn > 0.1, view
    img = r.frame(sc.x, sc.v, "side", "vx")
    assert img.shape == (180, 320, 3)  # the size asked, the colour bar's 70 columns included
    assert np.any(img[:, 320 - 70:] != 255)  # the bar is drawn there
    assert r.frame(sc.x, sc.v, "side", "status").shape == (180, 320, 3)  # no bar: white


def test_movie_has_the_requested_frames_and_size(tmp_path):
    from render.movie import MovieWriter

    w = MovieWriter(str(tmp_path / "m.mp4"), fps=10)
    for k in range(7):
        frame = np.zeros((48, 64, 3), np.uint8)
        frame[:, : 8 * (k + 1)] = 200
        w.append(frame)
    w.close()
    import imageio.v2 as imageio

    reader = imageio.get_reader(str(tmp_path / "m.mp4"))
    got = [f for f in reader]
    reader.close()
    assert len(got) == 7 and got[0].shape == (48, 64, 3)
    assert got[6][:, :50].mean() > 150 and got[0][:, 20:].mean() < 50  # the frames in order


@pytest.mark.slow
def test_live_frames_during_a_run_and_no_display_needed(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "taichi_shear.cli", "run", "--n", "300", "--lx", "8", "--lz",
           "6", "--h", "6", "--psi", "pi/3", "--init", "linear", "--steps", "3000",
           "--series_every", "500", "--profile_every", "500", "--live", "true", "--movie_every", "500",
           "--movie_width", "320", "--movie_height", "180", "--snapshot_every", "1000",
           "--out", str(out), "--progress", "false"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    import imageio.v2 as imageio

    reader = imageio.get_reader(str(out / "movie_side.mp4"))
    n = sum(1 for _ in reader)
    reader.close()
    assert n == 6  # steps 500, 1000, ..., 3000
    assert (out / "latest.png").stat().st_size > 0
    live = (out / "movie_side.mp4").read_bytes()
    movie = [sys.executable, "-m", "taichi_shear.cli", "movie", str(out), "--view", "side",
             "--color", "status", "--size", "160x120"]
    m = subprocess.run(movie, capture_output=True, text=True, env=env, timeout=600)
    assert m.returncode == 0, m.stderr
    assert "3 frames" in m.stdout and (out / "snapshots_side.mp4").stat().st_size > 0
    assert (out / "movie_side.mp4").read_bytes() == live  # the live viewer's movie is kept
    again = subprocess.run(movie, capture_output=True, text=True, env=env, timeout=600)
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert subprocess.run(movie + ["--overwrite"], capture_output=True, text=True, env=env,
                          timeout=600).returncode == 0


def test_profile_and_history_plots(tmp_path):
    import math

    from ekt import solve
    from render.plots import plot_profiles, plot_temperature_history

    y = (np.arange(20) + 0.5) * 0.9
    prof = {"y": y, "nu": np.full(20, 0.45), "nu_err": np.full(20, 0.01), "u": y / 18,
            "T": np.full(20, 1e-3)}
    r = solve(0.7, math.pi / 5, 0.45, bc="corrected")
    plot_profiles(str(tmp_path / "p.png"), prof, 18.0, ekt=r)
    t = np.linspace(0.1, 100, 50)
    plot_temperature_history(str(tmp_path / "t.png"), t, 1 / (1 + t) ** 2, haff=True)
    for name in ("p.png", "t.png"):
        assert (tmp_path / name).stat().st_size > 1000


@pytest.mark.parametrize("perspective", [False, True])
def test_skipping_hidden_pixels_changes_no_pixel(perspective):
    """400 spheres heaped in depth (most pixels covered 5-10 times, many spheres overlapping):
    the image with the hidden-pixel skip equals the one that computes every covered pixel's
    depth, in both projections."""
    backend.init("cpu", "f64", 1)
    from render.raster import Raster

    rng = np.random.default_rng(7)
    n = 400
    centers = np.column_stack([rng.uniform(-4, 4, n), rng.uniform(-3, 3, n),
                               rng.uniform(6, 14, n)])
    colors = rng.uniform(0.2, 1.0, (n, 3))
    radii = rng.uniform(0.3, 0.8, n)
    imgs = []
    for skip in (True, False):
        r = Raster(160, 120, n, skip_hidden=skip)
        imgs.append(r.draw(centers, colors, radii, perspective, 150.0, 20.0))
    assert (imgs[0] != 255).any(axis=2).mean() > 0.5  # mostly covered
    assert np.array_equal(imgs[0], imgs[1])
