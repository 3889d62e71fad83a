"""Cameras, views of the shear cell and sphere colours; :class:`Renderer` makes whole frames.

Views (``VIEWS``):

* ``side``: orthographic, looking along -z at the flow (x) and shear (y) directions, periodic
  images along x filling the frame;
* ``slab``: the side view of a thin slab (|z - Lz/2| < 0.75 d) only;
* ``oblique``: a perspective view of the whole cell from above a corner;
* ``wall_bottom`` / ``wall_top``: orthographic, from inside the cell onto a bumpy wall, showing
  the wall lattice and the flowing spheres whose centres are within 0.75 d of the wall tops
  (those sitting in its gaps or trapped there),
  periodic images along x and z.

Colours (``COLORINGS``): ``vx`` (x-velocity, 0 to the wall speed), ``fluct`` (speed of the
fluctuation about the local mean velocity), ``height`` (y), ``status`` (trapped spheres orange,
flowing ones blue).  Wall spheres are always grey.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taichi_shear.units import COLORINGS, VIEWS  # noqa: E402,F401  (the one list of each)

WALL_GREY = (0.55, 0.55, 0.58)
TRAPPED = (0.95, 0.55, 0.1)
FREE = (0.25, 0.45, 0.75)
SLAB_HALF = 0.75
WALL_LAYER = 0.75
"""The wall views show spheres whose centre is within this of the wall-sphere tops (d): the
wall lattice, and the flowing spheres sitting in its gaps or trapped there."""
COLORBAR_PX = 70


@dataclass
class Camera:
    """eye, target, up in world coordinates (d); perspective with a vertical field of view
    ``fov`` (degrees), else orthographic with ``scale`` pixels per d."""

    eye: np.ndarray
    target: np.ndarray
    up: np.ndarray
    perspective: bool = False
    fov: float = 35.0
    scale: float = 30.0

    def basis(self) -> np.ndarray:
        """Rows: right, up, forward (camera x, y, z) in world coordinates."""
        fwd = np.asarray(self.target, float) - np.asarray(self.eye, float)
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, self.up)
        right /= np.linalg.norm(right)
        return np.array([right, np.cross(right, fwd), fwd])

    def to_camera(self, p: np.ndarray) -> np.ndarray:
        return (np.asarray(p, float) - np.asarray(self.eye, float)) @ self.basis().T

    def focal(self, height: int) -> float:
        """Pixels per d at unit depth for the perspective camera."""
        return 0.5 * height / np.tan(np.radians(self.fov) / 2.0)


def view_setup(view: str, box, y_lo: float, y_hi: float, h: float, width: int, height: int):
    """(camera, image offsets (m, 3), mask function of positions) for a named view."""
    lx, _, lz = box
    yc = 0.5 * (y_lo + y_hi)
    if view not in VIEWS:
        raise ValueError(f"view {view!r} is not one of {VIEWS}")
    if view in ("side", "slab"):
        scale = min(0.95 * width / lx, 0.95 * height / (y_hi - y_lo))
        cam = Camera(np.array([lx / 2, yc, lz + 100.0]), np.array([lx / 2, yc, lz / 2]),
                     np.array([0.0, 1.0, 0.0]), scale=scale)
        offsets = np.array([[k * lx, 0.0, 0.0] for k in (-1, 0, 1)])
        if view == "slab":
            return cam, offsets, lambda x: np.abs(x[:, 2] - lz / 2) < SLAB_HALF
        return cam, offsets, None
    if view == "oblique":
        c = np.array([lx / 2, yc, lz / 2])
        eye = c + np.array([-0.55 * lx, 0.45 * (y_hi - y_lo), 1.9 * max(lx, lz)])
        return Camera(eye, c, np.array([0.0, 1.0, 0.0]), perspective=True, fov=38.0), \
            np.zeros((1, 3)), None
    scale = min(0.95 * width / lx, 0.95 * height / lz)
    offsets = np.array([[i * lx, 0.0, k * lz] for i in (-1, 0, 1) for k in (-1, 0, 1)])
    if view == "wall_bottom":
        cam = Camera(np.array([lx / 2, h / 2, lz / 2]), np.array([lx / 2, -10.0, lz / 2]),
                     np.array([0.0, 0.0, -1.0]), scale=scale)
        return cam, offsets, lambda x: x[:, 1] < WALL_LAYER
    cam = Camera(np.array([lx / 2, h / 2, lz / 2]), np.array([lx / 2, h + 10.0, lz / 2]),
                 np.array([0.0, 0.0, 1.0]), scale=scale)
    return cam, offsets, lambda x: x[:, 1] > h - WALL_LAYER


def sphere_colors(x: np.ndarray, v: np.ndarray, n_flow: int, h: float, coloring: str,
                  wall_speed: float = 1.0, trap_depth: float = 0.0):
    """(n, 3) RGB in [0, 1] per sphere, and (label, lo, hi, colormap name) for the colour bar
    (None for ``status``)."""
    import matplotlib

    if coloring not in COLORINGS:
        raise ValueError(f"coloring {coloring!r} is not one of {COLORINGS}")
    rgb = np.tile(np.array(WALL_GREY), (len(x), 1))
    xf, vf = x[:n_flow], v[:n_flow]
    bar = None
    if coloring == "status":
        from taichi_shear.measure import trapped_mask

        trapped = trapped_mask(xf[:, 1], h, trap_depth) > 0
        rgb[:n_flow] = np.where(trapped[:, None], TRAPPED, FREE)
        return rgb, bar
    if coloring == "vx":
        val, lo, hi, cmap, label = vf[:, 0], 0.0, max(wall_speed, 1e-12), "viridis", "v_x / V"
    elif coloring == "height":
        val, lo, hi, cmap, label = xf[:, 1], 0.0, h, "cividis", "y / d"
    else:
        from taichi_shear.measure import local_mean_velocity

        val = np.linalg.norm(vf - local_mean_velocity(xf, vf, h), axis=1)
        lo, hi, cmap, label = 0.0, max(float(np.percentile(val, 99)) if len(val) else 1.0,
                                       1e-12), "magma", "|v - u| / V"
    rgb[:n_flow] = matplotlib.colormaps[cmap](np.clip((val - lo) / (hi - lo), 0, 1))[:, :3]
    return rgb, (label, lo, hi, cmap)


def add_colorbar(img: np.ndarray, bar) -> np.ndarray:
    """Append a COLORBAR_PX wide strip to the right of the image: the vertical colour bar with
    its label and range, or white where the colouring has none (bar None), so that every frame
    of a movie has one size."""
    h = img.shape[0]
    strip = np.full((h, COLORBAR_PX, 3), 255, np.uint8)
    if bar is None:
        return np.concatenate([img, strip], axis=1)
    import matplotlib
    from PIL import Image, ImageDraw

    label, lo, hi, cmap = bar
    top, bottom = int(0.1 * h), int(0.9 * h)
    ramp = matplotlib.colormaps[cmap](np.linspace(1, 0, bottom - top))[:, :3]
    strip[top:bottom, 8:26] = (ramp[:, None, :] * 255).astype(np.uint8)
    pil = Image.fromarray(strip)
    d = ImageDraw.Draw(pil)
    d.text((30, top - 5), f"{hi:.3g}", fill=(0, 0, 0))
    d.text((30, bottom - 10), f"{lo:.3g}", fill=(0, 0, 0))
    d.text((4, max(0, top - 22)), label, fill=(0, 0, 0))
    return np.concatenate([img, np.asarray(pil)], axis=1)


MIN_SCENE_PX = 16
"""Fewest pixels across the scene itself, beside the colour bar's strip."""


