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


_GUARDS: dict = {}
"""A token -> (folder, check): ``check()`` is called before every write into the folder (an
absolute path) or below it; a run's folder lock (taichi_shear.io.FolderLock) raises there if
the folder was removed or taken."""


def guard_folder(folder: str, check) -> object:
    """Call ``check()`` before each :func:`atomic_open` in ``folder`` or below, until
    :func:`unguard_folder` with the token returned; it raises to refuse the write."""
    token = object()
    _GUARDS[token] = (os.path.abspath(folder), check)
    return token


def unguard_folder(token) -> None:
    _GUARDS.pop(token, None)


def _check_guards(folder: str) -> None:
    for root, check in list(_GUARDS.values()):
        if folder == root or folder.startswith(root + os.sep):
            check()


@contextmanager
def atomic_open(path: str, mode: str = "w", newline: str | None = None):
    """Open a temporary file beside ``path``; on success it replaces ``path`` in one step.
    The file gets the permissions the umask gives a new file (mkstemp alone gives 0600).
    A guarded folder (:func:`guard_folder`) is checked first: a run never re-creates a folder
    that was removed under it, nor writes into one another run has taken."""
    folder = os.path.dirname(os.path.abspath(path))
    _check_guards(folder)
    os.makedirs(folder, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=TMP_PREFIX, suffix=os.path.basename(path))
    except FileNotFoundError:
        _check_guards(folder)
        raise
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, mode, **({} if "b" in mode else {"newline": newline})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, FileNotFoundError):
            _check_guards(folder)  # the folder went away during the write: say so if guarded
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
    """``data`` as strict JSON (RFC 8259: a NaN or infinity is written as null), atomically."""
    with atomic_open(path) as fh:
        fh.write(json_text(data, indent=2))
        fh.write("\n")


def json_text(data, indent: int | None = None) -> str:
    """``data`` as strict JSON text, which every parser reads (JavaScript's JSON.parse, jq):
    NumPy numbers and arrays become numbers and lists, a NaN or infinity becomes null (a value
    not measured), any other object its str."""
    return json.dumps(strict(data), indent=indent, allow_nan=False)


def strict(obj):
    """``obj`` with every value made JSON's own: see :func:`json_text`."""
    if isinstance(obj, dict):
        return {str(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def write_table(path_base: str, columns: dict[str, np.ndarray], header: dict) -> None:
    """Write ``path_base``.csv (one ``# {json}`` header line, the column names, then rows) and
    ``path_base``.npz (the columns and ``header``, a JSON string), both atomically."""
    names = list(columns)
    table = np.column_stack([np.asarray(columns[k], dtype=float) for k in names])
    with atomic_open(path_base + ".csv") as fh:
        fh.write("# " + json_text(header) + "\n")
        fh.write(",".join(names) + "\n")
        for row in table:
            fh.write(",".join(f"{val:.10g}" for val in row) + "\n")
    with atomic_open(path_base + ".npz", "wb") as fh:
        np.savez(fh, header=json_text(header), **columns)


def save_figure(fig, path: str, dpi: int = 110) -> None:
    """Save a matplotlib figure as PNG atomically and close it."""
    import matplotlib.pyplot as plt

    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    plt.close(fig)
