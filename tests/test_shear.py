"""The sheared cell as a whole: the velocity profile, start from rest, determinism, precision."""

import numpy as np
import pytest
from conftest import make_sim

from taichi_shear import backend
from taichi_shear.measure import slice_fields

SMALL = {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "seed": 1}  # mean volume fraction ~0.45


def min_image(d, box):
    d = d.copy()
    d[:, 0] -= box[0] * np.round(d[:, 0] / box[0])
    d[:, 2] -= box[2] * np.round(d[:, 2] / box[2])
    return d


def test_sheared_cell_keeps_a_monotone_velocity_profile():
    """From the linear profile with noise, after ~7 d/V of shearing at e = 0.8 the time-averaged
    mean velocity still rises monotonically from the resting to the moving wall, with slip at both
    walls (0 < u < 1), and the flow is agitated (T > 0 in every slice)."""
    sim = make_sim({**SMALL, "init": "linear", "init_fluct": 0.1}, {"e": 0.8})
    sim.run(30000)
    us, Ts = [], []
    for _ in range(30):
        sim.run(1000)
        sf = slice_fields(*sim.flowing(), 8.0, 10.0, 6.0, 8)
        us.append(sf.u[:, 0])
        Ts.append(sf.T)
    u, T = np.mean(us, axis=0), np.mean(Ts, axis=0)
    assert np.all(np.diff(u) > 0), u
    assert 0.0 < u[0] < 0.5 < u[-1] < 1.0
    assert np.all(T > 0)


def test_packing_at_rest_is_set_in_motion_by_the_moving_wall():
    """At rest, spheres that the lattice's jitter pushed into the gaps of the top wall are
    struck by it."""
    sim = make_sim({**SMALL, "init": "rest", "placement": "lattice"}, {"e": 0.9})
    assert np.all(sim.engine.velocities()[: sim.scene.n_flow] == 0)
    sim.run(20000)
    v = sim.engine.velocities()[: sim.scene.n_flow]
    moving = np.linalg.norm(v, axis=1) > 1e-3
    assert moving.sum() > 5
    assert v[moving, 0].mean() > 0  # dragged along +x, the top wall's direction


def test_same_inputs_give_bit_identical_trajectories():
    a = make_sim({**SMALL, "init": "linear", "init_fluct": 0.1}, {"e": 0.7})
    b = make_sim({**SMALL, "init": "linear", "init_fluct": 0.1}, {"e": 0.7})
    a.params.run.steps_per_launch = 333  # the launch size must not matter either
    a.run(3000)
    b.run(3000)
    assert np.array_equal(a.engine.positions(), b.engine.positions())
    assert np.array_equal(a.engine.velocities(), b.engine.velocities())


def test_serial_and_parallel_modes_agree_bit_for_bit():
    """Half list (serial) and full list (parallel, 2 threads) add each sphere's forces in the
    same order, so they give the same numbers; two parallel runs are identical too."""
    scene = {**SMALL, "init": "linear", "init_fluct": 0.1}
    backend.init("cpu", "f64", 2)
    p1 = make_sim(scene, {"e": 0.7}, {"mode": "parallel", "threads": 2})
    p2 = make_sim(scene, {"e": 0.7}, {"mode": "parallel", "threads": 2})
    for s in (p1, p2):
        s.run(1500)
    xp = p1.engine.positions()
    assert np.array_equal(xp, p2.engine.positions())
    backend.init("cpu", "f64", 1)
    s = make_sim(scene, {"e": 0.7}, {"mode": "serial"})
    s.run(1500)
    assert np.array_equal(s.engine.positions(), xp)


def test_f32_agrees_with_f64_over_a_short_run():
    """Tolerance: positions of order 10 carry a rounding of ~1e-6 in f32, accumulated as a random
    walk over the steps and then amplified by collisions.  Over 1000 steps (0.12 d/V) we measured
    a largest deviation of 4.7e-4 d and a mean-temperature deviation of 2e-5 (relative); the test
    allows 2e-3 d and 1e-3.  (docs/accuracy.md has the longer-run figures.)  Measured from the
    lattice start; from the random placement, whose first collisions come sooner, the
    temperatures parted by 1.8e-3 over the same 1000 steps (2026-12-16)."""
    scene = {**SMALL, "init": "linear", "init_fluct": 0.1, "placement": "lattice"}
    ref = make_sim(scene, {"e": 0.8}, {"precision": "f64"})
    ref.run(1000)
    x64, T64 = ref.engine.positions(), ref.mean_temperature()
    f32 = make_sim(scene, {"e": 0.8}, {"precision": "f32"})
    f32.run(1000)
    d = min_image(f32.engine.positions() - x64, f32.scene.box)
    assert np.abs(d).max() < 2e-3
    assert f32.mean_temperature() == pytest.approx(T64, rel=1e-3)
    backend.init("cpu", "f64", 1)
