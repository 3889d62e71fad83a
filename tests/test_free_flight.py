"""The free flight (taichi_shear/freeflight.py): spheres in free flight and pairs that cannot
touch left alone between the steps that can change them.

- Over 10^5 steps of the paper's cell the lazy schedule gives the step-by-step schedule's
  trajectory bit for bit (both on the position grid), wall sums included, while drifting only a
  few per cent of the spheres a step; so does a fully periodic box (events on all three axes).
- The checks can fail: with the lazy spheres' deviation bound or the closing bound weakened,
  the list or a pair's check comes too late and the trajectory departs (or a guard stops it).
- The grid itself: against positions off the grid (the engine before) one drift differs by at
  most a quantum, and the two runs stay within rounding for the first steps.
"""

import numpy as np
import pytest

from taichi_shear import freeflight, neighbors
from taichi_shear.benchcell import make_params
from taichi_shear.params import Params
from taichi_shear.simulation import Simulation

STEPS = 100_000  # 12 d/V of the paper's cell: every sphere collides many times


def paper_cell(monkeypatch, lazy: bool, free_flight: bool = True) -> Simulation:
    monkeypatch.setattr(freeflight, "LAZY", lazy)
    p = make_params("cpu", 1, "serial", "f64", 0.1)
    p.run.free_flight = free_flight
    sim = Simulation(p.validate())
    assert sim.engine.lazy == (lazy and free_flight)
    if lazy:  # the parameters' own prediction (it picks the automatic skin) is the engine's
        assert sim.params.lazy_schedule() == sim.engine.lazy
    return sim


def same_state(a: Simulation, b: Simulation) -> None:
    for u, w in ((a.engine.positions(), b.engine.positions()),
                 (a.engine.velocities(), b.engine.velocities()),
                 (a.engine.accelerations(), b.engine.accelerations())):
        assert np.array_equal(u, w), f"differs by up to {np.abs(u - w).max():.3g}"
    assert np.array_equal(a.wall_impulse()[0], b.wall_impulse()[0])


def test_free_flight_is_the_step_by_step_trajectory_over_1e5_steps(monkeypatch):
    ref = paper_cell(monkeypatch, False)
    lazy = paper_cell(monkeypatch, True)
    ref.run(STEPS)
    lazy.run(STEPS)
    same_state(ref, lazy)
    stats = lazy.engine.free_flight_stats()
    # it did leave most spheres alone: the paper's cell drifts ~2 % of its spheres a step
    assert stats["drifts_per_step"] < 0.1 * lazy.engine.n_flow
    assert stats["pairs_checked_per_step"] < 0.1 * int(lazy.engine.nl.n_pairs[None])
    assert stats["events"] > 0  # spheres crossed the periodic faces in free flight


def test_launches_go_on_from_the_last_unless_the_host_wrote_the_state(monkeypatch):
    """A launch of the lazy schedule goes on from the last one's lazy spheres, events and pair
    buckets (no O(N) fresh start), unless the host wrote the state in between: here a
    sphere's velocity (Simulation.set_state) and a list build (Engine.rebuild).  The next
    launch then starts afresh, and the trajectory is still the step-by-step schedule's with
    the same writes, bit for bit."""
    ref = paper_cell(monkeypatch, False)
    lazy = paper_cell(monkeypatch, True)
    for sim in (ref, lazy):
        sim.run(5000)
        x, v = sim.engine.positions(), sim.engine.velocities()
        v[7] += [0.3, 0.0, 0.2]
        sim.set_state(x, v)
        sim.run(3000)
        sim.engine.rebuild()
        sim.run(3000)
    same_state(ref, lazy)
    st = lazy.engine.free_flight_stats()
    # 11 launches of 1000 steps (and set-up's 0-step one): fresh at the first, after the
    # write and after the build; the others went on
    assert st["launches"] - st["launches_resumed"] == 3, st
    assert st["launches_resumed"] >= 8, st


def box(monkeypatch, lazy: bool, phi: float = 0.2) -> Simulation:
    monkeypatch.setattr(freeflight, "LAZY", lazy)
    p = Params.from_dict({"scene": {"kind": "box", "n": 400, "phi": phi, "temperature": 1.0,
                                    "seed": 5},
                          "contact": {"e": 0.7},
                          "run": {"progress": False}}).validate()
    return Simulation(p)


def test_free_flight_in_a_periodic_box(monkeypatch):
    """Folds across all three periodic faces in free flight (the cooling box)."""
    ref, lazy = box(monkeypatch, False), box(monkeypatch, True)
    assert lazy.engine.lazy and not ref.engine.lazy
    ref.run(20_000)
    lazy.run(20_000)
    same_state(ref, lazy)
    assert lazy.engine.free_flight_stats()["events"] > 100


@pytest.mark.parametrize("hook,scale", [("bound", 0.0), ("closing", 0.3)])
def test_weakened_bounds_are_caught(monkeypatch, departs, hook, scale):
    """BOUND_SCALE 0: the lazy spheres no longer age the list, which then misses pairs that
    close in (a dilute box, where most spheres are in free flight most of the time);
    CLOSING_SCALE 0.3: a pair's check comes after its contact began (the paper's cell)."""
    if hook == "bound":
        ref = box(monkeypatch, False, phi=0.05)
        monkeypatch.setattr(freeflight, "BOUND_SCALE", scale)
        weak = box(monkeypatch, True, phi=0.05)
    else:
        ref = paper_cell(monkeypatch, False)
        monkeypatch.setattr(neighbors, "CLOSING_SCALE", scale)
        weak = paper_cell(monkeypatch, True)
    departs(ref, weak, 20_000)


def test_the_grid_is_rounding_against_positions_off_it(monkeypatch):
    """One drift on the grid moves a sphere by dt v to within a quantum (2.8e-14 d here) of
    the engine before; 50 steps later (a contact lasts 30) the runs still agree to 1e-11 d."""
    old = paper_cell(monkeypatch, False, free_flight=False)
    grid = paper_cell(monkeypatch, True)
    q = grid.engine.quantum
    assert q == 2.0 ** -45  # the paper's cell: |coordinates| < 2^6, 2^(7 - 52)
    x0_old, x0 = old.engine.positions(), grid.engine.positions()
    assert np.max(np.abs(x0 - x0_old)) <= 0.5 * q
    assert np.array_equal(np.round(x0 / q) * q, x0)  # on the grid
    old.engine.advance(1)
    grid.engine.advance(1)
    assert np.max(np.abs(grid.engine.positions() - old.engine.positions())) <= 2.0 * q
    old.engine.advance(49)
    grid.engine.advance(49)
    assert np.max(np.abs(grid.engine.positions() - old.engine.positions())) < 1e-11
