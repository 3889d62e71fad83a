"""The sweep on Dask: a LocalCluster of 2 workers, skipping finished cases, resuming stopped
ones, surviving a killed worker, Ctrl-C, failing cases, changed cases, and the SLURM script."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from taichi_shear.io import read_state
from taichi_shear.params import ParameterError
from taichi_shear.sweep import case_state, load_sweep

SWEEP = """
results = "{results}"
[base]
scene = {{ n = 300, lx = 8.0, lz = 6.0, h = 6.0, init = "linear", init_fluct = 0.1 }}
[base.run]
steps = {steps}
figures = false
series_every = 500
profile_every = 500
sample_from = 0.5
checkpoint_every = {ckpt}
[[case]]
name = "e0.7"
contact = {{ e = 0.7 }}
[[case]]
name = "e0.9"
contact = {{ e = 0.9 }}
[[case]]
name = "e0.8_pi3"
contact = {{ e = 0.8 }}
scene = {{ psi = "pi/3" }}
"""

BLOWS_UP = """
[[case]]
name = "blows_up"
contact = { e = 0.8 }
run = { max_overlap = 1e-5 }
"""


def write(tmp_path, steps, ckpt=1000, extra=""):
    f = tmp_path / "sweep.toml"
    f.write_text(SWEEP.format(results=tmp_path / "res", steps=steps, ckpt=ckpt) + extra)
    return str(f)


def sweep(path, *args, timeout=600):
    return subprocess.run([sys.executable, "-m", "taichi_shear.cli", "sweep", path, *args],
                          capture_output=True, text=True, timeout=timeout)


def index(tmp_path):
    return {r["name"]: r for r in json.loads((tmp_path / "res" / "index.json").read_text())}


def wait_for(path, timeout=180):
    deadline = time.time() + timeout
    while time.time() < deadline and not os.path.exists(path):
        time.sleep(0.05)
    assert os.path.exists(path), f"{path} did not appear in {timeout} s"


def test_sweep_runs_skips_indexes_and_reports_a_failing_case(tmp_path):
    path = write(tmp_path, 3000, extra=BLOWS_UP)
    results, cases, cluster = load_sweep(path)
    assert [n for n, _ in cases] == ["e0.7", "e0.9", "e0.8_pi3", "blows_up"] and cluster == {}
    assert cases[2][1].scene.psi == pytest.approx(3.14159265 / 3) and cases[2][1].scene.n == 300
    r = sweep(path, "--jobs", "2")
    assert r.returncode == 1, r.stdout + r.stderr  # one case failed
    rows = index(tmp_path)
    assert [rows[n]["state"] for n in ("e0.7", "e0.9", "e0.8_pi3")] == ["done"] * 3
    assert all(rows[n]["step"] == 3000 and rows[n]["p_bottom"] > 0 and rows[n]["attempts"] == 1
               for n in ("e0.7", "e0.9", "e0.8_pi3"))
    assert len({rows[n]["params_hash"] for n in rows}) == 4
    assert rows["blows_up"]["state"] == "failed" and "max_overlap" in rows["blows_up"]["reason"]
    assert (tmp_path / "res" / "index.csv").read_text().startswith("name,state,attempts,step")
    from taichi_shear.params import load_toml

    case = load_toml(str(tmp_path / "res" / "e0.8_pi3" / "case.toml")).validate()
    assert case.to_dict() == dict(cases)["e0.8_pi3"].to_dict()  # one TOML per case
    again = sweep(path, "--only", "e0.7,e0.9,e0.8_pi3")
    assert again.returncode == 0 and "3 done" in again.stdout
    assert "submitted" not in again.stdout  # nothing to run: no cluster started


@pytest.mark.slow
def test_a_killed_worker_resumes_its_case_bit_identical(tmp_path):
    """Two cases with the same parameters on two workers; the worker of one is SIGKILLed after
    its first checkpoint: the case goes on from that checkpoint on a worker and ends with the
    same state, bit for bit, as the case nobody touched."""
    f = tmp_path / "sweep.toml"
    f.write_text(SWEEP.format(results=tmp_path / "res", steps=120000, ckpt=10000)
                 .split("[[case]]")[0] + '[[case]]\nname = "a"\n[[case]]\nname = "b"\n')
    proc = subprocess.Popen([sys.executable, "-m", "taichi_shear.cli", "sweep", str(f),
                             "--jobs", "2"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    res = tmp_path / "res"
    wait_for(res / "a" / "checkpoint.npz")
    pid = json.loads((res / "a" / "worker.json").read_text())["pid"]
    os.kill(pid, signal.SIGKILL)
    out, _ = proc.communicate(timeout=400)
    assert proc.returncode == 0, out
    rows = index(tmp_path)
    assert rows["a"]["state"] == rows["b"]["state"] == "done"
    assert rows["a"]["attempts"] == 2 and rows["b"]["attempts"] == 1
    assert "attempt 2 (resumable)" in (res / "a" / "run.log").read_text()
    sa, _ = read_state(str(res / "a" / "final_state.npz"))
    sb, _ = read_state(str(res / "b" / "final_state.npz"))
    assert int(sa["step"]) == int(sb["step"]) == 120000
    np.testing.assert_array_equal(sa["x"], sb["x"])
    np.testing.assert_array_equal(sa["v"], sb["v"])
    assert rows["a"]["T"] == rows["b"]["T"]  # the measurements resumed too


@pytest.mark.slow
def test_ctrl_c_stops_every_run_with_a_checkpoint_and_a_rerun_finishes(tmp_path):
    """SIGINT to the whole process group, as a terminal's Ctrl-C sends it."""
    path = write(tmp_path, 400000, ckpt=2000)
    # averaging from step 20,000, so that the shorter rerun below still averages (a rerun
    # that would end before the averaging starts is refused: tests/test_checkpoint.py)
    text = open(path).read()
    assert "sample_from = 0.5" in text
    open(path, "w").write(text.replace("sample_from = 0.5", "sample_from = 0.05"))
    proc = subprocess.Popen([sys.executable, "-m", "taichi_shear.cli", "sweep", path, "--jobs",
                             "2"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            process_group=0)
    res = tmp_path / "res"
    wait_for(res / "e0.7" / "checkpoint.npz")
    wait_for(res / "e0.9" / "checkpoint.npz")
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 130, out
    rows = index(tmp_path)
    assert rows["e0.7"]["state"] == rows["e0.9"]["state"] == "stopped", out
    assert rows["e0.8_pi3"]["state"] in ("stopped", "new")
    _, cases, _ = load_sweep(path)
    states = {n: case_state(p) for n, p in cases}
    assert states["e0.7"] == states["e0.9"] == "resumable"
    logs = (res / "e0.7" / "run.log").read_text()
    assert "stopped at step" in logs
    # the rerun picks up where it left, with fewer steps to go
    text = open(path).read().replace("steps = 400000", "steps = 30000")
    open(path, "w").write(text)
    stopped_at = read_state(str(res / "e0.7" / "checkpoint.npz"), meta_only=True)[1]["step"]
    assert 0 < stopped_at < 400000
    r = sweep(path, "--only", "e0.7", "--jobs", "1")
    assert r.returncode == 0, r.stdout + r.stderr
    row = index(tmp_path)["e0.7"]
    assert row["state"] == "done" and row["step"] == max(30000, stopped_at)
    summary = json.loads((res / "e0.7" / "summary.json").read_text())
    assert summary["measurements"]["samples"] > 0  # the profile was averaged


@pytest.mark.slow
def test_a_changed_case_is_refused_then_restarted_on_request(tmp_path):
    path = write(tmp_path, 1000)
    assert sweep(path, "--only", "e0.7").returncode == 0
    text = open(path).read().replace("e = 0.7 }", "e = 0.75 }")
    open(path, "w").write(text)
    r = sweep(path, "--only", "e0.7")
    assert r.returncode == 2 and "contact.e: folder 0.7, case 0.75" in r.stderr
    summary = json.loads((tmp_path / "res" / "e0.7" / "summary.json").read_text())
    assert summary["params"]["contact"]["e"] == 0.7  # never relabelled
    r = sweep(path, "--only", "e0.7", "--restart-changed")
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "res" / "e0.7.old-1" / "summary.json").exists()
    summary = json.loads((tmp_path / "res" / "e0.7" / "summary.json").read_text())
    assert summary["params"]["contact"]["e"] == 0.75


