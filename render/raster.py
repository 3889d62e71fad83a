"""A sphere renderer written in Taichi: it draws into an image field on the simulation's backend.

Each sphere is splatted as the disk it projects to, with the depth test done by one atomic
minimum per covered pixel on a 64-bit key (the f32 surface depth in the high bits, the sphere
index in the low bits: non-negative floats order like their bit patterns), then every pixel is
shaded from the sphere that won it.  The spheres are drawn front to back (by centre depth),
and a pixel already nearer than a sphere's front (its centre depth minus its radius, below any
depth it can write) is skipped; the result does not depend on the order they are given in
(exact depth ties go to the nearer centre, then the lower index), on any backend.  Shading is Lambert's law with an
ambient term, from the analytic sphere normal.  Orthographic and perspective cameras; camera
space has x to the right, y up and z (depth) away from the eye.  Units: positions and radii
in d, image sizes in pixels.
"""

import numpy as np
import taichi as ti

from taichi_shear.oriented import data_oriented

BACKGROUND = (1.0, 1.0, 1.0)
AMBIENT = 0.35
"""Fraction of a sphere's colour shown where the light does not reach."""
NEAR = 1e-3
"""Spheres whose centre is closer to a perspective eye than this (d) are not drawn."""
EMPTY = 2**63 - 1
"""Key of a pixel no sphere covers."""


