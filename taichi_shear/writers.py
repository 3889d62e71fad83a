"""Writers: observers attached to a run with a trigger (every n steps) that turn its state into
files.  They only read the simulation; every file is written atomically (ekt.files).

* :class:`SnapshotWriter`: ``snapshots/frame_<step>.xyz`` (extended XYZ: OVITO, ASE) and
  ``.vtk`` (ParaView) every ``run.snapshot_every`` steps;
* :class:`CheckpointWriter`: ``checkpoint.npz`` every ``run.checkpoint_every`` steps (the job
  says what goes in it: the state, the wall sums and its measurements' state);
* :class:`taichi_shear.status.LiveStatus` (live.json) and :class:`render.movie.LiveViewer`
  (latest.png and an MP4) are writers of the same kind.
"""

from __future__ import annotations

import os

from . import io


class SnapshotWriter:
    """Extended-XYZ and VTK frames of every sphere in ``<out>/snapshots``."""

    def __init__(self, sim, out: str, every: int):
        self.out = out
        sim.attach(every, self)

    def __call__(self, sim) -> None:
        snap, sc = sim.snapshot(), sim.scene
        base = os.path.join(self.out, "snapshots", f"frame_{snap.step:010d}")
        io.write_xyz(base + ".xyz", snap.x, snap.v, sc.n_flow, sc.wall_id, sc.box, sc.y_lo,
                     snap.step, snap.time)
        io.write_vtk(base + ".vtk", snap.x, snap.v, sc.n_flow, sc.wall_id, snap.step,
                     snap.time)


class CheckpointWriter:
    """``checkpoint.npz`` of a job (``write``: the job's checkpoint function) on a trigger."""

    def __init__(self, sim, write, every: int):
        self.write = write
        sim.attach(every, self)

    def __call__(self, sim) -> None:
        self.write()
