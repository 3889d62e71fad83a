"""Skipping the listed pairs that cannot touch (neighbors.closing_step, forces.listed_pair_force):
the trajectory is bit for bit the one that checks every pair every step (a skipped pair's force
is zero), over 10^5 steps of the paper's cell; and the check can fail: with the closing bound
weakened, contacts start late and the trajectory departs (or the overlap guard stops it)."""

import numpy as np
import pytest

from taichi_shear import neighbors
from taichi_shear.benchcell import make_params
from taichi_shear.simulation import Simulation

STEPS = 100_000  # 12 d/V of the paper's cell: every sphere collides many times


def paper_cell(monkeypatch, skip: bool, scale: float = 1.0, threads: int = 1) -> Simulation:
    monkeypatch.setattr(neighbors, "PAIR_SKIP", skip)
    monkeypatch.setattr(neighbors, "CLOSING_SCALE", scale)
    p = make_params("cpu", threads, "serial", "f64", 0.1)
    p.run.team_watch = False
    p.run.free_flight = False  # the step-by-step schedule's skip (the free flight's own buckets:
    # tests/test_free_flight.py)
    return Simulation(p.validate())


@pytest.mark.parametrize("threads,steps", [pytest.param(1, STEPS, marks=pytest.mark.slow),
                                           (2, STEPS // 5)])
def test_skipping_pairs_changes_nothing_over_1e5_steps(monkeypatch, threads, steps):
    """One thread over 10^5 steps; the team (each member skips in its own share of the
    pairs) over 2 x 10^4."""
    ref = paper_cell(monkeypatch, False, threads=threads)
    fast = paper_cell(monkeypatch, True, threads=threads)
    assert not ref.engine.pair_skip and fast.engine.pair_skip
    ref.run(steps)
    fast.run(steps)
    for a, b in ((ref.engine.positions(), fast.engine.positions()),
                 (ref.engine.velocities(), fast.engine.velocities()),
                 (ref.engine.accelerations(), fast.engine.accelerations())):
        assert np.array_equal(a, b)
    assert np.array_equal(ref.wall_impulse()[0], fast.wall_impulse()[0])
    # the skip did skip: most pairs are armed beyond the closing travel now
    arm = fast.engine.nl.pair_arm.to_numpy()[: int(fast.engine.nl.n_pairs[None])]
    assert np.mean(arm > fast.engine.closing[None]) > 0.5


def test_a_weakened_closing_bound_misses_contacts(monkeypatch, departs):
    """At 0.3 of the proven bound a pair's check comes after its contact began: the overlap
    grows unseen until the overlap guard stops the run, or the trajectory departs."""
    departs(paper_cell(monkeypatch, False), paper_cell(monkeypatch, True, scale=0.3), 20_000)
