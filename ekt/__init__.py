"""Extended Kinetic Theory of plane shear flows of frictionless spheres (Vescovi et al. 2014).

Pure NumPy/SciPy: importing ``ekt`` never imports Taichi, and SciPy (about 1.2 s of imports
here) only when the boundary-value solver is first used: the DEM package reads ``ekt``'s
closures, angles and file writers in every run and needs none of SciPy.

    from ekt import solve, sweep_e, simple_shear, table1, radial_distribution
    r = solve(e=0.7, psi=math.pi/5, nu_mean=0.45, H=18, bc="corrected")
    r.success, r.p, r.s, r.s_over_p, r.u_w, r.y, r.nu, r.u, r.T, r.Q
"""

from .boundary import BC_KINDS, WallCondition, c_psi, h_coefficient
from .closures import (
                       G0_KINDS,
                       NU_FREEZE,
                       NU_RCP,
                       correlation_length,
                       g0_cs,
                       g0_paper,
                       g0_torquato,
                       l_star,
                       radial_distribution,
                       table1,
)
from .simple_shear import simple_shear

__all__ = ["BC_KINDS", "G0_KINDS", "NU_FREEZE", "NU_RCP", "EKTResult", "WallCondition", "c_psi",
           "correlation_length", "g0_cs", "g0_paper", "g0_torquato", "h_coefficient", "l_star",
           "radial_distribution", "simple_shear", "solve", "sweep_e", "table1"]

_SOLVER = ("EKTResult", "solve", "sweep_e")  # ekt.bvp: imported on first use (SciPy)


def __getattr__(name):
    if name in _SOLVER:
        from . import bvp

        return getattr(bvp, name)
    raise AttributeError(f"module 'ekt' has no attribute {name!r}")
