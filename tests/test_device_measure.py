"""The measurements taken on the device (taichi_shear.device_measure) against the NumPy
estimators of taichi_shear.measure, on the same run at the same steps.

Tolerances: the device sums the same terms in another order (and the slab temperature in two
passes where NumPy takes one), so the values agree to rounding: 1e-12 relative for the
temperature (about 3132 terms of similar size; 1e-16 each), 1e-12 of each field's largest
value for the profiles (stress sums of terms of both signs).  The wall stresses read the same
wall sums and the trapped counts are integers: those are equal exactly."""

import numpy as np
import pytest
from conftest import make_params

from taichi_shear.observers import PROFILE_FIELDS, Measurements
from taichi_shear.simulation import Simulation

CELL = {"n": 300, "lx": 8.0, "lz": 6.0, "h": 6.0, "seed": 2, "init": "linear",
        "init_fluct": 0.3, "placement": "random"}  # spheres come and go at the walls at once
OPTIONS = {"nslices": 8, "series_every": 250, "profile_every": 500, "average_from": 1000,
           "trap_depth": 0.9, "history_every": 1000}


def pair(sim):
    """A device observer and a NumPy one on the same run."""
    return (Measurements(sim, **OPTIONS), Measurements(sim, **OPTIONS, device=False))


def assert_agree(dev: Measurements, ref: Measurements) -> None:
    a, b = dev.results(), ref.results()
    assert a["samples"] == b["samples"] > 0
    for k in ("p_bottom", "p_top", "s_bottom", "s_top", "trapped_bottom", "trapped_top",
              "step"):
        np.testing.assert_array_equal(a["series"][k], b["series"][k])
    np.testing.assert_allclose(a["series"]["T"], b["series"]["T"], rtol=1e-12)
    for k in PROFILE_FIELDS:
        scale = np.nanmax(np.abs(b["profile"][k]))
        np.testing.assert_allclose(a["profile"][k], b["profile"][k], rtol=0, atol=1e-12 * scale)
    assert a["residence_steps"] == b["residence_steps"]
    ha, hb = dev.history_arrays(), ref.history_arrays()
    assert list(ha["step"]) == list(hb["step"]) and len(ha["step"]) > 0
    for k in PROFILE_FIELDS + ("slip_bottom", "slip_top", "nu_core"):
        scale = np.nanmax(np.abs(hb[k]))
        np.testing.assert_allclose(ha[k], hb[k], rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("mode", ["serial", "parallel"])
def test_device_measurements_equal_the_numpy_estimators(mode):
    """Both stepping modes (serial: one thread; parallel: the GPU path's atomic sums, here on
    the CPU), across more samples than one buffer holds (the rows are copied out in turns)."""
    sim = Simulation(make_params(CELL, {"e": 0.8}, {"mode": mode}).validate())
    dev, ref = pair(sim)
    dev.dev.capacity = 5  # copy out every 5 rows: 25 samples cross several refills
    sim.advance(6000)
    assert_agree(dev, ref)
    assert dev.results()["residence_steps"]["finished"] > 0  # the trapping code ran


def test_device_measurements_follow_the_spheres_sorts():
    """The engine re-sorts its spheres in memory every 700 steps (ordering.SphereOrder): the
    device's per-sphere trapping clocks follow them, so the residences stay exact."""
    sim = Simulation(make_params(CELL, {"e": 0.8}, {"sort_every": 700}).validate())
    dev, ref = pair(sim)
    sim.advance(6000)
    assert sim.engine.sorts == 9 and not sim.engine.in_id_order
    assert_agree(dev, ref)
    assert dev.results()["residence_steps"]["finished"] > 0


@pytest.mark.slow
def test_device_measurements_follow_a_regrown_engine(tmp_path):
    """A neighbour list that overflows mid-run moves the run to a new engine: the device
    observer copies out its rows, carries its trapping state over and measures on the new
    engine, still equal to the NumPy estimators."""
    sim = Simulation(make_params(CELL, {"e": 0.8}, {"skin": 0.3})
                     .validate(), out=str(tmp_path))
    need_row = int(sim.engine.nl.need_row[None])  # squeeze the rows: a later build overflows
    sim.row_capacity = need_row
    sim.engine = sim._new_engine(need_row)
    sim.engine.load(sim.scene.x, sim.scene.v)
    sim.engine.prime()
    dev, ref = pair(sim)
    first = dev.dev
    sim.params.run.steps_per_launch = 250
    sim.run(6000)
    assert sim.overflows >= 1 and dev.dev is not first
    assert_agree(dev, ref)


def test_device_state_round_trips_through_a_checkpoint():
    """The observer's state (the device's trapping clocks included) restored into a fresh
    observer gives the same results as the one it came from."""
    sim = Simulation(make_params(CELL, {"e": 0.8}, {}).validate())
    dev = Measurements(sim, **OPTIONS)
    sim.advance(3000)
    st = dev.state()
    again = Measurements(sim, **OPTIONS)  # attached from here on, beside dev
    again.load_state(st)
    sim.advance(3000)
    a, b = dev.results(), again.results()
    assert a["residence_steps"] == b["residence_steps"]
    for k in ("T", "p_bottom", "trapped_top"):
        np.testing.assert_array_equal(a["series"][k], b["series"][k])
    np.testing.assert_array_equal(a["profile"]["s"], b["profile"]["s"])


def test_device_check_agrees_on_the_cpu():
    """The prepared GPU check (bench --device-check) run on the CPU backend: the parallel mode
    (the GPU path) against the serial reference from the same state, bit for bit on the CPU
    (both modes sum each sphere's forces in the same order)."""
    from taichi_shear.device_bench import agreement

    a = agreement("cpu", steps=2000)  # by then both walls carry load
    assert a["ok"] and a["max_dx"] == 0.0 and a["max_dv"] == 0.0
    assert a["ref"]["T"] > 0 and a["ref"]["p_bottom"] > 0 and a["ref"]["p_top"] > 0


class _OwnLaunches(Measurements):
    """Device measurements that never let the engine's launch fill a row."""

    def launch_sampler(self, sim):
        return None


def test_rows_filled_in_the_free_flights_launch_equal_the_samplers_own():
    """With the free flight, a launch that ends where a sample is due fills the row itself, at
    the end of its own kernel: the rows (the trapping clocks across the engine's sorts and the
    buffer's refills included) equal bit for bit those the sampler's own launches fill."""
    runs = []
    for cls in (Measurements, _OwnLaunches):
        sim = Simulation(make_params(CELL, {"e": 0.8}, {"sort_every": 700}).validate())
        assert sim.engine.lazy
        m = cls(sim, **OPTIONS)
        m.dev.capacity = 5
        sim.advance(6000)
        runs.append(m)
    fused, own = runs
    assert fused.launch_rows == 6000 // OPTIONS["series_every"] and own.launch_rows == 0
    a, b = fused.results(), own.results()
    assert a["samples"] == b["samples"] > 0
    assert a["residence_steps"] == b["residence_steps"]
    assert a["residence_steps"]["finished"] > 0
    for k in a["series"]:
        np.testing.assert_array_equal(a["series"][k], b["series"][k])
    for k in PROFILE_FIELDS:
        np.testing.assert_array_equal(a["profile"][k], b["profile"][k])
    ha, hb = fused.history_arrays(), own.history_arrays()
    for k in PROFILE_FIELDS:
        np.testing.assert_array_equal(ha[k], hb[k])


def test_the_steady_test_reads_the_waiting_rows_without_a_copy_out():
    """The steady test after every chunk reads the device's waiting rows' temperatures one by
    one and keeps the recorded series as arrays: it copies nothing out, and it finds what the
    test on the whole copied-out series finds, chunk by chunk, on a twin run."""
    from taichi_shear.measure import steady_index

    runs = [Simulation(make_params(CELL, {"e": 0.8}, {}).validate()) for _ in range(2)]
    live, ref = (Measurements(sim, **OPTIONS) for sim in runs)
    window, tol = 8 * OPTIONS["series_every"], 0.3
    found = []
    for chunk in range(30):
        for sim in runs:
            sim.advance(OPTIONS["series_every"])
        got = live.steady_step(window, tol, None, -1, 0.5)
        assert len(live.pending) == chunk + 1  # every row still waiting on the device
        s = ref.series_arrays()
        k = steady_index(s["T"], 8, tol, None, 0, 0.5)
        assert got == (None if k is None else int(s["step"][k]))
        found.append(got)
    assert found[0] is None and any(f is not None for f in found), found


def test_a_launch_that_stops_short_fills_no_row():
    """The free flight's launch fills the row it was asked for only when it completed its
    steps with no guard fired: a launch that a sphere beyond the top wall stops at its first
    step leaves the device's row counter where it was, while a completed launch before it
    moved the counter by one row."""
    from taichi_shear.engine import OK, SAMPLE_PROFILE

    sim = Simulation(make_params(CELL, {"e": 0.8}, {}).validate())
    assert sim.engine.lazy
    m = Measurements(sim, **OPTIONS)
    sim.advance(500)
    m.sync()
    dev, eng = m.dev, sim.engine
    rows = int(dev.next_row[None])
    dev.prepare_row()
    assert eng.advance(250, SAMPLE_PROFILE, dev) == 250 and eng.launch_status == OK
    dev.row_filled()
    assert int(dev.next_row[None]) == rows + 1
    x, v = eng.positions(), eng.velocities()
    x[5, 1] = sim.scene.y_hi + 0.01
    eng.load(x, v)
    dev.prepare_row()
    assert eng.advance(250, SAMPLE_PROFILE, dev) < 250 and eng.launch_status != OK
    assert int(dev.next_row[None]) == rows + 1
