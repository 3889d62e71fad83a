"""A finished run's engine (and its device sampler), set up again for the next run of the same
configuration (taichi_shear/reuse.py), runs exactly as a new one: the same trajectory bit for
bit, after a run at another e left every field of it changed.  A live run's engine is never
taken, and a patched kernel constant gets a new engine."""

import gc
import weakref

import numpy as np
import pytest
from conftest import make_params, make_sim

from taichi_shear import engine as E
from taichi_shear import reuse

CELL = {"n": 200, "lx": 8.0, "lz": 6.0, "h": 6.0, "init": "linear", "init_fluct": 0.1}
CASES = {
    "shear cell": (CELL, {}),
    "shear cell, parallel mode": (CELL, {"mode": "parallel"}),
    "simple shear (sliding box)": ({"kind": "simple_shear", "n": 300, "phi": 0.3,
                                    "shear_rate": 2.0, "init_fluct": 0.5}, {}),
}
STEPS = 1500


def trajectory(scene, run, e):
    sim = make_sim(scene, {"e": e}, {"sort_every": 500, **run})
    sim.run(STEPS)
    return sim, sim.engine.positions(), sim.engine.velocities()


@pytest.mark.parametrize("case", list(CASES))
def test_a_reused_engine_runs_bit_identical_to_a_new_one(case):
    scene, run = CASES[case]
    reuse.forget()  # the first engine is a new one
    sim, x_new, v_new = trajectory(scene, run, 0.7)
    first = weakref.ref(sim.engine)
    del sim
    gc.collect()
    # another e (other dt and dashpots) runs on it and leaves its fields changed
    sim, _, _ = trajectory(scene, run, 0.5)
    assert sim.engine is first()
    del sim
    gc.collect()
    sim, x, v = trajectory(scene, run, 0.7)
    assert sim.engine is first()
    assert np.array_equal(x, x_new) and np.array_equal(v, v_new)


def fields(engine) -> list:
    """Every field's values, in the order the engine made them (struct fields by member)."""
    out = []
    for _, f in engine._reuse["fields"]:
        got = f.to_numpy()
        out += [got[k] for k in sorted(got)] if isinstance(got, dict) else [got]
    return out


def test_a_reused_engine_holds_what_a_new_one_holds():
    """Right after set-up (before any step), every field of a reused engine equals a new
    engine's: the counters, buffers and scratch that the set-up does not write included."""
    scene, run = CASES["shear cell"]
    reuse.forget()
    sim = make_sim(scene, {"e": 0.7}, run)
    new = fields(sim.engine)
    sim.run(STEPS)  # every counter and buffer moves on
    del sim
    gc.collect()
    sim = make_sim(scene, {"e": 0.7}, run)
    assert sim.engine._reuse is not None and len(fields(sim.engine)) == len(new)
    for k, (a, b) in enumerate(zip(fields(sim.engine), new)):
        assert np.array_equal(a, b, equal_nan=True), f"field {k}: {sim.engine._reuse['fields'][k][0]}"


def test_a_live_engine_is_never_taken():
    scene, run = CASES["shear cell"]
    a = make_sim(scene, {"e": 0.7}, run)
    b = make_sim(scene, {"e": 0.7}, run)
    assert b.engine is not a.engine
    a.run(STEPS)
    b.run(STEPS)
    assert np.array_equal(a.engine.positions(), b.engine.positions())


def test_a_patched_kernel_constant_gets_a_new_engine(monkeypatch):
    scene, run = CASES["shear cell"]
    sim = make_sim(scene, {"e": 0.7}, run)
    first = weakref.ref(sim.engine)
    del sim
    gc.collect()
    monkeypatch.setattr(E, "QUIET_PATH", False)  # compiled in as a constant
    sim = make_sim(scene, {"e": 0.7}, run)
    assert sim.engine is not first() and sim.engine.quiet_path is False


def test_a_reused_device_sampler_measures_as_a_new_one(tmp_path):
    """Two jobs at e = 0.7 around one at e = 0.5, the second reusing the first's engine and
    device sampler: the same series and profiles."""
    from taichi_shear.runner import Job

    def job(e, out):
        p = make_params(CELL, {"e": e}, {"steps": 2000, "series_every": 100,
                                         "profile_every": 200, "checkpoint_every": 0,
                                         "out": str(out)})
        j = Job(p)
        j.run()
        got = (j.meas.series_arrays(), j.meas.results()["profile"])
        return j, got

    reuse.forget()
    j, first = job(0.7, tmp_path / "a")
    sampler, engine = weakref.ref(j.meas.dev), weakref.ref(j.sim.engine)
    del j
    gc.collect()
    j, _ = job(0.5, tmp_path / "b")
    del j
    gc.collect()
    j, again = job(0.7, tmp_path / "c")
    assert j.meas.dev is sampler() and j.sim.engine is engine()
    for a, b in zip(first, again):
        assert a.keys() == b.keys()
        for k in a:
            assert np.array_equal(np.asarray(a[k]), np.asarray(b[k]), equal_nan=True), k


def test_an_engine_whose_measurements_live_on_is_not_taken(tmp_path):
    """The measurements of a finished job keep its device sampler, which holds the engine:
    while they are alive the engine is not handed to another run."""
    from taichi_shear.runner import Job

    reuse.forget()
    p = make_params(CELL, {"e": 0.7}, {"steps": 400, "series_every": 100,
                                       "profile_every": 200, "checkpoint_every": 0,
                                       "out": str(tmp_path / "a")})
    j = Job(p)
    j.run()
    meas, first = j.meas, weakref.ref(j.sim.engine)
    del j
    gc.collect()
    sim = make_sim(CELL, {"e": 0.7})
    assert sim.engine is not first()
    del sim, meas
    gc.collect()
    assert make_sim(CELL, {"e": 0.7}).engine is first()
