"""Numerical stability on hard cases: each either runs correctly or stops with the clear error
the test expects (docs/accuracy.md lists the bounds the engine enforces and why)."""

import numpy as np
import pytest
from conftest import make_sim

from taichi_shear.contact import SPHERE_MASS
from taichi_shear.neighbors import brute_force_pairs
from taichi_shear.simulation import SimulationError
from taichi_shear.validate import collisions, total_energy


@pytest.mark.slow
def test_elastic_and_strongly_damped_binary_collisions():
    em, tc, sim = collisions("sphere", 1.0, copies=8)
    assert np.all(np.abs(em - 1.0) < 2e-4)  # no energy gained or lost
    # e = 0.05 is badly resolved at t_c/30 (the dashpot's jump at the contact edges); at t_c/100
    # the phase-averaged restitution is within 3 % and no collision misbehaves
    em, tc, sim = collisions("sphere", 0.05, copies=8, steps_per_contact=100)
    assert abs(em.mean() / 0.05 - 1) < 0.03 and np.all((em > 0) & (em < 0.1))
    assert np.all(np.abs(tc - sim.contact["t_c"]) <= sim.dt + 1e-12)


@pytest.mark.parametrize("e", [1.0, 0.05])
def test_many_body_extremes_of_restitution(e):
    """A dense box at e = 1 keeps its energy; at e = 0.05 it only loses energy (never gains
    beyond the integration error) and no guard fires."""
    sim = make_sim({"kind": "box", "n": 400, "phi": 0.45, "temperature": 1.0, "seed": 6},
                   {"e": e})
    e0, _ = total_energy(sim)
    prev = e0
    for _ in range(10):
        sim.run(400)
        now, _ = total_energy(sim)
        if e == 1.0:
            assert abs(now - e0) < 3.5e-4 * e0
        else:
            assert now < prev + 1e-4 * e0
        prev = now
    if e == 0.05:
        assert prev < 0.9 * e0  # it cooled


def test_box_compressed_close_to_random_close_packing():
    sim = make_sim({"kind": "box", "n": 500, "phi": 0.6, "temperature": 0.5, "seed": 2},
                   {"e": 0.7})
    sim.run(4000)
    x = sim.engine.positions()
    pairs = brute_force_pairs(x, 500, sim.scene.box, 1.0, True)
    d = np.array([np.linalg.norm(((x[i] - x[j]) + sim.scene.box[0] / 2) % sim.scene.box[0]
                                 - sim.scene.box[0] / 2) for i, j in pairs])
    assert len(pairs) > 10  # many contacts at once
    assert (1.0 - d).max() < sim.params.run.max_overlap


def test_high_speed_impact_is_a_clear_error_not_an_explosion():
    """At 60 V a sphere would overlap a wall sphere by ~0.1 d (v / w0): the overlap guard stops
    the run and names the sphere."""
    with pytest.raises(SimulationError) as info:
        collisions("wall_sphere", 0.7, speed=60.0, copies=1)
    assert "overlap" in info.value.cause and info.value.sphere == 0


def test_many_spheres_crossing_periodic_boundaries_at_once():
    """Every sphere drifts at the same high velocity (no relative motion): all cross the faces
    many times; the list stays exact and the relative configuration does not change."""
    sim = make_sim({"kind": "box", "n": 300, "phi": 0.3, "temperature": 1e-6, "seed": 4},
                   {"e": 0.9})
    x0 = sim.engine.positions()
    v = np.tile([30.0, -20.0, 25.0], (300, 1))
    sim.set_state(x0, v)
    sim.run(3000)  # 11 d along x: more than a box length
    x = sim.engine.positions()
    box = np.array(sim.scene.box)
    shift = v[0] * sim.dt * 3000
    d = (x - x0 - shift + box / 2) % box - box / 2
    assert np.abs(d).max() < 1e-9
    sim.engine.rebuild()
    got = set(zip(*[a.tolist() for a in sim.engine.listed_pairs()]))
    want = {(i, j) for i, j in brute_force_pairs(x, 300, box, 1.0 + sim.params.list_skin(), True)
            if j > i}
    assert got == want


