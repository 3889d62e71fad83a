"""Reading a run's output folder: :class:`RunFolder`, used by ``taichi-shear movie``, ``plot``,
``view`` and scripts, so that no caller parses the files by hand.

Everything here only reads, and every file it reads was written atomically by the run, so a
folder can be read while its run goes on.
"""

from __future__ import annotations

import glob
import json
import os

import numpy as np

from . import io
from .scenes import Scene


def read_json(path: str):
    """The JSON document in ``path``, or None if it is absent or unreadable (files are written
    atomically, so a reader never meets half of one)."""
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


class RunFolder:
    """A run's folder: ``summary`` (dict or None while the run goes on), ``live`` (live.json or
    None), and readers of its tables, states, scene and snapshots."""

    def __init__(self, path: str):
        if not os.path.isdir(path):
            raise FileNotFoundError(f"{path!r} is not a run folder")
        self.path = path
        self.summary = self._json("summary.json")
        self.live = self._json("live.json")

    def file(self, name: str) -> str:
        return os.path.join(self.path, name)

    def _json(self, name: str):
        return read_json(self.file(name))

    @property
    def state(self) -> str:
        """"done", "running", "stopped", "failed" (from live.json) or "unknown"."""
        if self.live and self.live.get("state"):
            return self.live["state"]
        return "done" if self.summary else "unknown"

    @property
    def params(self) -> dict:
        """The run's parameters (sections of dicts), from its summary or checkpoint."""
        if self.summary:
            return self.summary["params"]
        return io.read_state(self.file("checkpoint.npz"), meta_only=True)[1]["params"]

    def table(self, name: str) -> tuple[dict, dict] | None:
        """(columns, header) of ``name``.npz (``profile``, ``timeseries``), or None if absent;
        io.StateFileError if it is unreadable (truncated, foreign, not a table of numbers)."""
        import zipfile

        path = self.file(name + ".npz")
        if not os.path.exists(path):
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                if not hasattr(z, "files"):
                    raise ValueError("not an .npz archive")
                header = json.loads(str(z["header"])) if "header" in z.files else {}
                columns = {k: z[k] for k in z.files if k != "header"}
        except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
            raise io.StateFileError(f"{path}: not a readable table (truncated or foreign: "
                                    f"{type(exc).__name__}: {exc})") from exc
        lengths = {len(v) for k, v in columns.items()  # (the history's y: its slices)
                   if v.ndim and not (name == "history" and k == "y")}
        if not isinstance(header, dict) or len(lengths) > 1 or any(
                v.dtype.kind not in "biuf" for v in columns.values()):
            raise io.StateFileError(f"{path}: not a table of numbers with columns of one "
                                    f"length")
        return columns, header

    def profile(self) -> dict | None:
        t = self.table("profile")
        return t[0] if t else None

    def series(self) -> dict | None:
        """The time series: timeseries.npz, or while the run goes on its last checkpoint's."""
        t = self.table("timeseries")
        return t[0] if t else self._from_checkpoint("m_series_")

    def history(self) -> dict | None:
        """The profile history (observers.Measurements.history_arrays: per-window rows of the
        slice profiles, slips and core volume fraction, ``y`` the slice centres): history.npz,
        or while the run goes on its last checkpoint's; None where the run kept none."""
        t = self.table("history")
        if t:
            return t[0]
        h = self._from_checkpoint("m_history_", skip=("window_sum", "window_count"))
        if not h or len(h.get("step", ())) == 0:
            return None
        run, scene = self.params["run"], self.params["scene"]
        edges = np.linspace(0.0, float(scene["h"]), int(run["slices"]) + 1)
        h["y"] = 0.5 * (edges[1:] + edges[:-1])
        return h

    def _from_checkpoint(self, prefix: str, skip: tuple = ()) -> dict | None:
        path = self.file("checkpoint.npz")
        if not os.path.exists(path):
            return None
        state, _ = io.read_state(path)
        out = {k[len(prefix):]: v for k, v in state.items()
               if k.startswith(prefix) and k[len(prefix):] not in skip}
        return out or None

    def final_state(self) -> tuple[dict, dict]:
        """(arrays, meta) of final_state.npz (io.StateFileError if absent or unreadable)."""
        return io.read_state(self.file("final_state.npz"))

    def scene(self) -> Scene:
        """The run's scene, as it was at its end (Scene.from_meta)."""
        state, meta = self.final_state()
        return Scene.from_meta(meta["scene"], state)

    def snapshots(self) -> list[str]:
        """The extended-XYZ snapshot files, in step order."""
        return sorted(glob.glob(os.path.join(self.path, "snapshots", "frame_*.xyz")))
