"""Files: every write is atomic (a temporary file in the same folder, then ``os.replace``), so a
killed run never leaves a half-written file behind.

* ``*.npz`` state: positions ``x`` (n_all, 3), velocities ``v``, accelerations ``acc`` (n_flow, 3),
  ``n_flow``, ``wall_id``, ``step``, ``time``, ``box``, ``y_lo``, and ``meta`` (a JSON string).
* ``*.xyz``: extended XYZ (OVITO and ASE open it): species F (flowing), B (bottom wall),
  T (top wall); columns pos (d), velo (V), radius (d).
* ``*.vtk``: legacy VTK polydata (ParaView, VisIt): the same points, velocity, radius, kind.
* ``summary.json``: parameters, derived contact values, geometry, timings, version, machine.
* ``profile.csv`` / ``profile.npz``: the time-averaged slice profile (header lines start with #).
"""

from __future__ import annotations

import functools
import json
import os
import platform
import tempfile
import time

import numpy as np

from ekt.files import (  # noqa: F401  (the one atomic writer; re-exported for our callers)
    TMP_PREFIX,
    atomic_open,
    guard_folder,
    json_text,
    unguard_folder,
    write_json,
    write_table,
)


class StateFileError(ValueError):
    """A state file (checkpoint, final state) is missing, truncated, foreign or inconsistent."""


def remove_stale_temporaries(folder: str) -> list[str]:
    """Delete the temporary files a killed writer left in ``folder`` (and snapshots/); returns
    their names.  Call it only where no other process is writing (a run's own folder)."""
    gone = []
    for sub in (folder, os.path.join(folder, "snapshots")):
        if not os.path.isdir(sub):
            continue
        for name in os.listdir(sub):
            if name.startswith(TMP_PREFIX):
                os.unlink(os.path.join(sub, name))
                gone.append(name)
    return gone


class OutputFolderError(ValueError):
    """An output folder is a file, lies under a file, or cannot be written."""


