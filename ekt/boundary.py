"""Boundary conditions at a bumpy wall (Vescovi et al. 2014, Eqs. 12-14 and 26; docs/physics.md).

Each condition gives the slip velocity u_w (relative to the wall) and the fluctuating-energy flux
Q_w into the flow, from the wall values of volume fraction nu0 and temperature T0 and the
(constant) shear stress s and pressure p:

* ``"richman"``: Richman's slip, Eq. (12), u_w = sqrt(pi/2) h (s/p) T0^(1/2), with h of Eq. (13)
  as read in docs/physics.md, and his energy flux, Eq. (14);
* ``"corrected"``: the paper's slip, Eq. (26) (no sqrt(pi/2)): u_w = h exp(a - b e) (s/p) T0^(1/2)
  with a = 7.3, b = 8.6 by default, and the flux of Eq. (14);
* ``"neutral"``: u_w = Q_w = 0 (walls that neither supply nor take fluctuating energy).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .closures import table1

BC_KINDS = ("richman", "corrected", "neutral")
SQRT_HALF_PI = np.sqrt(np.pi / 2.0)


def c_psi(psi: float) -> float:
    """2 (1 - cos psi) / sin^2 psi."""
    return 2.0 * (1.0 - np.cos(psi)) / np.sin(psi) ** 2


def h_coefficient(nu0, e: float, psi: float, kind: str = "paper"):
    """h of Eq. (13): (2/3) [1 + 5 F0 (1 + B) sin^2 psi / (2 sqrt(2) J0)] / c_psi + 5 F0 / (sqrt(2) J0),
    B = pi [1 + 5 / (8 G0)] / (12 sqrt(2)), F0, J0, G0 of Table I at nu0."""
    t = table1(nu0, e, kind)
    B = np.pi * (1.0 + 5.0 / (8.0 * t["G"])) / (12.0 * np.sqrt(2.0))
    s2 = np.sin(psi) ** 2
    return ((2.0 / 3.0) * (1.0 + 5.0 * t["F"] * (1.0 + B) * s2 / (2.0 * np.sqrt(2.0) * t["J"]))
            / c_psi(psi) + 5.0 * t["F"] / (np.sqrt(2.0) * t["J"]))


@dataclass(frozen=True)
class WallCondition:
    """A wall boundary condition; ``a`` and ``b`` are the coefficients of Eq. (26)."""

    kind: str = "richman"
    a: float = 7.3
    b: float = 8.6

    def __post_init__(self):
        if self.kind not in BC_KINDS:
            raise ValueError(f"boundary condition {self.kind!r} is not one of {BC_KINDS}")

    def slip(self, nu0, T0, s, p, e: float, psi: float, kind: str = "paper"):
        """Slip velocity u_w (V) of the flow relative to the wall."""
        if self.kind == "neutral":
            return 0.0 * np.asarray(nu0, dtype=float)
        h = h_coefficient(nu0, e, psi, kind)
        factor = SQRT_HALF_PI if self.kind == "richman" else np.exp(self.a - self.b * e)
        return factor * h * (s / p) * np.sqrt(T0)

    def flux(self, nu0, T0, s, p, u_w, e: float, psi: float):
        """Fluctuating-energy flux Q_w (rho_p V^3) from the wall into the flow, Eq. (14)."""
        if self.kind == "neutral":
            return 0.0 * np.asarray(nu0, dtype=float)
        return s * u_w - SQRT_HALF_PI * p * np.sqrt(T0) * (1.0 - e) * c_psi(psi)
