"""Linear spring-dashpot contact law for frictionless spheres (normal force only).

Units (see README): diameter d = 1, particle density rho_p = 1, wall speed V = 1, so a sphere of
diameter 1 has mass m = pi/6, times are in d/V and stiffness in rho_p d V^2.

The force on sphere i from partner j is

    f_ij = (k_n * delta - gamma_n * v_n) n_ij,   delta = max(0, (d_i + d_j)/2 - r_ij),

with n_ij the unit vector from j to i and v_n = (v_i - v_j) . n_ij.  For a pair of equal spheres the
reduced mass is m_ij = m/2; for a sphere against an infinite-mass partner (wall sphere, flat wall)
m_ij = m.  The closed forms (Vescovi et al. 2014, Sec. III) are

    t_c = pi / sqrt(k_n/m_ij - gamma_n^2 / (4 m_ij^2)),   e = exp(-t_c gamma_n / (2 m_ij)).

This module holds the NumPy-side algebra (used for validation and reporting) and the one Taichi
function that evaluates the law; kernels call :func:`normal_force` and never repeat the formula.
"""


import math

import taichi as ti

from .units import SPHERE_MASS  # noqa: F401  (re-exported: the mass every module uses)

PAIR_REDUCED_MASS = SPHERE_MASS / 2.0
"""Reduced mass of two equal flowing spheres."""

WALL_REDUCED_MASS = SPHERE_MASS
"""Reduced mass of a flowing sphere against an infinite-mass partner."""

MAX_CONTACTS = 12
"""Kissing number of equal spheres: the most simultaneous contacts a sphere can have. It scales the
stiffness a multi-contact sphere feels, and so the time-step stability bound below."""


def damping_from_restitution(e: float, kn: float, m_ij: float) -> float:
    """Damping coefficient gamma_n (rho_p d^2 V) giving restitution e for reduced mass m_ij.

    Inverts e = exp(-t_c gamma/(2 m)): with L = -ln e and w0 = sqrt(kn/m),
    gamma/(2 m) = L w0 / sqrt(pi^2 + L^2).  e = 1 gives gamma = 0.
    """
    if e >= 1.0:
        return 0.0
    big_l = -math.log(e)
    w0 = math.sqrt(kn / m_ij)
    return 2.0 * m_ij * big_l * w0 / math.sqrt(math.pi**2 + big_l**2)


def contact_time(kn: float, gamma: float, m_ij: float) -> float:
    """Duration t_c (d/V) of a binary contact of reduced mass m_ij (underdamped only)."""
    arg = kn / m_ij - gamma**2 / (4.0 * m_ij**2)
    if arg <= 0.0:
        raise ValueError(f"overdamped contact: gamma_n={gamma} >= 2 sqrt(k_n m_ij)")
    return math.pi / math.sqrt(arg)


def restitution(kn: float, gamma: float, m_ij: float) -> float:
    """Restitution coefficient of a binary contact of reduced mass m_ij with damping gamma."""
    return math.exp(-contact_time(kn, gamma, m_ij) * gamma / (2.0 * m_ij))


def stable_dt_bound(kn: float) -> float:
    """Largest time step (d/V) the engine accepts for stiffness kn.

    Velocity Verlet on an undamped oscillator is stable for dt < 2/w.  A pair contact has
    w0 = sqrt(kn/m_ij) with m_ij = m/2, and a sphere pressed by up to MAX_CONTACTS partners feels
    up to MAX_CONTACTS times the stiffness, so w_max = sqrt(MAX_CONTACTS kn / (m/2)).  The bound is
    2/w_max (about t_c/5.4 for the paper's k_n): above it a dense packing can blow up.
    """
    w_max = math.sqrt(MAX_CONTACTS * kn / PAIR_REDUCED_MASS)
    return 2.0 / w_max


def normal_force_np(delta, vn, kn: float, gamma):
    """NumPy twin of :func:`normal_force` (the same expression, for measurements and checks):
    arrays of overlaps delta (d) and normal velocities vn (V); gamma a number or an array."""
    return kn * delta - gamma * vn


def elastic_energy_np(delta, kn: float):
    """Energy stored in the spring of each contact of overlap delta >= 0 (rho_p d^3 V^2)."""
    return 0.5 * kn * delta**2


@ti.func
def normal_force(delta, vn, kn, gamma):
    """Magnitude of the normal contact force (positive = repulsive) for overlap delta > 0 and
    normal approach velocity vn (v_i - v_j projected on n_ij; negative when approaching)."""
    return kn * delta - gamma * vn