def check_writable_folder(path: str, what: str) -> None:
    """Create ``path`` if needed and check a file can be written there, before any work;
    raise :class:`OutputFolderError` naming ``what`` (the parameter) otherwise."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise OutputFolderError(f"{what} = {path!r} is a file, not a folder")
    try:
        os.makedirs(path, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=TMP_PREFIX, suffix="probe")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputFolderError(f"{what} = {path!r} cannot be written: "
                                f"{exc.strerror or exc}") from exc


def write_state(path: str, state: dict, meta: dict) -> None:
    """Save a state dict (see module doc) with a JSON ``meta`` string."""
    with atomic_open(path, "wb") as fh:
        np.savez(fh, meta=json_text(meta), **state)


def write_profile(path_base: str, columns: dict[str, np.ndarray], header: dict) -> None:
    """Write ``path_base``.csv (with a ``# {json}`` header line) and ``path_base``.npz."""
    write_table(path_base, columns, header)


def write_history(path_base: str, hist: dict, header: dict) -> None:
    """The profile history: ``path_base``.npz with its arrays as they are ((rows,) scalars,
    (rows, slices) fields, ``y`` the slice centres) and ``path_base``.csv with one row per
    window: the scalars, then each field slice by slice as ``<field>_<slice>`` columns."""
    rows = len(hist["step"])
    columns = {}
    for k, val in hist.items():
        val = np.asarray(val)
        if k == "y":
            continue
        if val.ndim == 1:
            columns[k] = val
        else:
            for j in range(val.shape[1]):
                columns[f"{k}_{j}"] = val[:, j]
    header = dict(header, slice_centres=np.asarray(hist["y"]).tolist(), rows=rows)
    write_table(path_base, columns, header)
    with atomic_open(path_base + ".npz", "wb") as fh:
        np.savez(fh, header=json_text(header), **hist)


def read_state(path: str, meta_only: bool = False) -> tuple[dict, dict]:
    """Inverse of :func:`write_state`: (state arrays, meta dict); with ``meta_only`` the arrays
    are not read ({}).  A missing, truncated or foreign file raises :class:`StateFileError`."""
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as z:
            if not hasattr(z, "files"):
                raise StateFileError(f"{path}: not a taichi-shear state file (.npz)")
            state = {} if meta_only else {k: z[k] for k in z.files if k != "meta"}
            meta = json.loads(str(z["meta"])) if "meta" in z.files else {}
    except StateFileError:
        raise
    except FileNotFoundError as exc:
        raise StateFileError(f"{path}: no such file") from exc
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise StateFileError(f"{path}: not a readable taichi-shear state file (truncated or "
                             f"foreign: {type(exc).__name__}: {exc})") from exc
    if not isinstance(meta, dict):
        raise StateFileError(f"{path}: its meta entry is not a JSON object")
    return state, meta


def write_xyz(path: str, x: np.ndarray, v: np.ndarray, n_flow: int, wall_id: np.ndarray,
              box, y_lo: float, step: int, time: float) -> None:
    """One extended-XYZ frame of all spheres."""
    species = np.array(["F"] * n_flow + ["B" if w == 0 else "T" for w in wall_id])
    lx, ly, lz = box
    header = (f'Lattice="{lx:.10g} 0 0 0 {ly:.10g} 0 0 0 {lz:.10g}" Origin="0 {y_lo:.10g} 0" '
              f'Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1 pbc="T F T" '
              f"step={step} time={time:.10g}")
    with atomic_open(path) as fh:
        fh.write(f"{len(x)}\n{header}\n")
        for s, p, q in zip(species, x, v):
            fh.write(f"{s} {p[0]:.10g} {p[1]:.10g} {p[2]:.10g} "
                     f"{q[0]:.10g} {q[1]:.10g} {q[2]:.10g} 0.5\n")


def write_vtk(path: str, x: np.ndarray, v: np.ndarray, n_flow: int, wall_id: np.ndarray,
              step: int, time: float) -> None:
    """Legacy VTK polydata (ASCII) of all spheres for ParaView: points with the point data
    ``velocity`` (V), ``radius`` (d) and ``kind`` (0 flowing, 1 bottom wall, 2 top wall)."""
    kind = np.concatenate([np.zeros(n_flow, int), np.asarray(wall_id, int) + 1])
    n = len(x)
    with atomic_open(path) as fh:
        fh.write(f"# vtk DataFile Version 3.0\ntaichi-shear step {step} time {time:.10g}\n"
                 f"ASCII\nDATASET POLYDATA\nPOINTS {n} double\n")
        np.savetxt(fh, x, fmt="%.10g")
        fh.write(f"VERTICES {n} {2 * n}\n")
        np.savetxt(fh, np.column_stack([np.ones(n, int), np.arange(n)]), fmt="%d")
        fh.write(f"POINT_DATA {n}\nVECTORS velocity double\n")
        np.savetxt(fh, v, fmt="%.10g")
        fh.write("SCALARS radius double 1\nLOOKUP_TABLE default\n")
        np.savetxt(fh, np.full(n, 0.5), fmt="%g")
        fh.write("SCALARS kind int 1\nLOOKUP_TABLE default\n")
        np.savetxt(fh, kind, fmt="%d")


def read_xyz(path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """(species, positions, velocities, comment line) of the first frame of an extended-XYZ
    file; :class:`StateFileError` for a file that is absent, truncated, not numbers or holds
    NaN."""
    try:
        with open(path) as fh:
            n = int(fh.readline())
            comment = fh.readline().strip()
            rows = [fh.readline().split() for _ in range(n)]
        species = np.array([r[0] for r in rows])
        vals = np.array([[float(t) for t in r[1:7]] for r in rows]).reshape(n, 6)
    except FileNotFoundError as exc:
        raise StateFileError(f"{path}: no such file") from exc
    except (OSError, ValueError, IndexError, UnicodeDecodeError) as exc:
        raise StateFileError(f"{path}: not a readable extended-XYZ frame (truncated or "
                             f"foreign: {type(exc).__name__}: {exc})") from exc
    if n < 0 or not np.all(np.isfinite(vals)):
        raise StateFileError(f"{path}: holds NaN or infinite positions or velocities")
    return species, vals[:, :3], vals[:, 3:], comment


ARITHMETIC_FLAGS = ("sse2", "sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq", "avx512vl")
"""The /proc/cpuinfo flags that decide which code paths a CPU takes (FMA, AVX2, AVX-512)."""


def machine_info() -> dict:
    """What ran it: host, processor, cores, Python, and what decides whether two runs may be
    compared bit for bit (docs/physics.md, "Bit for bit across machines"): the CPU's vendor,
    model and arithmetic instruction sets, NumPy's SIMD level on this CPU, the C library.
    Read once per process (every checkpoint's meta holds it): a copy each call."""
    return dict(_machine_info())


@functools.lru_cache(maxsize=1)
def _machine_info() -> dict:
    import numpy as np

    cpu = _cpu_fields()
    try:
        from numpy.lib.introspect import opt_func_info

        numpy_simd = opt_func_info(func_name="^power$", signature="float64")["power"]["ddd"][
            "current"]
    except (ImportError, KeyError, TypeError):
        numpy_simd = "unknown"
    return {
        "node": platform.node(),
        "processor": cpu.get("model name", platform.processor() or "unknown"),
        "vendor": cpu.get("vendor_id", "unknown"),
        "instruction_sets": tuple(f for f in ARITHMETIC_FLAGS if f in cpu.get("flags", "").split()),
        "numpy": np.__version__,
        "numpy_power_path": numpy_simd,
        "libc": " ".join(platform.libc_ver()).strip() or "unknown",
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "system": platform.platform(),
    }


def _cpu_fields() -> dict:
    """The first processor's fields of /proc/cpuinfo (empty where there is none)."""
    fields: dict = {}
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if not line.strip():
                    break
                key, _, value = line.partition(":")
                fields[key.strip()] = value.strip()
    except OSError:
        pass
    return fields


class FolderLocked(OutputFolderError):
    """Another process holds the lock of a run or sweep folder."""


class FolderLost(OSError):
    """A locked folder was removed, or its lock file replaced, while its run went on: the run
    stops without writing there (a write failure: exit 4)."""


class FolderLock:
    """An exclusive lock on ``path`` (fcntl.flock, held while this object lives or until
    :meth:`release`).  The kernel drops it when its process dies, even by SIGKILL, so a lock
    is never stale; the file records its holder (pid, host, start time), and :attr:`previous`
    is the record a killed holder left (None after a clean release)."""

    def __init__(self, path: str, what: str):
        import fcntl

        self.path, self.fd, self.what = os.path.abspath(path), None, what
        self.folder = os.path.dirname(self.path)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)  # the kernel applies the umask
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            os.close(fd)
            raise FolderLocked(f"{what} {os.path.dirname(path) or '.'!r} is in use by another "
                               f"process ({holder}); wait for it to end or use another folder") \
                from None
        self.previous = _read_holder(fd)
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "host": platform.node(),
                                 "started": time.strftime("%Y-%m-%d %H:%M:%S")}).encode())
        self.fd = fd
        self._guard = guard_folder(self.folder, self.check)

    def check(self) -> None:
        """Raise :class:`FolderLost` unless the lock file is still the one this lock holds
        (same device and inode): a folder removed (``rm -rf``) or taken by another run fails."""
        try:
            now = os.stat(self.path)
        except FileNotFoundError:
            raise FolderLost(f"{self.what} {self.folder!r} was removed while the run went on "
                             f"(its lock {os.path.basename(self.path)} is gone); nothing more "
                             f"is written there") from None
        held = os.fstat(self.fd)
        if (now.st_dev, now.st_ino) != (held.st_dev, held.st_ino):
            raise FolderLost(f"{self.what} {self.folder!r} was removed and made again while the "
                             f"run went on (its lock {os.path.basename(self.path)} is another "
                             f"file: {_read_holder_path(self.path)}); nothing more is written "
                             f"there")

    def release(self) -> None:
        """Drop the lock; the record is emptied first, so a record found by the next holder
        (:attr:`previous`) means its last holder died without releasing (killed)."""
        if self.fd is not None:
            unguard_folder(self._guard)
            os.ftruncate(self.fd, 0)
            os.close(self.fd)  # closing the descriptor drops the lock
            self.fd = None

    def __del__(self):
        self.release()


def _read_holder_path(path: str) -> str:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return "holder unknown"
    try:
        return _read_holder(fd) or "no holder"
    finally:
        os.close(fd)


def _read_holder(fd: int) -> str | None:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        text = os.read(fd, 4096).decode()
        if not text:
            return None
        info = json.loads(text)
        return f"pid {info['pid']} on {info['host']}, since {info['started']}"
    except (ValueError, KeyError, OSError):
        return "holder unknown"
