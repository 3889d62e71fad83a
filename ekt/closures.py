"""Constitutive closures of Extended Kinetic Theory (Vescovi et al. 2014, Table I and Eqs. 6-7,
16-19), with the corrections of docs/physics.md.  Pure NumPy; every function is vectorised
over arrays of volume fraction ``nu``; ``e`` is the coefficient of restitution.

Radial distribution functions at contact (``kind``):

* ``"cs"``: Carnahan-Starling, Eq. (16);
* ``"torquato"``: Eq. (17), CS below the freezing point 0.49, a pole at random close packing above;
* ``"paper"``: Eq. (18)-(19), CS below nu_m = 0.4, blended smoothly into 2/(nu_rcp - nu) above.

Table I ("v" in the OCR is nu; its "H" is (1/G) dG/dnu, not the gap):
G = nu g0, F, J, M, N as printed; f1 = 4 nu G F, f2 = 8 J nu G / (5 sqrt(pi)),
f3 = 12 (1 - e^2) nu G / sqrt(pi), f4 = 4 M nu G / sqrt(pi), f5 = 25 sqrt(pi) N / (128 nu).
"""

from __future__ import annotations

import numpy as np

NU_RCP = 0.636
"""Random close packing (the pole of g0)."""
NU_FREEZE = 0.49
"""Freezing point: Torquato's g0 switches branch here, and g0_f of Eq. (7) is g0 at this value."""
NU_M = 0.4
"""Start of the blend in Eq. (18)-(19)."""
SQRT_PI = np.sqrt(np.pi)
G0_KINDS = ("paper", "cs", "torquato")


def g0_cs(nu):
    """Carnahan-Starling g0 (Eq. 16) and its derivative d g0/d nu."""
    nu = np.asarray(nu, dtype=float)
    g = (2.0 - nu) / (2.0 * (1.0 - nu) ** 3)
    dg = (5.0 - 2.0 * nu) / (2.0 * (1.0 - nu) ** 4)
    return g, dg


def g0_torquato(nu):
    """Torquato's g0 (Eq. 17) and its derivative."""
    nu = np.asarray(nu, dtype=float)
    g_cs, dg_cs = g0_cs(nu)
    g_f = (2.0 - NU_FREEZE) / (2.0 * (1.0 - NU_FREEZE) ** 3)
    dense = nu >= NU_FREEZE
    g_d = g_f * (NU_RCP - NU_FREEZE) / (NU_RCP - nu)
    dg_d = g_f * (NU_RCP - NU_FREEZE) / (NU_RCP - nu) ** 2
    return np.where(dense, g_d, g_cs), np.where(dense, dg_d, dg_cs)


def _blend(nu):
    """f of Eq. (19) and df/dnu: 1 below nu_m, a quadratic reaching 0 at nu_rcp above."""
    den = 2.0 * NU_RCP * NU_M - NU_M**2 - NU_RCP**2
    f = (nu**2 - 2.0 * NU_M * nu + NU_RCP * (2.0 * NU_M - NU_RCP)) / den
    df = (2.0 * nu - 2.0 * NU_M) / den
    low = nu < NU_M
    return np.where(low, 1.0, f), np.where(low, 0.0, df)


def g0_paper(nu):
    """The paper's g0 (Eqs. 18-19), f g0_CS + (1 - f) 2/(nu_rcp - nu), and its derivative."""
    nu = np.asarray(nu, dtype=float)
    g_cs, dg_cs = g0_cs(nu)
    f, df = _blend(nu)
    pole = 2.0 / (NU_RCP - nu)
    dpole = 2.0 / (NU_RCP - nu) ** 2
    return f * g_cs + (1.0 - f) * pole, df * g_cs + f * dg_cs - df * pole + (1.0 - f) * dpole


G0 = {"paper": g0_paper, "cs": g0_cs, "torquato": g0_torquato}


def radial_distribution(nu, kind: str = "paper"):
    """(g0, d g0 / d nu) for ``kind`` in G0_KINDS."""
    if kind not in G0:
        raise ValueError(f"g0 kind {kind!r} is not one of {G0_KINDS}")
    return G0[kind](nu)