@data_oriented
class Raster:
    """Image and depth fields of width x height pixels for up to ``capacity`` spheres."""

    def __init__(self, width: int, height: int, capacity: int, serial: "bool | None" = None,
                 skip_hidden: bool = True):
        """skip_hidden=False computes every covered pixel's depth (the tests' reference for
        the skip, which must not change the image)."""
        self.width, self.height, self.capacity = int(width), int(height), int(capacity)
        self.skip_hidden = bool(skip_hidden)
        # on a CPU one serialized pass with a plain compare beats atomics (a CAS loop per
        # pixel on x86) and a parallel loop's launch; on a GPU the parallel atomic version runs
        if serial is None:
            serial = ti.lang.impl.current_cfg().arch in (ti.x64, ti.arm64)
        self.serial = bool(serial)
        # the image as it is returned: rows top to bottom, 8-bit channels (no conversion pass
        # in NumPy)
        self.rgb = ti.field(ti.u8, (self.height, self.width, 3))
        self.key = ti.field(ti.i64, (self.width, self.height))  # depth bits << 32 | sphere
        self.center = ti.Vector.field(3, ti.f32, self.capacity)  # camera space
        self.color = ti.Vector.field(3, ti.f32, self.capacity)
        self.radius = ti.field(ti.f32, self.capacity)
        self.light = ti.Vector.field(3, ti.f32, ())

    @ti.func
    def screen(self, c, perspective, focal, scale):
        """Pixel centre (sx, sy) of camera-space point c and pixels per d at its depth."""
        k = scale
        if perspective:
            k = focal / c[2]
        return 0.5 * self.width + c[0] * k, 0.5 * self.height - c[1] * k, k

    @ti.func
    def covered(self, s, perspective, focal, scale):
        """(visible, x0, x1, y0, y1, sx, sy, k) of sphere s's projected disk on the image."""
        c = self.center[s]
        visible = not (perspective and c[2] <= NEAR)
        sx, sy, k = self.screen(c, perspective, focal, scale)
        rp = self.radius[s] * k
        x0 = ti.max(0, ti.cast(ti.floor(sx - rp), ti.i32))
        x1 = ti.min(self.width - 1, ti.cast(ti.floor(sx + rp), ti.i32))
        y0 = ti.max(0, ti.cast(ti.floor(sy - rp), ti.i32))
        y1 = ti.min(self.height - 1, ti.cast(ti.floor(sy + rp), ti.i32))
        return visible, x0, x1, y0, y1, sx, sy, k

    @ti.func
    def surface(self, s, px, py, sx, sy, k):
        """(hit, depth, normal) of sphere s under pixel (px, py)."""
        r = self.radius[s]
        dx = (px + 0.5 - sx) / k
        dy = (sy - (py + 0.5)) / k
        d2 = dx * dx + dy * dy
        hit = d2 < r * r
        dz = ti.sqrt(ti.max(r * r - d2, 0.0))
        # the depth in f32, as stored: the shading pass compares it with the stored minimum
        depth = ti.cast(self.center[s][2] - dz, ti.f32)
        return hit, depth, ti.Vector([dx, dy, -dz], dt=ti.f32) / r

    @ti.kernel
    def clear(self):
        for px, py in self.key:
            self.key[px, py] = ti.i64(EMPTY)

    @ti.kernel
    def depth_pass(self, n: ti.i32, perspective: ti.i32, focal: ti.f32, scale: ti.f32):
        ti.loop_config(serialize=self.serial)
        for s in range(n):
            visible, x0, x1, y0, y1, sx, sy, k = self.covered(s, perspective != 0, focal, scale)
            if visible:
                r = self.radius[s]
                # the sphere's nearest depth: a pixel already nearer than that is not its
                front = ti.max(ti.cast(self.center[s][2] - r, ti.f32), ti.f32(0.0))
                front_bits = ti.cast(ti.bit_cast(front, ti.i32), ti.i64)
                for py in range(y0, y1 + 1):
                    # the disk's chord on this row: only the pixels it covers are visited
                    dy = (sy - (py + 0.5)) / k
                    half2 = r * r - dy * dy
                    if half2 > 0.0:
                        half = ti.sqrt(half2) * k
                        a = ti.max(x0, ti.cast(ti.ceil(sx - half - 0.5), ti.i32))
                        b = ti.min(x1, ti.cast(ti.floor(sx + half - 0.5), ti.i32))
                        for px in range(a, b + 1):
                            self.splat(s, px, py, sx, sy, k, front_bits)

    @ti.func
    def splat(self, s, px, py, sx, sy, k, front_bits):
        """Depth-test sphere s at pixel (px, py), unless the pixel already holds a surface
        nearer than the sphere's front (exact: keys only decrease, so a stale read can only
        fail to skip; the spheres come front to back, so most hidden pixels are skipped)."""
        if ti.static(self.skip_hidden):
            if (self.key[px, py] >> 32) >= front_bits:
                self.splat_surface(s, px, py, sx, sy, k)
        else:
            self.splat_surface(s, px, py, sx, sy, k)

    @ti.func
    def splat_surface(self, s, px, py, sx, sy, k):
        hit, z, _nrm = self.surface(s, px, py, sx, sy, k)
        if hit:
            zf = ti.max(z, ti.f32(0.0))  # f32 (default_fp may be f64)
            bits = ti.cast(ti.bit_cast(zf, ti.i32), ti.i64)
            key = (bits << 32) | ti.cast(s, ti.i64)
            if ti.static(self.serial):
                if key < self.key[px, py]:
                    self.key[px, py] = key
            else:
                ti.atomic_min(self.key[px, py], key)

    @ti.kernel
    def color_pass(self, perspective: ti.i32, focal: ti.f32, scale: ti.f32, r: ti.f32,
                   g: ti.f32, b: ti.f32):
        for px, py in self.key:
            key = self.key[px, py]
            c = ti.Vector([r, g, b])
            if key != ti.i64(EMPTY):
                s = ti.cast(key & ti.i64(0xFFFFFFFF), ti.i32)
                sx, sy, k = self.screen(self.center[s], perspective != 0, focal, scale)
                _hit, _z, nrm = self.surface(s, px, py, sx, sy, k)
                lam = ti.max(0.0, -nrm.dot(self.light[None]))
                c = self.color[s] * ti.cast(AMBIENT + (1.0 - AMBIENT) * lam, ti.f32)
            for ch in ti.static(range(3)):
                level = ti.min(ti.max(c[ch], 0.0), 1.0) * 255.0 + 0.5
                self.rgb[py, px, ch] = ti.cast(level, ti.u8)

    def draw(self, centers_cam: np.ndarray, colors: np.ndarray, radii: np.ndarray,
             perspective: bool, focal: float, scale: float,
             light=(0.3, -0.5, 1.0), background=BACKGROUND) -> np.ndarray:
        """Render spheres given in camera space; returns an (height, width, 3) uint8 image.

        perspective: focal = pixels per d at unit depth; orthographic: scale = pixels per d.
        light: direction the light travels, in camera space (toward +z: away from the eye).
        """
        n = len(centers_cam)
        if n > self.capacity:
            raise ValueError(f"{n} spheres exceed the renderer's capacity {self.capacity}")
        self.clear()
        if n:
            # front to back, so that hidden pixels are mostly rejected before their depth is
            # computed (the image does not depend on the order but for exact depth ties)
            order = np.argsort(np.asarray(centers_cam)[:, 2], kind="stable")
            centers_cam, colors = np.asarray(centers_cam)[order], np.asarray(colors)[order]
            radii = np.broadcast_to(np.asarray(radii, float), (n,))[order]
            pad = np.zeros((self.capacity, 3), np.float32)
            pad[:n] = centers_cam
            self.center.from_numpy(pad)
            pad[:n] = colors
            self.color.from_numpy(pad)
            rad = np.zeros(self.capacity, np.float32)
            rad[:n] = radii
            self.radius.from_numpy(rad)
            lv = np.asarray(light, float)
            self.light[None] = (lv / np.linalg.norm(lv)).tolist()
            self.depth_pass(n, int(perspective), float(focal), float(scale))
        self.color_pass(int(perspective), float(focal), float(scale),
                        *[float(c) for c in background])
        return self.rgb.to_numpy()
