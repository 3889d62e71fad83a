"""Reliability: resume never changes physics, state files are validated, output folders are
checked and locked, bad input gives a one-line error (exit 2) and no traceback, and faults
injected into the writers (SIGKILL mid-write, a full disk) lose nothing that was saved."""

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from taichi_shear.io import FolderLock, read_state

SMALL = ["--n", "300", "--lx", "8", "--lz", "6", "--h", "6", "--init", "linear",
         "--init_fluct", "0.1", "--series_every", "500", "--profile_every", "500",
         "--checkpoint_every", "1000", "--progress", "false",
         "--figures", "false"]  # no PNGs: test_cli.py and test_render.py draw them
CODE = "import sys; from taichi_shear.cli import main; sys.exit(main(sys.argv[1:]))"


def cli(*args, timeout=300, env=None):
    return subprocess.run([sys.executable, "-c", CODE, *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def user_error(r, *words):
    """Exit 2 with a one-line message holding every word, and no traceback."""
    text = r.stdout + r.stderr
    assert r.returncode == 2, text
    assert "Traceback" not in text, text
    for w in words:
        assert w in r.stderr, (w, r.stderr)


@pytest.fixture(scope="module")
def done_run(tmp_path_factory):
    """A finished 2000-step run (e = 0.7) with its checkpoint."""
    out = tmp_path_factory.mktemp("done") / "run"
    r = cli("run", *SMALL, "--steps", "2000", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


# ---------------------------------------------------------------------- resume
@pytest.mark.parametrize("flag, value, name", [
    ("--e", "0.9", "contact.e"), ("--kn", "1e5", "contact.kn"),
    ("--wall_speed", "2", "scene.wall_speed"), ("--h", "20", "scene.h"),
    ("--n", "200", "scene.n"), ("--psi", "pi/3", "scene.psi"), ("--kind", "box", "scene.kind"),
    ("--precision", "f32", "run.precision"), ("--slices", "10", "run.slices"),
])
def test_resume_refuses_a_change_of_physics(done_run, flag, value, name):
    r = cli("run", "--resume", str(done_run), "--steps", "3000", flag, value)
    user_error(r, name, "checkpoint's", "--resume continues a run")
    summary = json.loads((done_run / "summary.json").read_text())
    assert summary["params"]["contact"]["e"] == 0.7 and summary["step"] == 2000


@pytest.mark.slow
def test_resume_accepts_what_is_safe_and_refuses_a_scene_file(done_run, tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text("[contact]\ne = 0.7\n")
    user_error(cli("run", str(scene), "--resume", str(done_run)), "cannot be given with --resume")
    r = cli("run", "--resume", str(done_run), "--steps", "2500", "--threads", "2",
            "--checkpoint_every", "500")
    assert r.returncode == 0, r.stderr
    assert json.loads((done_run / "summary.json").read_text())["step"] == 2500


def _corrupt(folder, how):
    ck = folder / "checkpoint.npz"
    if how == "empty":
        ck.write_bytes(b"")
    elif how == "truncated":
        data = ck.read_bytes()
        ck.write_bytes(data[: len(data) // 2])
    elif how == "random":
        ck.write_bytes(np.random.default_rng(1).bytes(5000))
    else:
        state, meta = read_state(str(ck))
        if how == "missing_keys":
            del state["acc"], state["wall_force"]
        elif how == "bad_meta":
            np.savez(ck, meta="{not json", **state)
            return
        elif how == "wrong_length":
            state["x"], state["v"] = state["x"][:-7], state["v"][:-7]
        elif how == "nan":
            state["v"][3, 0] = np.nan
        np.savez(ck, meta=json.dumps(meta), **state)


@pytest.mark.parametrize("how, words", [
    ("empty", ["checkpoint.npz", "not a readable"]),
    ("truncated", ["checkpoint.npz", "not a readable"]),
    ("random", ["checkpoint.npz", "not a readable"]),
    ("missing_keys", ["checkpoint.npz", "missing", "acc"]),
    ("bad_meta", ["checkpoint.npz", "not a readable"]),
    ("wrong_length", ["checkpoint.npz", "x has shape"]),
    ("nan", ["checkpoint.npz", "NaN"]),
])
def test_a_bad_checkpoint_gives_a_message_not_a_traceback(done_run, tmp_path, how, words):
    out = tmp_path / "run"
    shutil.copytree(done_run, out)  # a copy of the finished run, its checkpoint then spoiled
    _corrupt(out, how)
    user_error(cli("run", "--resume", str(out), "--steps", "3000"), *words)


# ---------------------------------------------------------------------- output folders
def test_output_folder_checks(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    user_error(cli("run", *SMALL, "--steps", "10", "--out", str(afile)), "is a file")
    user_error(cli("run", *SMALL, "--steps", "10", "--out", str(afile / "sub")), "run.out")
    out = tmp_path / "run"
    assert cli("run", *SMALL, "--steps", "1000", "--out", str(out)).returncode == 0
    (out / "my_notes.txt").write_text("mine")
    (out / "snapshots").mkdir()
    user_error(cli("run", *SMALL, "--steps", "1000", "--out", str(out)), "--overwrite",
               "--resume", "summary.json")
    (out / ".tmp-stale.npz").write_bytes(b"half")
    r = cli("run", *SMALL, "--steps", "500", "--out", str(out), "--overwrite", "--e", "0.9")
    assert r.returncode == 0, r.stderr
    assert (out / "my_notes.txt").read_text() == "mine"  # not ours: kept
    assert not (out / "snapshots").exists() and not (out / ".tmp-stale.npz").exists()
    assert json.loads((out / "summary.json").read_text())["params"]["contact"]["e"] == 0.9


def test_a_second_run_in_a_locked_folder_is_refused(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    lock = FolderLock(str(out / "run.lock"), "run.out")  # as a running job holds it
    user_error(cli("run", *SMALL, "--steps", "10", "--out", str(out)), "in use",
               f"pid {os.getpid()}")
    lock.release()
    assert cli("run", *SMALL, "--steps", "10", "--out", str(out)).returncode == 0


def test_files_honour_the_umask(tmp_path):
    out = tmp_path / "run"
    code = "import os, sys; os.umask(0o022); " + CODE.split("; ", 1)[1]
    r = subprocess.run([sys.executable, "-c", code, "run", *SMALL, "--steps", "500", "--out",
                        str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    for name in ("summary.json", "checkpoint.npz", "profile.csv"):
        assert stat.S_IMODE(os.stat(out / name).st_mode) == 0o644, name


# ---------------------------------------------------------------------- bad input
def test_bad_input_gives_one_line_errors(tmp_path):
    user_error(cli("run", "--psi", "pi/0", "--steps", "1"), "scene.psi", "divides by zero")
    binary = tmp_path / "scene.toml"
    binary.write_bytes(bytes(range(256)) * 4)
    user_error(cli("run", str(binary)), "scene.toml")
    user_error(cli("run", "--phi", "0.2", "--steps", "1"), "scene.phi", "'box'", "'shear'")
    user_error(cli("run", "--kind", "box", "--psi", "pi/3", "--steps", "1"), "scene.psi")
    r = subprocess.run([sys.executable, "-m", "ekt", "--psi", "pi/0"], capture_output=True,
                       text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "zero" in r.stderr
    afile = tmp_path / "afile"
    afile.write_text("x")
    r = subprocess.run([sys.executable, "-m", "ekt", "--out", str(afile)], capture_output=True,
                       text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "is a file" in r.stderr


def test_ctrl_c_during_set_up_is_a_message(tmp_path):
    """Ctrl-C once the job holds its folder is a message and exit 130, never a traceback.  The
    run is far too long to end first (with 1000 steps a warm compile cache let it finish
    before the signal): Ctrl-C lands in the set-up, or, on a fast machine, in the run's first
    steps, whose own handler answers it the same way (with a checkpoint)."""
    # the child gets the default SIGINT action whatever this process has: a parent that ignores
    # SIGINT (pytest-xdist's workers do) passes that on, and Python keeps an inherited SIG_IGN
    proc = subprocess.Popen([sys.executable, "-c", CODE, "run", *SMALL, "--steps", "100000000",
                             "--out", str(tmp_path / "run")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # wait until the job holds its folder (its lock file exists): the imports are done and
    # the set-up (placement, compiling the kernels) runs, before the run's own signal handler;
    # a fixed sleep could land in the interpreter's imports on a slow machine
    lock = tmp_path / "run" / "run.lock"
    deadline = time.monotonic() + 120
    while not lock.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert lock.exists(), "the run never took its folder"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert "interrupted during set-up" in err or "stopped by SIGINT" in err, err


# ---------------------------------------------------------------------- fault injection
INJECT = textwrap.dedent("""
    import os, sys, time
    from taichi_shear import io
    target, nth, how, marker = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
    calls = {"n": 0}
    real_open = io.atomic_open

    class Full:
        def __init__(self, *a, **k):
            pass
        def __enter__(self):
            raise OSError(28, "No space left on device")
        def __exit__(self, *a):
            return False

    def atomic_open(path, mode="w", newline=None):
        if os.path.basename(path) == target:
            calls["n"] += 1
            if calls["n"] == nth:
                if how == "full":
                    return Full()
                fd = os.open(os.path.join(os.path.dirname(path), ".tmp-half" + target),
                             os.O_WRONLY | os.O_CREAT)
                os.write(fd, b"PK\\x03\\x04 half a file")
                open(marker, "w").close()
                time.sleep(120)  # killed here, mid-write
        return real_open(path, mode, newline)

    from ekt import files
    io.atomic_open = files.atomic_open = atomic_open  # state files, and tables and JSON
    from taichi_shear.cli import main
    sys.exit(main(sys.argv[5:]))
""")


def _inject(tmp_path, target, nth, how, out, steps):
    marker = tmp_path / f"marker-{target}"
    args = [sys.executable, "-c", INJECT, target, str(nth), how, str(marker), "run", *SMALL,
            "--steps", str(steps), "--out", str(out)]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if how == "kill":
        deadline = time.time() + 180
        while not marker.exists() and time.time() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert marker.exists(), proc.communicate()[1]
        proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    return proc.returncode, err


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted 4000-step run the faulty ones are compared with."""
    out = tmp_path_factory.mktemp("ref") / "run"
    assert cli("run", *SMALL, "--steps", "4000", "--out", str(out)).returncode == 0
    return read_state(str(out / "final_state.npz"))[0]


@pytest.mark.parametrize("target, nth, saved_step", [
    ("checkpoint.npz", 3, 2000),   # killed while writing the third checkpoint (step 3000)
    ("summary.json", 1, 4000),     # killed while writing the outputs at the end
    ("profile.csv", 1, 4000),
])
@pytest.mark.slow
def test_sigkill_mid_write_leaves_complete_files_and_resumes(tmp_path, reference, target, nth,
                                                               saved_step):
    out = tmp_path / "run"
    rc, err = _inject(tmp_path, target, nth, "kill", out, 4000)
    assert rc == -signal.SIGKILL, err
    assert not (out / target).exists() or target == "checkpoint.npz"
    state, meta = read_state(str(out / "checkpoint.npz"))  # the last complete one
    assert int(state["step"]) == saved_step
    assert any(n.startswith(".tmp-") for n in os.listdir(out))
    r = cli("run", "--resume", str(out), "--steps", "4000")
    assert r.returncode == 0, r.stderr
    assert not any(n.startswith(".tmp-") for n in os.listdir(out))  # cleaned at the start
    final = read_state(str(out / "final_state.npz"))[0]
    np.testing.assert_array_equal(final["x"], reference["x"])
    np.testing.assert_array_equal(final["v"], reference["v"])
    assert json.loads((out / "summary.json").read_text())["step"] == 4000


def test_a_full_disk_stops_the_run_with_a_message_and_keeps_the_checkpoint(tmp_path, reference):
    out = tmp_path / "run"
    rc, err = _inject(tmp_path, "checkpoint.npz", 3, "full", out, 4000)
    assert rc == 4 and "No space left on device" in err and "Traceback" not in err, err
    state, _ = read_state(str(out / "checkpoint.npz"))
    assert int(state["step"]) == 2000  # the checkpoint before the failed write, intact
    r = cli("run", "--resume", str(out), "--steps", "4000")
    assert r.returncode == 0, r.stderr
    final = read_state(str(out / "final_state.npz"))[0]
    np.testing.assert_array_equal(final["x"], reference["x"])


def test_bench_runs_no_lammps_script_it_was_not_given(tmp_path, monkeypatch):
    from taichi_shear.bench import find_lammps_bench

    planted = tmp_path / "shared" / "peers" / "lammps"
    planted.mkdir(parents=True)
    (planted / "bench.sh").write_text("echo planted\n")
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.delenv("TAICHI_SHEAR_LAMMPS_BENCH", raising=False)
    assert find_lammps_bench(None) is None  # ../shared/peers/lammps is never picked up
    assert find_lammps_bench(str(planted)) == str(planted / "bench.sh")
    with pytest.raises(FileNotFoundError, match="no LAMMPS bench script"):
        find_lammps_bench(str(tmp_path / "nowhere"))


def test_a_runs_own_files_include_its_movies_and_nothing_else(tmp_path):
    """run --overwrite removes a run's own files only (runner.run_files): its movies, the live
    viewer's and those made from its snapshots, count; a user's other files do not."""
    from taichi_shear.runner import run_files

    for name in ("summary.json", "movie_side.mp4", "snapshots_oblique.mp4", "notes.txt",
                 "my_movie.mp4", "snapshots_backup.txt"):
        (tmp_path / name).write_text("x")
    (tmp_path / "snapshots").mkdir()
    assert run_files(str(tmp_path)) == ["movie_side.mp4", "snapshots", "snapshots_oblique.mp4",
                                        "summary.json"]
