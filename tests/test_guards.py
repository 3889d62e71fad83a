"""Each guard stops the run on a constructed bad case with a message naming step, sphere and
cause, and keeps the last good state; a neighbour-list overflow is handled, not fatal."""

import os

import numpy as np
import pytest
from conftest import make_sim

from taichi_shear.io import read_state
from taichi_shear.simulation import SimulationError


def box_sim(tmp_path, **run):
    return make_sim({"kind": "box", "n": 200, "phi": 0.2, "seed": 1, "temperature": 0.01},
                    {"e": 0.9}, run, out=str(tmp_path))


def shear_sim(tmp_path, **run):
    return make_sim({"n": 300, "lx": 8.0, "lz": 6.0, "h": 6.0, "seed": 1}, {"e": 0.9}, run,
                    out=str(tmp_path))


def expect_stop(sim, cause_words, sphere):
    with pytest.raises(SimulationError) as info:
        sim.run(50)
    err = info.value
    assert err.sphere == sphere
    assert cause_words in err.cause
    assert f"sphere {sphere}" in str(err) and f"step {err.step}" in str(err)
    assert err.saved and os.path.exists(err.saved)
    state, meta = read_state(err.saved)
    assert np.all(np.isfinite(state["x"]))
    assert meta["params"]["scene"]["kind"] == sim.params.scene.kind
    return err


def test_nan_velocity_stops(tmp_path):
    sim = box_sim(tmp_path)
    sim.run(20)
    x, v = sim.engine.positions(), sim.engine.velocities()
    v[17, 0] = np.nan
    sim.engine.load(x, v)
    err = expect_stop(sim, "NaN", 17)
    assert err.step == 21


def test_sphere_leaving_the_cell_stops(tmp_path):
    sim = shear_sim(tmp_path)
    x, v = sim.engine.positions(), sim.engine.velocities()
    x[5, 1] = sim.scene.y_hi + 0.01  # beyond the top flat wall
    sim.engine.load(x, v)
    expect_stop(sim, "left the cell", 5)


@pytest.mark.parametrize("free_flight", [True, False])
def test_the_last_good_state_is_where_the_failed_launch_began(tmp_path, free_flight):
    """The backup a failed run saves is the state its last launch started from: the free
    flight's launch makes that copy itself (Engine._advance_lazy), the step-by-step schedule
    before its launch.  Three launches run first, so a backup made only at set-up (step 0)
    would be caught."""
    sim = shear_sim(tmp_path, free_flight=free_flight)
    assert sim.engine.lazy == free_flight
    sim.run(2500)
    x, v = sim.engine.positions(), sim.engine.velocities()
    x[5, 1] = sim.scene.y_hi + 0.01  # beyond the top flat wall
    sim.engine.load(x, v)
    x, v = sim.engine.positions(), sim.engine.velocities()  # as loaded (the free flight's grid)
    err = expect_stop(sim, "left the cell", 5)
    state, _ = read_state(err.saved)
    assert int(state["step"]) == 2500
    np.testing.assert_array_equal(state["x"], x)
    np.testing.assert_array_equal(state["v"], v)


def test_fast_sphere_outrunning_the_skin_stops(tmp_path):
    sim = box_sim(tmp_path)
    x, v = sim.engine.positions(), sim.engine.velocities()
    v[3] = [0.0, 0.0, 1.0e3]  # 0.12 d a step, more than skin/2
    sim.engine.load(x, v)
    expect_stop(sim, "skin", 3)


def test_large_overlap_stops(tmp_path):
    sim = box_sim(tmp_path)
    x, v = sim.engine.positions(), np.zeros((200, 3))
    x[1] = x[0] + [0.9, 0.0, 0.0]  # overlap 0.1 > max_overlap 0.05
    x[1] %= sim.scene.box[0]
    with pytest.raises(SimulationError) as info:
        sim.set_state(x, v)
    assert "overlap" in info.value.cause and info.value.sphere in (0, 1)


def test_overlap_bound_is_a_parameter(tmp_path):
    sim = box_sim(tmp_path, max_overlap=0.2)
    x = sim.engine.positions()
    x[1] = (x[0] + [0.9, 0.0, 0.0]) % sim.scene.box[0]
    sim.set_state(x, np.zeros((200, 3)))  # accepted: 0.1 < 0.2
    sim.run(10)


def test_neighbour_list_overflow_is_handled_and_exact(tmp_path):
    """Capacities far too small: the run grows them and gives the same trajectory bit for bit
    as a run that never overflowed (a skin of 0.1, so the first rows hold several pairs)."""
    ref = shear_sim(tmp_path / "ref", skin=0.1)
    ref.params.run.steps_per_launch = 50
    ref.run(400)
    small = shear_sim(tmp_path / "small", skin=0.1)
    small.params.run.steps_per_launch = 50
    # rebuild the engine with a tiny row capacity, then restart from the same initial state
    small.row_capacity = 1
    small.engine = small._new_engine(1)
    small.engine.load(small.scene.x, small.scene.v)
    small.engine.prime()
    assert small.engine.status[None] != 0  # the very first build overflows
    small.engine.status[None] = 0
    small._grow()  # what run() does on overflow (here: before the first step)
    small.engine.steps[None] = 0
    small.engine.prime()
    small.run(400)
    assert small.row_capacity > 1
    assert np.array_equal(small.engine.positions(), ref.engine.positions())
    assert np.array_equal(small.engine.velocities(), ref.engine.velocities())


@pytest.mark.slow
def test_overflow_during_run_is_handled(tmp_path):
    scene = {"kind": "box", "n": 300, "phi": 0.45, "seed": 1, "temperature": 1.0}
    run = {"skin": 0.1}  # the first build's rows are not empty
    sim = make_sim(scene, {"e": 0.9}, run, out=str(tmp_path))
    ref = make_sim(scene, {"e": 0.9}, run, out=str(tmp_path / "ref"))
    # squeeze the row capacity to just what the first build needed: a later build overflows
    need_row = int(sim.engine.nl.need_row[None])
    sim.row_capacity = need_row
    sim.engine = sim._new_engine(need_row)
    sim.engine.load(sim.scene.x, sim.scene.v)
    sim.engine.prime()
    sim.params.run.steps_per_launch = ref.params.run.steps_per_launch = 100
    seen = []  # what an observer reads as the step (the run loop's count) and the engine's own
    sim.attach(100, lambda s: seen.append((s.step, s.engine.step_count())))
    sim.run(3000)
    ref.run(3000)
    assert sim.overflows >= 1
    assert np.array_equal(sim.engine.positions(), ref.engine.positions())
    # across the regrown engines the observer saw every trigger, at the engine's true count
    assert seen == [(k, k) for k in range(100, 3001, 100)]
