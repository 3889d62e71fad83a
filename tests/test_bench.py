"""The bench's timing of the measurements' cost (taichi_shear.bench.measurement_cost): its two
copies of one run must do the same work step for step, or their paired times compare unlike
runs.  No timing is asserted here (benchmarks print figures; they are not tests)."""

import pytest
from conftest import make_sim

from taichi_shear.bench import measurement_cost
from taichi_shear.simulation import Simulation


@pytest.mark.slow
def test_the_measurement_cost_pairs_run_one_trajectory_and_give_back_the_settings(monkeypatch):
    """Both copies end bit-identical (the measurements only read the state); the team's watch
    is off during the paired runs (it would send a copy to one thread mid-way) and the run's
    run.team_watch and observers are as before afterwards."""
    sim = make_sim({"n": 300, "lx": 8.0, "lz": 6.0, "h": 6.0, "seed": 3}, {"e": 0.8},
                   {"team_watch": True})
    sim.run(1000)
    observers = list(sim.observers)
    seen = []
    run = Simulation.run

    def watched_run(self, steps=None):
        seen.append(self.params.run.team_watch)
        return run(self, steps)

    monkeypatch.setattr(Simulation, "run", watched_run)
    out = measurement_cost(sim, 1000, 2)
    assert out["identical"]
    assert out["teams"] == [1, 1, 1, 1]
    assert len(seen) == 4 * 4 and not any(seen)  # (2 + 2 rounds) x 4 runs, the watch off
    assert sim.params.run.team_watch is True
    assert sim.observers == observers
