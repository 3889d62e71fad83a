"""Binary collisions against the closed forms of the linear spring-dashpot law.

Each test runs ``COPIES`` independent head-on collisions side by side, their onsets of contact
spread evenly over one time step, one step per launch.  The restitution of a collision is the
ratio of its normal relative velocities after and before, its contact time the number of steps
with a positive overlap times dt.

Why the phase matters: the dashpot force jumps at the start and end of a contact, and velocity
Verlet samples it on the step grid, so one collision's restitution depends on where in a step the
contact begins (a 1-D model of the same scheme shows it too).  The tests therefore check:
* the phase-averaged restitution within 0.5 % of the closed form (the issue's tolerance),
* every phase within the spread measured for t_c/dt = 30 (WORST below, documented in
  docs/accuracy.md), and the contact time within one step at every phase.
"""

import math

import numpy as np
import pytest
from conftest import make_sim

from taichi_shear import contact as C
from taichi_shear.validate import collisions

COPIES = 12
WORST = {"sphere": 0.005, "wall_sphere": 0.03, "flat_wall": 0.03}
"""Largest single-collision relative error of e allowed at t_c/dt = 30 for 0.5 <= e <= 1.
Measured over these 12 phases (docs/accuracy.md): pairs at most 0.45 % (e = 0.5); against an
infinite-mass partner up to 2.0 % (e = 0.5) and 2.9 % (e_wall = 0.5)."""


def collide(partner, e, e_wall=None):
    return collisions(partner, e, e_wall, copies=COPIES)


def check(e_meas, tc_meas, e_ref, tc_ref, dt, worst):
    err = e_meas / e_ref - 1.0
    assert abs(err.mean()) < 5e-3, f"phase-averaged e error {err.mean():+.4f}"
    assert np.abs(err).max() < worst, f"worst-phase e error {np.abs(err).max():.4f}"
    assert np.all(np.abs(tc_meas - tc_ref) <= dt + 1e-12)


@pytest.mark.parametrize("e", [0.5, 0.7, 0.92, 1.0])
def test_sphere_sphere_restitution_and_contact_time(e):
    e_meas, tc_meas, sim = collide("sphere", e)
    check(e_meas, tc_meas, e, sim.contact["t_c"], sim.dt, WORST["sphere"])


@pytest.mark.parametrize("partner", ["wall_sphere", "flat_wall"])
@pytest.mark.parametrize("e", [0.5, 0.7, 0.92])
def test_sphere_wall_restitution_and_contact_time(partner, e):
    e_meas, tc_meas, sim = collide(partner, e)
    # same gamma_n as a pair, but m_ij = m: the wall restitution differs from e and is reported
    e_w = sim.contact["e_wall"]
    assert e_w == pytest.approx(C.restitution(2e5, sim.contact["gamma_n"], C.SPHERE_MASS))
    assert e_w > e
    check(e_meas, tc_meas, e_w, sim.contact["t_c_wall"], sim.dt, WORST[partner])


def test_separate_wall_restitution():
    e_meas, tc_meas, sim = collide("wall_sphere", 0.7, e_wall=0.5)
    assert sim.contact["e_wall"] == pytest.approx(0.5)
    check(e_meas, tc_meas, 0.5, sim.contact["t_c_wall"], sim.dt, WORST["wall_sphere"])


def test_half_step_dashpot_spreads_the_restitution_over_the_onset_phase():
    """contact.dashpot = "half_step" (the dashpot reads v(t + dt/2), as LAMMPS does) keeps the
    phase-averaged restitution of a pair within the 0.5 % of the closed form at e = 0.5, but a
    single collision's e then depends on where in a step the contact began: measured over 12
    phases, -2.6 % to +2.4 %, against 0.02 % for the predicted velocity (the default)."""
    spread = {}
    for dashpot in ("predicted", "half_step"):
        e_meas, tc_meas, sim = collisions("sphere", 0.5, copies=COPIES, dashpot=dashpot)
        err = e_meas / 0.5 - 1.0
        assert abs(err.mean()) < 5e-3, (dashpot, err.mean())
        assert np.all(np.abs(tc_meas - sim.contact["t_c"]) <= sim.dt + 1e-12)
        spread[dashpot] = np.ptp(err)
    assert spread["predicted"] < 1e-3 and spread["half_step"] > 10 * spread["predicted"]


def test_closed_forms_invert():
    for e in (0.05, 0.3, 0.7, 0.99):
        g = C.damping_from_restitution(e, 2e5, C.PAIR_REDUCED_MASS)
        assert C.restitution(2e5, g, C.PAIR_REDUCED_MASS) == pytest.approx(e, rel=1e-12)
    # e = 1: no damping, t_c = pi sqrt(m_ij / k)
    assert C.contact_time(2e5, 0.0, C.PAIR_REDUCED_MASS) == pytest.approx(
        math.pi * math.sqrt(C.PAIR_REDUCED_MASS / 2e5))


def test_paper_time_step():
    sim = make_sim({"kind": "binary"}, {"e": 0.7})
    assert sim.contact["t_c_over_dt"] == pytest.approx(30.0)
    assert sim.dt == pytest.approx(sim.contact["t_c"] / 30)