@pytest.mark.parametrize("text, match", [
    ('[base]\nscene = { n = 300 }\n[[case]]\nname = "a"\ncontact = { e = 2.0 }\n', "contact.e"),
    ('[[case]]\nname = "a"\n[[case]]\nname = "a"\n', "unique"),
    ('[[case]]\nname = ".."\n', "not allowed"),
    ('[[case]]\nname = "."\n', "not allowed"),
    ('[[case]]\nname = "a/b"\n', "not allowed"),
    ('[[case]]\nname = "a\\u0000b"\n', "not allowed"),
    ('[[case]]\nname = 5\n', "not allowed"),
    ('[[case]]\nname = "a"\ncontact = 5\n', "must be a table"),
    ('[base]\ncontcat = { e = 0.95 }\n[[case]]\nname = "a"\n', r"\[base\] has unknown keys \['contcat'\]"),
    ('[[case]]\nname = "a"\ncontact = { e = 0.5\n', "not valid TOML"),
    ('[cluster]\nkind = "k8s"\n[[case]]\nname = "a"\n', "cluster.kind"),
    ('[cluster]\nkind = "local"\ncores = 4\n[[case]]\nname = "a"\n', "cluster.cores"),
    ('[cluster]\nkind = "scheduler"\n[[case]]\nname = "a"\n', "cluster.address"),
])
def test_bad_sweep_files(tmp_path, text, match):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ParameterError, match=match):
        load_sweep(str(f))