class Renderer:
    """Frames of one scene of ``width`` x ``height`` pixels, the colour bar's COLORBAR_PX wide
    strip included (one Taichi image field, reused frame to frame)."""

    def __init__(self, scene, width: int = 1280, height: int = 720):
        from .raster import Raster

        if int(width) < COLORBAR_PX + MIN_SCENE_PX or int(height) < MIN_SCENE_PX:
            raise ValueError(f"a frame of {width}x{height} pixels is too small: allowed width "
                             f">= {COLORBAR_PX + MIN_SCENE_PX}, height >= {MIN_SCENE_PX}")
        self.scene, self.frame_width, self.height = scene, int(width), int(height)
        self.width = self.frame_width - COLORBAR_PX  # the scene's part of the frame
        self.h = scene.gap
        self.raster = Raster(self.width, self.height, 9 * len(scene.x))

    def frame(self, x: np.ndarray, v: np.ndarray, view: str = "side",
              coloring: str = "vx") -> np.ndarray:
        """(height, width, 3) uint8 image of all spheres at positions x, velocities v, with the
        colour bar at its right."""
        sc = self.scene
        cam, offsets, mask = view_setup(view, sc.box, sc.y_lo, sc.y_hi, self.h, self.width,
                                        self.height)
        rgb, bar = sphere_colors(x, v, sc.n_flow, self.h, coloring, sc.wall_speed)
        keep = np.ones(len(x), bool) if mask is None else mask(x)
        pts = (x[keep][None, :, :] + offsets[:, None, :]).reshape(-1, 3)
        cols = np.tile(rgb[keep], (len(offsets), 1))
        cam_pts = cam.to_camera(pts)
        focal = cam.focal(self.height) if cam.perspective else 0.0
        k = focal / np.maximum(cam_pts[:, 2], 1e-9) if cam.perspective else cam.scale
        sx = 0.5 * self.width + cam_pts[:, 0] * k
        sy = 0.5 * self.height - cam_pts[:, 1] * k
        rp = 0.5 * k
        on = (sx + rp >= 0) & (sx - rp < self.width) & (sy + rp >= 0) & (sy - rp < self.height)
        if cam.perspective:
            on &= cam_pts[:, 2] > 1e-3
        img = self.raster.draw(cam_pts[on], cols[on], np.full(on.sum(), 0.5), cam.perspective,
                               focal, cam.scale)
        return add_colorbar(img, bar)
