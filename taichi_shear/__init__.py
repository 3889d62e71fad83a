"""taichi-shear: soft-sphere DEM of plane shear flows of frictionless inelastic spheres in Taichi.

Importing the package neither initialises Taichi nor allocates fields; :class:`Simulation` (or
:func:`taichi_shear.backend.init`) does, once, with the user's backend.
"""

__version__ = "0.1.0"

from .params import ParameterError, Params, load_toml  # noqa: E402,F401


def __getattr__(name):
    # the driver imports Taichi kernels; load it on first use only
    if name in ("Simulation", "SimulationError"):
        from . import simulation

        return getattr(simulation, name)
    raise AttributeError(name)
