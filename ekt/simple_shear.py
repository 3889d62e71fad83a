"""Homogeneous simple shear in EKT (Vescovi et al. 2014, Eqs. 20-25), with Eq. (21) corrected:
L^3 = (f3/f2) L*^2 from Eqs. (3), (6) and (20), so L = max(1, (f3/f2)^(1/3) L*^(2/3))."""

from __future__ import annotations

import numpy as np

from .closures import l_star, smooth_max1, table1


def simple_shear(nu, e: float, kind: str = "paper", smooth: float = 0.0) -> dict:
    """Ratios of simple shear at volume fraction nu and restitution e (0 < e < 1):
    L, T/u'^2, p/u'^2, s/u'^2 and s/p (Eqs. 21-25), and the Table I coefficients used."""
    if not 0.0 < e < 1.0:
        raise ValueError(f"e = {e} is outside (0, 1): simple shear has no steady state at e = 1")
    t = table1(nu, e, kind)
    L = smooth_max1((t["f3"] / t["f2"]) ** (1.0 / 3.0) * l_star(nu, e, kind) ** (2.0 / 3.0), smooth)
    T_u2 = t["f2"] * L / t["f3"]
    return {
        "L": L,
        "T_over_du2": T_u2,
        "p_over_du2": t["f1"] * T_u2,
        "s_over_du2": np.sqrt(t["f2"] ** 3 * L / t["f3"]),
        "s_over_p": np.sqrt(t["f2"] * t["f3"] / (t["f1"] ** 2 * L)),
        "table": t,
    }
