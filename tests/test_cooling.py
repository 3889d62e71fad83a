"""The homogeneous cooling state: the engine's dissipation against Haff's law with the Enskog
cooling rate (ekt.cooling), where that theory is accurate: a dilute, nearly elastic gas."""

import math

import numpy as np
import pytest

from ekt.cooling import haff_coefficient, haff_temperature, haff_time


def test_haff_law_solves_its_equation_and_the_coefficient_is_enskogs():
    # dT/dt = -A T^(3/2), checked by finite differences on the closed form
    nu, e, t0 = 0.1, 0.9, 2.0
    a = haff_coefficient(nu, e)
    t = np.linspace(0.0, 50.0, 20001)
    T = haff_temperature(t, t0, nu, e)
    np.testing.assert_allclose(np.gradient(T, t)[1:-1], -a * T[1:-1] ** 1.5, rtol=1e-5)
    assert haff_temperature(haff_time(t0, nu, e), t0, nu, e) == pytest.approx(t0 / 4)
    # the number by hand: n = 0.1 / (pi/6), CS g0(0.1) = 1.9 / (2 * 0.9^3)
    by_hand = 4 / 3 * math.sqrt(math.pi) * (0.1 / (math.pi / 6)) * (1.9 / (2 * 0.9**3)) * 0.19
    assert a == pytest.approx(by_hand, rel=1e-12)
    assert haff_coefficient(0.1, 1.0) == 0.0
    with pytest.raises(ValueError):
        haff_coefficient(0.7, 0.9)


def test_a_dilute_nearly_elastic_gas_cools_at_the_enskog_rate():
    """N = 1000, nu = 0.05, e = 0.98, one seed, fitted over the first Haff time.  The
    tolerance, 2.5 %: three seeds scattered by 0.4 % about their mean (measured when this test
    ran seeds 1, 2 and 3), the first Sonine correction is below 0.1 % at e = 0.98, Enskog's
    molecular chaos is good to about 1 % at nu = 0.05, and at t_c/30 a binary collision's
    restitution is within 0.25 % of e (docs/accuracy.md): 1.35 % of known bias and 2 sigma of
    scatter fit inside it.  A damping
    off by a factor 1.1 (restitution 0.978 instead of 0.98) would already shift the rate by
    about 10 %."""
    from taichi_shear.validate import cooling_run

    ratio = cooling_run(0.98, 0.05, 1000, 1, late=False)["ratio"]
    assert abs(ratio - 1) < 0.025, ratio
