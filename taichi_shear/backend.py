"""The one place that calls ``ti.init``.

Nothing in the package initialises Taichi or allocates fields at import time; the driver calls
:func:`init` once per process with the user's choice of backend, precision and thread count.
"""


import contextlib
import sys

import taichi as ti

from . import jit, reuse
from .units import ARCHES
from .units import PRECISIONS as PRECISION_NAMES

PRECISIONS = dict(zip(PRECISION_NAMES, (ti.f64, ti.f32)))

_current: "dict | None" = None


def init(arch: str = "cpu", precision: str = "f64", threads: int = 1,
         offline_cache: bool = True, debug: bool = False) -> dict:
    """Initialise Taichi once; later calls with the same settings are no-ops, different settings
    re-initialise (which drops every existing field).  Returns the settings in force.

    arch: "cpu", "gpu" (CUDA, else Vulkan, else Taichi's fallback), "cuda" or "vulkan";
    threads: CPU worker threads (the serial stepping mode uses one whatever this says);
    fast_math is off: it made the pair loop about 2x slower on the CPU (vectorised gathers).
    """
    global _current
    if arch not in ARCHES:
        raise ValueError(f"run.arch = {arch!r} is not one of {ARCHES}")
    if precision not in PRECISIONS:
        raise ValueError(f"run.precision = {precision!r} is not one of {tuple(PRECISIONS)}")
    want = {"arch": arch, "precision": precision, "threads": int(threads),
            "offline_cache": bool(offline_cache), "debug": bool(debug)}
    if _current is not None and all(_current[k] == v for k, v in want.items()):
        return _current
    jit.share_source_positions()  # a seventh of each new engine's set-up (jit.py)
    jit.install_clock()  # what compiling costs, apart from the stepping (jit.CompileClock)
    reuse.forget()  # ti.init drops every field: no kept engine survives it
    ti_arch = _pick_gpu() if arch == "gpu" else {"cpu": ti.cpu, "cuda": ti.cuda,
                                                  "vulkan": ti.vulkan}[arch]
    with contextlib.redirect_stdout(sys.stderr):  # its "Starting on arch" line
        _ti_init(ti_arch, precision, threads, offline_cache, debug)
    _current = dict(want)
    _current["backend"] = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    return _current


def _ti_init(ti_arch, precision: str, threads: int, offline_cache: bool, debug: bool) -> None:
    ti.init(
        arch=ti_arch,
        default_fp=PRECISIONS[precision],
        cpu_max_num_threads=max(1, int(threads)),
        fast_math=False,
        offline_cache=bool(offline_cache),
        debug=bool(debug),
        log_level=ti.WARN,
    )


def optimise_kernels(on: bool) -> None:
    """Compile the kernels made ready from now on with Taichi's own IR optimisations on or off
    (its ``advanced_optimization``; run.kernels).  Taichi reads the setting when it compiles a
    kernel and keys its offline cache on it, so each build is cached apart; a kernel compiled
    already keeps its build."""
    from taichi.lang import impl

    impl.current_cfg().advanced_optimization = bool(on)


def _pick_gpu():
    """CUDA if its driver library is present, else Vulkan if its loader is, else the CPU with a
    warning.  (Taichi 1.7's own ti.gpu probing crashed on a machine with neither.)"""
    import ctypes.util
    import sys

    if ctypes.util.find_library("cuda"):
        return ti.cuda
    if ctypes.util.find_library("vulkan"):
        return ti.vulkan
    sys.stderr.write("taichi-shear: no CUDA or Vulkan driver found: --arch gpu runs on the CPU\n")
    return ti.cpu


def current() -> "dict | None":
    """Settings of the last :func:`init`, with the backend Taichi actually chose."""
    return _current


def dtype(precision: str):
    return PRECISIONS[precision]