def test_only_runs_the_named_cases_and_steady_runs_count_as_done(tmp_path):
    path = write(tmp_path, 3000)
    text = open(path).read().replace("sample_from = 0.5",
                                     "until_steady = true\nsteady_window = 0.5\n"
                                     "average_steps = 1000")
    open(path, "w").write(text)
    r = sweep(path, "--only", "e0.9")
    assert r.returncode == 0, r.stdout + r.stderr
    rows = index(tmp_path)
    assert set(rows) == {"e0.7", "e0.9", "e0.8_pi3"}  # the index lists every case
    assert rows["e0.9"]["state"] == "done" and rows["e0.7"]["state"] == "new"
    # an until-steady run may end before run.steps; it is still finished, not resumable
    _, cases, _ = load_sweep(path)
    assert case_state(dict(cases)["e0.9"]) == "done"
    bad = sweep(path, "--only", "nope")
    assert bad.returncode == 2 and "nope" in bad.stderr
    bad = sweep(path, "--jobs", "0")
    assert bad.returncode == 2 and "--jobs" in bad.stderr


def test_slurm_job_script_is_generated(tmp_path):
    pytest.importorskip("dask_jobqueue", reason="dask-jobqueue (the 'cluster' extra) is absent")
    path = write(tmp_path, 1000, extra='[cluster]\nkind = "slurm"\ncores = 16\nmemory = "32GB"\n'
                                       'walltime = "12:00:00"\nqueue = "compute"\njobs = 3\n')
    text = open(path).read().replace("sample_from = 0.5", "sample_from = 0.5\nthreads = 2")
    open(path, "w").write(text)
    r = sweep(path, "--show-job-script")
    assert r.returncode == 0, r.stderr
    script = r.stdout
    assert "#SBATCH" in script and "#SBATCH -p compute" in script
    assert "#SBATCH -t 12:00:00" in script and "--cpus-per-task=16" in script
    assert "--nworkers 8" in script  # 16 cores, 2 a case: 8 single-task worker processes
    assert "--resources process=1,cores=2" in script
    assert not (tmp_path / "res").exists()  # nothing was run or written


def test_the_slurm_example_file_is_valid():
    pytest.importorskip("dask_jobqueue", reason="dask-jobqueue (the 'cluster' extra) is absent")
    path = os.path.join(os.path.dirname(__file__), "..", "examples", "sweep_slurm.toml")
    _, cases, cluster = load_sweep(path)
    assert cluster["kind"] == "slurm" and len(cases) == 3
    r = sweep(path, "--show-job-script")
    assert r.returncode == 0 and "--nworkers 16" in r.stdout and "--nthreads 1" in r.stdout


