"""The spatial sort of the spheres in memory (taichi_shear.ordering): invisible outside the engine
but for the order of the force sums.

Tolerance of the sorted-against-unsorted comparison: the two runs differ only in the order each
sphere's force terms are added.  With one or two terms that order does not matter (a + b = b + a
exactly), so in this cell the runs came out bit-identical; with three or more the sums differ by
rounding (~1e-16 relative a step), which over 1500 steps (0.18 d/V, a few collisions per sphere)
grows to far below the 1e-9 d asserted, while a sort that loses a contact (the list not
rebuilt, below) moved spheres by 0.045 d within the same steps."""

import numpy as np
import pytest
from conftest import make_params

from taichi_shear.io import read_state
from taichi_shear.ordering import AUTO_SORT_EVERY, AUTO_SORT_MIN_N
from taichi_shear.runner import resume_params, run_job
from taichi_shear.simulation import Simulation

CELL = {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "seed": 3, "init": "linear",
        "init_fluct": 0.1, "placement": "random", "psi": "pi/5"}
STEPS = 1500
ROUNDING = 1e-9  # d and V: see the module's docstring


def cell(sort_every: int, mode: str = "serial", threads: int = 1) -> Simulation:
    return Simulation(make_params(CELL, {"e": 0.7}, {"sort_every": sort_every, "mode": mode,
                                                     "threads": threads,
                                                     "team_watch": False}).validate())


@pytest.mark.parametrize("mode,threads", [("serial", 1), ("serial", 2), ("parallel", 1)])
def test_a_sorted_run_equals_the_unsorted_one_to_rounding(mode, threads):
    ref, srt = cell(0, mode, threads), cell(250, mode, threads)
    ref.run(STEPS)
    srt.run(STEPS)
    assert srt.engine.sorts == STEPS // 250 and not srt.engine.in_id_order  # it did reorder
    assert ref.engine.sorts == 0 and ref.engine.in_id_order
    assert np.max(np.abs(srt.engine.positions() - ref.engine.positions())) < ROUNDING
    assert np.max(np.abs(srt.engine.velocities() - ref.engine.velocities())) < ROUNDING
    np.testing.assert_allclose(srt.wall_impulse()[0], ref.wall_impulse()[0], rtol=1e-9)
    # the listed pairs come out as sphere ids: the same set as the unsorted run's
    a = {tuple(sorted(p)) for p in zip(*ref.engine.listed_pairs())}
    b = {tuple(sorted(p)) for p in zip(*srt.engine.listed_pairs())}
    touching = {p for p in a if np.linalg.norm(ref.engine.positions()[p[0]]
                                               - ref.engine.positions()[p[1]]) < 1.0}
    assert touching and touching <= b


def test_a_sort_that_forgets_the_list_is_caught(monkeypatch):
    """The comparison above can fail: sorting without rebuilding the list leaves it naming the
    wrong spheres, and the trajectory departs far beyond rounding."""
    ref, bad = cell(0), cell(250)
    monkeypatch.setattr(type(bad.engine), "rebuild", lambda self: None)
    ref.run(STEPS)
    bad.run(STEPS)
    assert bad.engine.sorts > 0
    assert np.max(np.abs(bad.engine.positions() - ref.engine.positions())) > 1e3 * ROUNDING


@pytest.mark.slow
def test_sorts_keep_a_resumed_run_bit_identical(tmp_path):
    """The checkpoint keeps the order in memory: a run split at step 600 (last sorted at 500)
    and resumed ends bit for bit as the whole run (both sort at the same steps)."""
    def params(out, steps):
        return make_params(CELL, {"e": 0.85}, {
            "steps": steps, "out": str(out), "sort_every": 250, "series_every": 200,
            "profile_every": 400, "sample_from": 0.25, "checkpoint_every": 600}).validate()

    run_job(params(tmp_path / "whole", 1200))
    run_job(params(tmp_path / "split", 600))
    ck, _ = read_state(str(tmp_path / "split" / "checkpoint.npz"))
    assert not np.array_equal(ck["order"], np.arange(CELL["n"]))
    p = resume_params(str(tmp_path / "split"))
    p.run.steps = 1200
    run_job(p.validate(), resume=str(tmp_path / "split"))
    a, _ = read_state(str(tmp_path / "whole" / "final_state.npz"))
    b, _ = read_state(str(tmp_path / "split" / "final_state.npz"))
    for k in ("x", "v", "acc"):
        assert np.array_equal(a[k], b[k]), k
    ta = np.load(tmp_path / "whole" / "timeseries.npz")
    tb = np.load(tmp_path / "split" / "timeseries.npz")
    for k in ("T", "p_bottom", "s_top", "trapped_bottom"):
        assert np.array_equal(ta[k], tb[k]), k


def test_auto_sorts_only_large_cells():
    small = make_params(CELL, {}, {}).validate()
    assert small.run.sort_every == -1 and small.resolved_sort_every() == 0
    big = make_params(dict(CELL, n=AUTO_SORT_MIN_N, lx=80.0, lz=40.0), {}, {}).validate()
    assert big.resolved_sort_every() == AUTO_SORT_EVERY
    fixed = make_params(CELL, {}, {"sort_every": 50}).validate()
    assert fixed.resolved_sort_every() == 50


def test_a_bad_sort_interval_names_the_parameter():
    from taichi_shear.params import ParameterError

    with pytest.raises(ParameterError, match="run.sort_every"):
        make_params(CELL, {}, {"sort_every": -2}).validate()
