"""taichi-shear: soft-sphere DEM of plane shear flows of frictionless inelastic spheres in Taichi.

Importing the package neither initialises Taichi nor allocates fields; :class:`Simulation` (or
:func:`taichi_shear.backend.init`) does, once, with the user's backend.

The names a simulation script needs (README, "Scripts"; examples/script_api.py):

* :class:`Params` (with :func:`load_toml`, :class:`ParameterError`): every parameter, validated;
* :class:`Simulation`: one run; ``advance(steps)``, ``attach(every, observer)``, ``snapshot()``;
* :class:`Measurements`: the shear cell's time series and profiles, an observer;
* :class:`LiveViewer`: live frames (latest.png and an MP4), an observer;
* :class:`Job` / :func:`run_job`: a whole run as the command line does it (measurements,
  checkpoints, every output file);
* :class:`RunFolder`: read a run's folder (summary, profile, series, states, scene, snapshots).
"""

__version__ = "0.1.0"

import os as _os  # noqa: E402

# Taichi prints a banner on stdout when imported; a command's stdout holds its own output only
# (taichi-shear params > file).  ENABLE_TAICHI_HEADER_PRINT=1 in the environment brings it back.
# (Redirecting stdout during the import would not do: Taichi would then take the process for a
# notebook and wrap every kernel launch.)
_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

from .params import ParameterError, Params, load_toml  # noqa: E402,F401

_LAZY = {
    # these import Taichi kernels (or the renderer): loaded on first use only
    "Simulation": ("taichi_shear.simulation", "Simulation"),
    "SimulationError": ("taichi_shear.simulation", "SimulationError"),
    "RunInterrupted": ("taichi_shear.simulation", "RunInterrupted"),
    "Measurements": ("taichi_shear.observers", "Measurements"),
    "Job": ("taichi_shear.runner", "Job"),
    "run_job": ("taichi_shear.runner", "run_job"),
    "RunFolder": ("taichi_shear.folder", "RunFolder"),
    "LiveViewer": ("render.movie", "LiveViewer"),
}

__all__ = ["Params", "ParameterError", "load_toml", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        return getattr(importlib.import_module(mod), attr)
    raise AttributeError(f"module 'taichi_shear' has no attribute {name!r}")