def table1(nu, e: float, kind: str = "paper") -> dict:
    """Every coefficient of Table I at volume fraction nu, plus the derivative of f1.

    Returns a dict with g0, G, F, J, M, N, H (= G'/G), f1..f5 and df1 (= d f1 / d nu).
    """
    nu = np.asarray(nu, dtype=float)
    g0, dg0 = radial_distribution(nu, kind)
    G = nu * g0
    dG = g0 + nu * dg0
    H = dG / G
    F = (1.0 + e) / 2.0 + 1.0 / (4.0 * G)
    J = (1.0 + e) / 2.0 + (np.pi / 32.0) * (
        (5.0 + 2.0 * (1.0 + e) * (3.0 * e - 1.0) * G) * (5.0 + 4.0 * (1.0 + e) * G)
    ) / ((24.0 - 6.0 * (1.0 - e) ** 2 - 5.0 * (1.0 - e**2)) * G**2)
    M = (1.0 + e) / 2.0 + (9.0 * np.pi / (144.0 * (1.0 + e) * G**2)) * (
        (5.0 + 3.0 * G * (2.0 * e - 1.0) * (1.0 + e) ** 2) * (5.0 + 6.0 * G * (1.0 + e))
    ) / (16.0 - 7.0 * (1.0 - e))
    N = (96.0 * nu * (1.0 - e) / (25.0 * G * (1.0 + e))) * (
        (5.0 + 6.0 * G * (1.0 + e)) / (16.0 + 3.0 * (1.0 - e))
    ) * (
        20.0 * nu * H * (5.0 + 3.0 * G * (2.0 * e - 1.0) * (1.0 + e) ** 2) / (48.0 - 21.0 * (1.0 - e))
        - e * (1.0 + e) * G * (1.0 + nu * H)
    )
    f1 = 4.0 * nu * G * F
    # f1 = 4 nu G F = 2 (1 + e) nu G + nu  ->  df1 = 2 (1 + e) (G + nu G') + 1
    df1 = 2.0 * (1.0 + e) * (G + nu * dG) + 1.0
    f2 = 8.0 * J * nu * G / (5.0 * SQRT_PI)
    f3 = 12.0 * (1.0 - e**2) * nu * G / SQRT_PI
    f4 = 4.0 * M * nu * G / SQRT_PI
    f5 = 25.0 * SQRT_PI * N / (128.0 * nu)
    return {"g0": g0, "dg0": dg0, "G": G, "dG": dG, "H": H, "F": F, "J": J, "M": M, "N": N,
            "f1": f1, "df1": df1, "f2": f2, "f3": f3, "f4": f4, "f5": f5}


def g0_freeze(kind: str = "paper") -> float:
    """g0 at the freezing point 0.49 (g_{0,f} of Eq. 7: docs/physics.md takes it from Eq. 18)."""
    return float(radial_distribution(NU_FREEZE, kind)[0])


def l_star(nu, e: float, kind: str = "paper"):
    """L* of Eq. (7): (f2/f3)^(1/2) [2 (1 - e)/15 (g0 - g0_f) + 1]^(3/2).

    g0_f is g0 of Eq. (18) at 0.49 whatever ``kind`` (docs/physics.md).  For e = 1, f3 = 0 and L* is
    infinite: the correlation length then plays no role (no dissipation).
    """
    return l_star_of(table1(nu, e, kind), e)


def l_star_of(t: dict, e: float):
    """L* of Eq. (7) from a :func:`table1` already evaluated at the volume fraction (the ODE
    right-hand side needs both the table and L*)."""
    with np.errstate(divide="ignore"):
        ratio = t["f2"] / t["f3"]
    return np.sqrt(ratio) * (2.0 * (1.0 - e) / 15.0 * (t["g0"] - g0_freeze("paper")) + 1.0) ** 1.5


def smooth_max1(x, width: float = 0.0):
    """max(1, x); with width > 0, the smooth 0.5 (1 + x + sqrt((x - 1)^2 + width^2))."""
    x = np.asarray(x, dtype=float)
    if width <= 0.0:
        return np.maximum(1.0, x)
    return 0.5 * (1.0 + x + np.sqrt((x - 1.0) ** 2 + width**2))


def correlation_length(nu, e: float, shear_over_sqrt_t, kind: str = "paper",
                       smooth: float = 0.0):
    """L of Eq. (6): max(1, L* u' / T^(1/2)), optionally smoothed (``smooth`` = width)."""
    return smooth_max1(l_star(nu, e, kind) * shear_over_sqrt_t, smooth)
