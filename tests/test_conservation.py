"""Conservation laws in a fully periodic box of elastic spheres (e = 1): no walls, no damping.

Energy: velocity Verlet is symplectic, so for a smooth potential the energy error stays bounded,
of relative size ~(w dt)^2 / 8 of the contact energy.  The linear contact force is only piecewise
smooth (it switches on at delta = 0), so each contact's onset and end add an error of order
k v dt^2 that does not cancel exactly: the total energy performs a slow random walk.  The bound
used here, 3.5e-4 of the total energy over 4000 steps (~130 contact times) at t_c/dt = 30, is 4x the
largest drift measured on this seed (8.3e-5, both modes; docs/accuracy.md), and far below what a wrong force or
integrator gives (a missing half-kick or an asymmetric pair force changes the energy by percents).

Momentum: every pair force is applied as +f and -f with the same floating-point numbers (the
half list applies the reaction explicitly; the full list computes f_ji from the negated
displacement and velocities, exactly -f_ij), so the total momentum changes only by rounding.
"""

import numpy as np
import pytest
from conftest import make_sim

from taichi_shear.contact import SPHERE_MASS
from taichi_shear.space import displacement_np
from taichi_shear.validate import total_energy


@pytest.mark.parametrize("mode", ["serial", "parallel"])
def test_elastic_dense_box_conserves_energy_and_momentum(mode):
    sim = make_sim({"kind": "box", "n": 400, "phi": 0.45, "temperature": 1.0, "seed": 3},
                   {"e": 1.0}, {"mode": mode})
    e0, pe0 = total_energy(sim)
    p0 = SPHERE_MASS * sim.engine.velocities().sum(axis=0)
    worst = 0.0
    contact_energy_seen = 0.0
    for _ in range(8):
        sim.run(500)
        e, pe = total_energy(sim)
        worst = max(worst, abs(e - e0) / e0)
        contact_energy_seen = max(contact_energy_seen, pe)
    p = SPHERE_MASS * sim.engine.velocities().sum(axis=0)
    assert contact_energy_seen > 1e-4 * e0  # contacts really happened
    print(f"{mode}: worst relative energy error {worst:.3g}")
    assert worst < 3.5e-4, f"relative energy error {worst:.3g}"
    scale = SPHERE_MASS * np.abs(sim.engine.velocities()).sum()
    assert np.all(np.abs(p - p0) < 1e-13 * scale), p - p0


@pytest.mark.parametrize("mode", ["serial", "parallel"])
def test_newtons_third_law_and_pair_forces(mode):
    """Forces from the list equal a NumPy evaluation of the law, pair by pair, and sum to zero."""
    from test_neighbors import random_dense

    sim = make_sim({"kind": "box", "n": 300, "phi": 0.5, "seed": 4}, {"e": 0.7},
                   {"mode": mode, "max_overlap": 0.2})
    rng = np.random.default_rng(4)
    x = random_dense(rng, 300, sim.scene.box[0], 0.85)  # many overlaps, up to 0.15
    v = rng.normal(0.0, 1.0, x.shape)
    sim.set_state(x, v)  # forces evaluated with v_pred = v (accelerations start at zero)
    eng = sim.engine
    f, a = eng.forces(), eng.accelerations()
    kn, (g, _) = sim.params.contact.kn, sim.params.contact.damping()
    ref = np.zeros_like(f)
    for i in range(len(x)):
        d = displacement_np(x[i], x, sim.scene.box, True)
        r = np.sqrt(np.einsum("ij,ij->i", d, d))
        r[i] = 2.0
        touch = r < 1.0
        n = d[touch] / r[touch, None]
        vn = np.einsum("ij,ij->i", v[i] - v[touch], n)
        ref[i] = ((kn * (1.0 - r[touch]) - g * vn)[:, None] * n).sum(axis=0)
    assert np.count_nonzero(np.abs(ref).sum(axis=1)) > 50
    np.testing.assert_allclose(f, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    assert np.abs(f.sum(axis=0)).max() < 1e-10 * np.abs(f).sum()
    np.testing.assert_allclose(a, f / SPHERE_MASS, rtol=1e-12)
