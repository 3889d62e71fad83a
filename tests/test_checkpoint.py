"""Checkpoints: a run split by a checkpoint and resumed ends bit-identical to the same run
uninterrupted; SIGTERM writes a checkpoint; SIGKILL leaves the last checkpoint intact; the
measurements agree with the walls."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import make_params

from taichi_shear.io import read_state
from taichi_shear.runner import CHECKPOINT, Job, resume_params, run_job

SMALL = {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "seed": 3, "init": "linear",
         "init_fluct": 0.1}
RUN = {"series_every": 250, "profile_every": 500, "sample_from": 0.25, "checkpoint_every": 1000}


def params(out, steps, **run):
    p = make_params(SMALL, {"e": 0.85}, {**RUN, "steps": steps, "out": str(out), **run})
    return p.validate()


def test_resumed_run_is_bit_identical(tmp_path):
    # history rows every 3 profile samples (1500 steps): the split at 2000 falls mid-window
    whole = run_job(params(tmp_path / "whole", 4000, history_window=3))
    run_job(params(tmp_path / "split", 2000, sample_from=0.5, history_window=3))  # checkpoint
    p = resume_params(str(tmp_path / "split"))
    p.run.steps = 4000
    p.validate()
    resumed = run_job(p, resume=str(tmp_path / "split"))
    assert resumed["step"] == whole["step"] == 4000
    a, _ = read_state(str(tmp_path / "whole" / "final_state.npz"))
    b, _ = read_state(str(tmp_path / "split" / "final_state.npz"))
    assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["v"], b["v"])
    assert np.array_equal(a["acc"], b["acc"])
    ta = np.load(tmp_path / "whole" / "timeseries.npz")
    tb = np.load(tmp_path / "split" / "timeseries.npz")
    for k in ("step", "T", "p_bottom", "s_top"):
        assert np.array_equal(ta[k], tb[k]), k
    # the profile history goes on across the checkpoint as if never split (the open window's
    # sums travel in the checkpoint)
    ha, hb = np.load(tmp_path / "whole" / "history.npz"), np.load(tmp_path / "split" / "history.npz")
    assert list(ha["step"]) == [1500, 3000] and list(ha["samples"]) == [3, 3]
    for k in ("step", "samples", "slip_bottom", "nu_core", "nu", "u", "s"):
        assert np.array_equal(ha[k], hb[k]), k


def test_sigterm_writes_a_checkpoint_and_the_run_resumes(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "taichi_shear.cli", "run", "--n", "412", "--lx", "10",
           "--lz", "6", "--h", "8", "--steps", "100000000", "--checkpoint_every", "0",
           "--out", str(out), "--progress", "false"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # the run is stepping once its live status is written (after set-up and compilation, which
    # take from seconds to a minute depending on the machine's load)
    deadline = time.time() + 180
    while not (out / "live.json").exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    time.sleep(1.0)
    assert proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "checkpoint written" in err and "--resume" in err
    state, meta = read_state(str(out / CHECKPOINT))
    assert 0 < int(state["step"]) < 100000000
    p = resume_params(str(out))
    assert p.scene.n == 412 and p.run.out == str(out)


def test_sigkill_keeps_the_last_checkpoint_whole(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "taichi_shear.cli", "run", "--n", "412", "--lx", "10",
           "--lz", "6", "--h", "8", "--steps", "100000000", "--checkpoint_every", "500",
           "--series_every", "250", "--profile_every", "500", "--out", str(out),
           "--progress", "false"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not (out / CHECKPOINT).exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(2.0)  # several more checkpoints get written meanwhile
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    state, meta = read_state(str(out / CHECKPOINT))  # complete and readable
    assert int(state["step"]) % 500 == 0 and int(state["step"]) > 0
    assert np.all(np.isfinite(state["x"]))
    # what was lost is at most one checkpoint interval: the file names the last step written
    assert meta["step"] == int(state["step"])


def test_slice_stresses_agree_with_the_walls(tmp_path):
    """Steady-ish sheared cell: the slice-averaged normal and shear stresses equal the forces
    per area on the walls within three combined standard errors (momentum balance: both are
    uniform across the gap in a steady plane shear)."""
    p = params(tmp_path / "s", 40000, sample_from=0.5, checkpoint_every=0)
    job = Job(p)
    job.run()
    res = job.meas.results()
    prof = res["profile"]
    inner = slice(2, -2)  # away from the walls' gaps
    for slice_key, wall_keys in (("sigma_yy", ("p_bottom", "p_top")),
                                 ("s", ("s_bottom", "s_top"))):
        slice_mean = prof[slice_key][inner].mean()
        slice_err = np.sqrt(np.sum(prof[slice_key + "_err"][inner] ** 2)) / len(
            prof[slice_key][inner])
        for wk in wall_keys:
            combined = np.hypot(slice_err, res[wk + "_err"])
            assert abs(slice_mean - res[wk]) < 3 * combined + 1e-12, (slice_key, wk)
        assert res[wall_keys[0]] > 0
    # the two walls carry the same stress (momentum balance) within their errors
    assert abs(res["p_bottom"] - res["p_top"]) < 3 * np.hypot(res["p_bottom_err"], res["p_top_err"])


def test_until_steady_mode(tmp_path):
    # history rows every 1000 steps: enough of them in a window of half the run to judge the
    # slip and core drifts as well as T's
    p = params(tmp_path / "u", 60000, until_steady=True, steady_window=2.0,
               average_steps=4000, checkpoint_every=0, history_window=2)
    job = Job(p)
    summary = job.run()
    m = summary["measurements"]
    assert m["steady_step"] is not None and m["samples"] >= 8
    assert m["average_from_step"] >= m["steady_step"]
    assert summary["step"] == m["average_from_step"] + 4000
    assert os.path.exists(tmp_path / "u" / "profile.csv")


def test_until_steady_never_steady_averages_the_last_steps(tmp_path):
    """A window longer than the run can never hold: the run stops at run.steps, averages its
    last run.average_steps steps and reports steady_step = None."""
    p = params(tmp_path / "n", 12000, until_steady=True, steady_window=1e6,
               average_steps=4000, checkpoint_every=0)
    summary = Job(p).run()
    m = summary["measurements"]
    assert m["steady_step"] is None
    assert summary["step"] == 12000
    assert m["average_from_step"] == 8000 and m["samples"] >= 2


@pytest.mark.slow
def test_resume_that_would_end_before_the_averaging_is_refused(tmp_path):
    """A fixed-length run stopped before its averaging began, resumed with a run.steps that ends
    before that step, would write no profile at all: refused at once, naming run.steps and the
    step the averaging starts at; a run.steps past it resumes."""
    from conftest import make_params

    from taichi_shear.params import ParameterError
    from taichi_shear.runner import Job, resume_params
    from taichi_shear.simulation import RunInterrupted

    out = str(tmp_path / "run")
    p = make_params({"n": 300, "lx": 8.0, "lz": 6.0, "h": 6.0, "seed": 2}, {"e": 0.8},
                    {"steps": 4000, "sample_from": 0.5, "series_every": 250,
                     "profile_every": 500, "checkpoint_every": 1000, "out": out}).validate()
    job = Job(p)

    def stop(sim):
        if sim.step == 1500:
            sim.stop_requested = "SIGINT"

    job.sim.attach(500, stop)
    with pytest.raises(RunInterrupted):  # stopped with a checkpoint at step 1500
        job.run()
    q = resume_params(out)
    q.run.steps = 1800  # past the checkpoint (step 1500), before the averaging (step 2000)
    with pytest.raises(ParameterError, match=r"run.steps = 1800.*from step 2000"):
        Job(q.validate(), resume=out)
    q.run.steps = 2500
    assert Job(q.validate(), resume=out).run()["measurements"]["samples"] == 2
