"""Atomic files: the one writer of tables, JSON and pictures for the three packages.

Every file is written to a temporary file in the same folder (prefix :data:`TMP_PREFIX`),
flushed to disk and renamed over its name in one step, so a reader (the viewer, another tool)
never sees half a file and a killed writer leaves the old file whole.  The module lives in
``ekt``, the package the other two may import (``ekt`` imports neither of them);
``taichi_shear.io`` and ``render`` use it from here.
"""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager

import numpy as np

TMP_PREFIX = ".tmp-"
"""Prefix of the temporary files of :func:`atomic_open` (a killed writer may leave one)."""


@contextmanager
def atomic_open(path: str, mode: str = "w", newline: str | None = None):
    """Open a temporary file beside ``path``; on success it replaces ``path`` in one step.
    The file gets the permissions the umask gives a new file (mkstemp alone gives 0600)."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=TMP_PREFIX, suffix=os.path.basename(path))
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, mode, **({} if "b" in mode else {"newline": newline})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _read_umask() -> int:
    mask = os.umask(0)  # the only way to read it is to set it: done once, at import
    os.umask(mask)
    return mask


_UMASK = _read_umask()
"""The process's umask, read once: reading it sets it for a moment, which another thread
creating a file at that moment would see."""


def _umask() -> int:
    return _UMASK


def write_json(path: str, data: dict) -> None:
    with atomic_open(path) as fh:
        json.dump(data, fh, indent=2, sort_keys=False, default=_jsonable)
        fh.write("\n")


def _jsonable(obj):
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def write_table(path_base: str, columns: dict[str, np.ndarray], header: dict) -> None:
    """Write ``path_base``.csv (one ``# {json}`` header line, the column names, then rows) and
    ``path_base``.npz (the columns and ``header``, a JSON string), both atomically."""
    names = list(columns)
    table = np.column_stack([np.asarray(columns[k], dtype=float) for k in names])
    with atomic_open(path_base + ".csv") as fh:
        fh.write("# " + json.dumps(header, default=_jsonable) + "\n")
        fh.write(",".join(names) + "\n")
        for row in table:
            fh.write(",".join(f"{val:.10g}" for val in row) + "\n")
    with atomic_open(path_base + ".npz", "wb") as fh:
        np.savez(fh, header=json.dumps(header, default=_jsonable), **columns)


def save_figure(fig, path: str, dpi: int = 110) -> None:
    """Save a matplotlib figure as PNG atomically and close it."""
    import matplotlib.pyplot as plt

    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    plt.close(fig)