def test_nearly_jammed_layer_against_large_bumps():
    """psi = pi/3 at a high mean volume fraction: spheres get trapped in the wall gaps, touch the
    flat walls, and the run stays stable."""
    # 0.63 of the gap: denser than the random placement takes on (scene.RANDOM_MAX_FRACTION)
    sim = make_sim({"n": 520, "lx": 9.0, "lz": 6.0, "h": 8.0, "psi": "pi/3", "seed": 3,
                    "init": "linear", "init_fluct": 0.1, "placement": "lattice"}, {"e": 0.7})
    assert sim.scene.mean_volume_fraction > 0.5
    sim.run(20000)
    y = sim.engine.positions()[:520, 1]
    assert np.sum(y < 0.0) + np.sum(y > 8.0) > 0  # trapped spheres
    assert y.min() > sim.scene.y_lo + 0.5 - sim.params.run.max_overlap


@pytest.mark.parametrize("n", [0, 1, 2])
def test_very_small_systems_and_the_empty_cell(n, tmp_path):
    from conftest import make_params

    from taichi_shear.runner import run_job

    p = make_params({"n": n, "lx": 6.0, "lz": 6.0, "h": 4.0, "init": "linear"}, {"e": 0.8},
                    {"steps": 2000, "series_every": 500, "profile_every": 500,
                     "sample_from": 0.0, "out": str(tmp_path)}).validate()
    summary = run_job(p)
    assert summary["step"] == 2000
    x = np.load(tmp_path / "final_state.npz")["x"]
    assert np.all(np.isfinite(x))
    if n == 1:  # a lone sphere in a gas-free cell moves uniformly (it started at u = y/H)
        v0 = make_sim({"n": 1, "lx": 6.0, "lz": 6.0, "h": 4.0, "init": "linear"}).scene.v[0]
        v = np.load(tmp_path / "final_state.npz")["v"][0]
        assert np.allclose(v, v0)


@pytest.mark.slow
def test_skin_does_not_change_the_trajectory():
    """Forces do not depend on when the list was built: any valid skin gives the same numbers."""
    scene = {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "seed": 8, "init": "linear",
             "init_fluct": 0.1}
    xs = []
    for skin in (0.02, 0.05, 0.2):
        sim = make_sim(scene, {"e": 0.7}, {"skin": skin})
        sim.run(3000)
        xs.append(sim.engine.positions())
    assert np.array_equal(xs[0], xs[1]) and np.array_equal(xs[1], xs[2])


def test_long_run_momentum_balance():
    """Over more than 1e6 steps the flowing spheres' x-momentum changes only by what the walls
    give: dP = -dt (sum over steps of the force the flowing spheres exert on the walls), up to
    the half-step end terms of velocity Verlet and rounding."""
    # a dense little cell (a crystal: only the lattice start packs it)
    sim = make_sim({"n": 120, "lx": 6.0, "lz": 4.0, "h": 4.0, "seed": 9, "init": "linear",
                    "init_fluct": 0.1, "placement": "lattice"}, {"e": 0.9},
                   {"steps_per_launch": 20000})
    n = sim.scene.n_flow
    p0 = SPHERE_MASS * sim.engine.velocities()[:n].sum(axis=0)
    f0 = SPHERE_MASS * sim.engine.accelerations().sum(axis=0)
    sim.engine.reset_wall_sums()
    for _ in range(55):
        sim.run(20000)
    wf, steps = sim.wall_impulse()  # the driver's counter: every step since the reset
    total = wf.sum(axis=0)
    assert steps > 1_000_000
    p1 = SPHERE_MASS * sim.engine.velocities()[:n].sum(axis=0)
    f1 = SPHERE_MASS * sim.engine.accelerations().sum(axis=0)
    # Verlet: P_n - P_0 = dt/2 (F_0 + F_n) + dt sum_{k=1}^{n-1} F_k, and F_k = -(wall sums)_k
    predicted = -sim.dt * total + 0.5 * sim.dt * (f0 - f1)
    scale = sim.dt * np.abs(total).max() + abs(p0).max() + 1e-30
    assert np.abs((p1 - p0) - predicted).max() < 1e-9 * scale
    assert abs(p1[0] - p0[0]) > 1e-6  # the walls did exchange momentum
