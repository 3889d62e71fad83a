"""Movies and live frames, off-screen (no display is needed anywhere).

* :class:`LiveViewer`: attached to a run, every k steps it renders a frame, appends it to an MP4
  (imageio with its ffmpeg plugin) and rewrites ``latest.png`` atomically, so a run on a remote
  machine can be watched by opening that file.
* :func:`movie_from_snapshots`: renders any view from a run's saved snapshots
  (``snapshots/frame_*.xyz``), for ``taichi-shear movie``.
"""

from __future__ import annotations

import os
import threading

import numpy as np

from .views import Renderer

FPS = 20


def write_png_atomic(path: str, img: np.ndarray) -> None:
    """A PNG written atomically (ekt.files.atomic_open: the viewer never reads half a frame)."""
    import imageio.v3 as iio

    from ekt.files import atomic_open

    with atomic_open(path, "wb") as fh:
        iio.imwrite(fh, img, extension=".png", compress_level=1)  # fast; latest.png is a preview


class MovieWriter:
    """An MP4 of frames of one size (the first frame's; yuv420p needs even sides: padded)."""

    def __init__(self, path: str, fps: int = FPS):
        import imageio.v2 as imageio

        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        self.path, self.frames = path, 0
        self._w = imageio.get_writer(path, fps=fps, codec="libx264", quality=7,
                                     macro_block_size=1, ffmpeg_log_level="error")

    def append(self, img: np.ndarray) -> None:
        h, w = img.shape[:2]
        img = np.pad(img, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
        self._w.append_data(img)
        self.frames += 1

    def close(self) -> None:
        self._w.close()


class LiveViewer:
    """Renders the running simulation every ``every`` steps (an observer: it only reads)."""

    def __init__(self, sim, out: str, every: int, view: str = "side", coloring: str = "vx",
                 width: int = 1280, height: int = 720, fps: int = FPS):
        self.renderer = Renderer(sim.scene, width, height)
        self.view, self.coloring = view, coloring
        self.latest = os.path.join(out, "latest.png")
        self.movie = MovieWriter(os.path.join(out, f"movie_{view}.mp4"), fps)
        self._png: threading.Thread | None = None
        self._png_error: BaseException | None = None
        sim.attach(every, self)

    def __call__(self, sim) -> None:
        snap = sim.snapshot()
        img = self.renderer.frame(snap.x, snap.v, self.view, self.coloring)
        self.movie.append(img)  # ffmpeg encodes in its own process
        self._write_latest(img)

    def _write_latest(self, img: np.ndarray) -> None:
        """latest.png is encoded in a background thread (~40 ms a 1280x720 frame here, while
        the run goes on; PIL's encoder releases the GIL); an error surfaces at the next frame
        or at close()."""
        self._wait_png()
        self._png = threading.Thread(target=self._png_job, args=(img,), daemon=True)
        self._png.start()

    def _png_job(self, img: np.ndarray) -> None:
        try:
            write_png_atomic(self.latest, img)
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            self._png_error = exc

    def _wait_png(self) -> None:
        if self._png is not None:
            self._png.join()
            self._png = None
        if self._png_error is not None:
            exc, self._png_error = self._png_error, None
            raise exc

    def close(self) -> None:
        self._wait_png()
        self.movie.close()


def movie_from_snapshots(run_dir: str, out: str, view: str = "side", coloring: str = "vx",
                         width: int = 1280, height: int = 720, fps: int = FPS) -> int:
    """Render every saved snapshot of ``run_dir`` into the MP4 ``out``; returns the frame count."""
    import tempfile

    from ekt.files import TMP_PREFIX, _umask
    from taichi_shear.folder import RunFolder
    from taichi_shear.io import StateFileError, check_writable_folder, read_xyz

    folder = RunFolder(run_dir)
    files = folder.snapshots()
    if not files:
        raise FileNotFoundError(f"no snapshots in {run_dir}/snapshots (run with "
                                f"--snapshot_every N to save them)")
    scene = folder.scene()
    renderer = Renderer(scene, width, height)
    folder_out = os.path.dirname(os.path.abspath(out))
    check_writable_folder(folder_out, "the movie's folder")
    # written beside its name and renamed when whole: a failure leaves no half movie, and an
    # earlier movie of that name stays until the new one is complete
    fd, tmp = tempfile.mkstemp(dir=folder_out, prefix=TMP_PREFIX, suffix=".mp4")
    os.close(fd)
    try:
        writer = MovieWriter(tmp, fps)
        try:
            for f in files:
                _, x, v, _ = read_xyz(f)
                if x.shape != scene.x.shape:
                    raise StateFileError(f"{f}: {len(x)} spheres, the run's scene has "
                                         f"{len(scene.x)}")
                writer.append(renderer.frame(x, v, view, coloring))
        finally:
            writer.close()
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return writer.frames
