"""The sweep runner: parallel runs, skipping finished ones, resuming stopped ones, an index."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from taichi_shear.params import ParameterError
from taichi_shear.sweep import case_state, command, load_sweep

SWEEP = """
results = "{results}"
[base]
scene = {{ n = 300, lx = 8.0, lz = 6.0, h = 6.0, init = "linear", init_fluct = 0.1 }}
[base.run]
steps = {steps}
series_every = 500
profile_every = 500
sample_from = 0.5
checkpoint_every = 1000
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


def write(tmp_path, steps):
    f = tmp_path / "sweep.toml"
    f.write_text(SWEEP.format(results=tmp_path / "res", steps=steps))
    return str(f)


def sweep(path, *args, timeout=600):
    return subprocess.run([sys.executable, "-m", "taichi_shear.cli", "sweep", path, *args],
                          capture_output=True, text=True, timeout=timeout)


def test_sweep_runs_skips_and_indexes(tmp_path):
    path = write(tmp_path, 3000)
    results, cases = load_sweep(path)
    assert [n for n, _ in cases] == ["e0.7", "e0.9", "e0.8_pi3"]
    assert cases[2][1].scene.psi == pytest.approx(3.14159265 / 3) and cases[2][1].scene.n == 300
    r = sweep(path, "--jobs", "2")
    assert r.returncode == 0, r.stdout + r.stderr
    rows = json.loads((tmp_path / "res" / "index.json").read_text())
    assert [row["state"] for row in rows] == ["done"] * 3
    assert all(row["step"] == 3000 and row["p_bottom"] > 0 for row in rows)
    assert (tmp_path / "res" / "index.csv").read_text().startswith("name,state,step")
    again = sweep(path)
    assert "3 done" in again.stdout and "started" not in again.stdout


def test_stopped_sweep_resumes(tmp_path):
    path = write(tmp_path, 400000)
    proc = subprocess.Popen([sys.executable, "-m", "taichi_shear.cli", "sweep", path, "--jobs",
                             "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    res = tmp_path / "res"
    while time.time() < deadline and not (res / "e0.7" / "checkpoint.npz").exists():
        time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=180)
    assert "stopped" in out
    _, cases = load_sweep(path)
    states = {n: case_state(p) for n, p in cases}
    assert states["e0.7"] == "resumable" and states["e0.8_pi3"] == "new"
    cmd = command(dict(cases)["e0.7"], "resumable")
    assert "--resume" in cmd and cmd[cmd.index("--resume") + 1] == str(res / "e0.7")


def test_bad_sweep_files(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[base]\nscene = { n = 300 }\n[[case]]\nname = "a"\ncontact = { e = 2.0 }\n')
    with pytest.raises(ParameterError, match="contact.e"):
        load_sweep(str(f))
    f.write_text('[[case]]\nname = "a"\n[[case]]\nname = "a"\n')
    with pytest.raises(ParameterError, match="unique"):
        load_sweep(str(f))
    assert os.path.exists(f)


def test_only_runs_the_named_cases_and_steady_runs_count_as_done(tmp_path):
    path = write(tmp_path, 3000)
    text = open(path).read().replace("sample_from = 0.5",
                                     "until_steady = true\nsteady_window = 0.5\n"
                                     "average_steps = 1000")
    open(path, "w").write(text)
    r = sweep(path, "--only", "e0.9")
    assert r.returncode == 0, r.stdout + r.stderr
    rows = {row["name"]: row for row in json.loads((tmp_path / "res" / "index.json").read_text())}
    assert set(rows) == {"e0.7", "e0.9", "e0.8_pi3"}  # the index lists every case
    assert rows["e0.9"]["state"] == "done" and rows["e0.7"]["state"] == "new"
    # an until-steady run may end before run.steps; it is still finished, not resumable
    _, cases = load_sweep(path)
    assert case_state(dict(cases)["e0.9"]) == "done"
    bad = sweep(path, "--only", "nope")
    assert bad.returncode == 2 and "nope" in bad.stderr
    bad = sweep(path, "--jobs", "0")
    assert bad.returncode == 2 and "--jobs" in bad.stderr