@pytest.mark.slow
def test_a_killed_sweep_takes_its_runs_with_it_and_the_rerun_reports_it(tmp_path):
    path = write(tmp_path, 4000000, ckpt=2000)
    # averaging from step 4,000, so that the rerun's 6,000 steps still average (a rerun that
    # would end before the averaging starts is refused: tests/test_checkpoint.py)
    text = open(path).read()
    open(path, "w").write(text.replace("sample_from = 0.5", "sample_from = 0.001"))
    proc = subprocess.Popen([sys.executable, "-m", "taichi_shear.cli", "sweep", path, "--jobs",
                             "2", "--only", "e0.7,e0.9"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    res = tmp_path / "res"
    wait_for(res / "e0.7" / "checkpoint.npz")
    wait_for(res / "e0.9" / "checkpoint.npz")
    pids = [json.loads((res / n / "worker.json").read_text())["pid"] for n in ("e0.7", "e0.9")]
    proc.kill()
    proc.communicate(timeout=60)

    def alive(pid):
        try:
            os.kill(pid, 0)
            return True
        except ProcessLookupError:
            return False

    deadline = time.time() + 60
    while any(alive(p) for p in pids) and time.time() < deadline:
        time.sleep(0.2)
    assert not any(alive(p) for p in pids)  # no run goes on orphaned
    text = open(path).read().replace("steps = 4000000", "steps = 6000")
    open(path, "w").write(text)
    r = sweep(path, "--only", "e0.7", "--jobs", "1")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "previous sweep" in r.stdout and "was killed" in r.stdout


REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMMITTED = ["examples/paper/sweep.toml", "examples/simple_shear/sweep.toml",
             "examples/dashpot/sweep.toml", "examples/dashpot/sweep_free_flight.toml",
             "examples/long_time/sweep.toml", "examples/wall_contact/sweep.toml",
             "examples/random_start/sweep.toml"]


@pytest.mark.parametrize("path", COMMITTED)
def test_a_sweep_file_states_the_parameters_its_committed_results_were_made_with(path,
                                                                                   monkeypatch):
    """Every case of a sweep file whose run is committed (its summary.json in the repository)
    reads "done": the file pins the settings of then where a default changed since, so the sweep
    never calls those results stale, nor reruns them, and a reader of the file sees what ran."""
    monkeypatch.chdir(REPO)
    from taichi_shear.sweep import case_status

    _, cases, _ = load_sweep(path)
    checked = 0
    for name, p in cases:
        if not os.path.exists(os.path.join(p.run.out, "summary.json")):
            continue  # a case not run, or not finished, when the results were committed
        state, why = case_status(p)
        assert state == "done", f"{path} case {name}: {state} ({why})"
        checked += 1
    assert checked > 0, f"{path}: no committed case found under its results folder"


@pytest.mark.slow
def test_ctrl_c_after_a_worker_restart_still_stops_its_run_with_a_checkpoint(tmp_path):
    """A worker the nanny restarted after a crash ignores SIGINT like the first one: Ctrl-C
    to the process group stops its run with a checkpoint instead of killing it."""
    f = tmp_path / "sweep.toml"
    f.write_text(SWEEP.format(results=tmp_path / "res", steps=10**8, ckpt=5000)
                 .split("[[case]]")[0] + '[[case]]\nname = "a"\n')
    proc = subprocess.Popen([sys.executable, "-m", "taichi_shear.cli", "sweep", str(f),
                             "--jobs", "1"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, process_group=0)
    res = tmp_path / "res" / "a"
    wait_for(res / "checkpoint.npz")
    first = json.loads((res / "worker.json").read_text())["pid"]
    os.kill(first, signal.SIGKILL)
    deadline = time.time() + 180
    while time.time() < deadline:
        info = json.loads((res / "worker.json").read_text())
        if info["pid"] != first and "attempt 2" in (res / "run.log").read_text():
            break
        time.sleep(0.1)
    else:
        proc.kill()
        pytest.fail("the case did not start again on a restarted worker")
    step0 = read_state(str(res / "checkpoint.npz"), meta_only=True)[1]["step"]
    while read_state(str(res / "checkpoint.npz"), meta_only=True)[1]["step"] == step0:
        assert time.time() < deadline, "the restarted run wrote no checkpoint"
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 130, out
    assert "KeyboardInterrupt" not in out, out
    assert index(tmp_path)["a"]["state"] == "stopped", out
    log = (res / "run.log").read_text()
    assert log.rstrip().splitlines()[-1].split(" ", 2)[2].startswith("stopped at step"), log
