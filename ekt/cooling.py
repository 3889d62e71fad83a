"""The homogeneous cooling state: Haff's law with the Enskog cooling rate.

A gas of inelastic hard spheres (diameter d = 1, restitution e) at volume fraction nu, left to
itself, cools as

    dT/dt = -zeta T,   zeta = A sqrt(T),   A = (4/3) sqrt(pi) n d^2 g0(nu) (1 - e^2),

with T the granular temperature (velocity variance per component, V^2), n = nu / (pi d^3 / 6)
the number density and g0 the radial distribution at contact (Carnahan-Starling by default).
This is the Enskog cooling rate at the lowest order of the Sonine expansion (a Maxwellian
velocity distribution): Haff, J. Fluid Mech. 134, 401 (1983); Garzo & Dufty, Phys. Rev. E 59,
5895 (1999), where zeta = (5/12) g0 (1 - e^2) nu_0 with nu_0 = (16/5) sqrt(pi) n d^2 sqrt(T);
Brilliantov & Poeschel, Kinetic Theory of Granular Gases (2004), ch. 7.  The first Sonine
correction multiplies zeta by 1 + 3 a2 / 16, with |a2| < 0.01 for e >= 0.9 and about -0.1 ...
+0.1 below, so the law is sharpest for dilute, nearly elastic gases.

It integrates to Haff's law, T(t) = T0 / (1 + t / tau)^2 with tau = 2 / (A sqrt(T0)), and so
1 / sqrt(T) grows linearly in time with slope A / 2, which is how a simulation's cooling rate
is measured (examples/haff_cooling.py, tests/test_cooling.py).
"""

from __future__ import annotations

import numpy as np

from .closures import radial_distribution

SPHERE_VOLUME = np.pi / 6.0
"""Volume of a sphere of diameter 1 (d^3)."""


def haff_coefficient(nu: float, e: float, g0: str = "cs") -> float:
    """A in dT/dt = -A T^(3/2) (1 / (d V)): the Enskog cooling rate over sqrt(T)."""
    if not 0.0 < nu < 0.6 or not 0.0 < e <= 1.0:
        raise ValueError(f"nu = {nu} must be in (0, 0.6) and e = {e} in (0, 1]")
    n = nu / SPHERE_VOLUME
    g = float(np.ravel(radial_distribution(nu, g0)[0])[0])
    return 4.0 / 3.0 * np.sqrt(np.pi) * n * g * (1.0 - e * e)


def haff_time(t0_temperature: float, nu: float, e: float, g0: str = "cs") -> float:
    """tau = 2 / (A sqrt(T0)) (d/V): the time in which T falls to T0 / 4."""
    return 2.0 / (haff_coefficient(nu, e, g0) * np.sqrt(t0_temperature))


def haff_temperature(t, t0_temperature: float, nu: float, e: float, g0: str = "cs"):
    """Haff's law T(t) = T0 / (1 + t / tau)^2 (V^2) at times t (d/V)."""
    return t0_temperature / (1.0 + np.asarray(t, float) / haff_time(t0_temperature, nu, e, g0))**2
