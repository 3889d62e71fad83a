"""Reliability: what a user asked to be saved is never lost and bad input never gives a
traceback.  A run resumed into another folder respects that folder's files; a run whose folder
is removed stops (exit 4) without making it again; a checkpoint is checked entry by entry before
any work; set-ups that cannot fit are refused before anything is built; export refuses states
LAMMPS would reject; the viewer survives odd runs, odd files and odd clients; every JSON file is
strict JSON; the committed case files rerun."""

import errno
import glob
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
import urllib.request

import numpy as np
import pytest

from taichi_shear.io import FolderLock, FolderLost, read_state
from taichi_shear.params import ParameterError, Params, load_toml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = ["--n", "300", "--lx", "8", "--lz", "6", "--h", "6", "--init", "linear",
         "--init_fluct", "0.1", "--series_every", "500", "--profile_every", "500",
         "--checkpoint_every", "1000", "--progress", "false", "--figures", "false"]
CODE = "import sys; from taichi_shear.cli import main; sys.exit(main(sys.argv[1:]))"


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-c", CODE, *args], capture_output=True, text=True,
                          timeout=timeout)


def one_line_error(r, code=2, *words):
    """Exit ``code`` with a message holding every word, and no traceback."""
    text = r.stdout + r.stderr
    assert r.returncode == code, text
    assert "Traceback" not in text, text
    for w in words:
        assert w in r.stderr, (w, r.stderr)


def strict_json(path):
    """The document at ``path`` read as RFC 8259 JSON: NaN and Infinity are errors."""
    def refuse(token):
        raise ValueError(f"{path}: {token} is not JSON")

    with open(path) as fh:
        return json.load(fh, parse_constant=refuse)


@pytest.fixture(scope="module")
def done_run(tmp_path_factory):
    """A finished 2000-step run (e = 0.7) with its checkpoint and two snapshots."""
    out = tmp_path_factory.mktemp("done") / "run"
    r = cli("run", *SMALL, "--steps", "2000", "--snapshot_every", "1000", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


# ---------------------------------------------------------------------- output folders
def test_a_resume_into_another_folder_keeps_that_folders_run(done_run, tmp_path):
    other = tmp_path / "other"
    shutil.copytree(done_run, other)  # a finished run of its own
    summary = json.loads((other / "summary.json").read_text())
    summary["params"]["contact"]["e"] = 0.9  # told apart from the run resumed below
    (other / "summary.json").write_text(json.dumps(summary))
    before = {p.name: p.read_bytes() for p in other.iterdir() if p.is_file()}
    r = cli("run", "--resume", str(done_run), "--steps", "3000", "--out", str(other))
    one_line_error(r, 2, "holds the files of an earlier run", "--overwrite")
    after = {p.name: p.read_bytes() for p in other.iterdir() if p.is_file()}
    assert after == before
    r = cli("run", "--resume", str(done_run), "--steps", "3000", "--out", str(other),
            "--overwrite")
    assert r.returncode == 0, r.stderr
    s = strict_json(other / "summary.json")
    assert s["step"] == 3000 and s["params"]["contact"]["e"] == 0.7
    frames = sorted(p.name for p in (other / "snapshots").glob("frame_*.xyz"))
    assert frames == ["frame_0000003000.xyz"]  # the replaced run's snapshots went with it
    assert strict_json(done_run / "summary.json")["step"] == 2000  # the source is untouched


def test_a_run_whose_folder_is_removed_stops_and_does_not_make_it_again(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-c", CODE, "run", *SMALL, "--steps", "10000000",
                             "--checkpoint_every", "5000", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (out / "checkpoint.npz").exists() and time.time() < deadline:
        time.sleep(0.05)
    assert (out / "checkpoint.npz").exists(), proc.stderr.read() if proc.poll() else ""
    shutil.rmtree(out)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 4, err
    assert "was removed while the run went on" in err and "Traceback" not in err, err
    assert not out.exists()


def test_a_folder_taken_by_another_run_gets_no_more_writes(tmp_path):
    """The lock's file is checked before each write: a folder removed and made again by
    another run is that run's."""
    from ekt.files import write_json

    folder = tmp_path / "run"
    folder.mkdir()
    lock = FolderLock(str(folder / "run.lock"), "run.out")
    write_json(str(folder / "a.json"), {"ok": 1})
    shutil.rmtree(folder)
    folder.mkdir()
    other = FolderLock(str(folder / "run.lock"), "run.out")  # a second run takes it
    with pytest.raises(FolderLost, match="removed and made again"):
        write_json(str(folder / "summary.json"), {"mine": True})
    assert not (folder / "summary.json").exists()
    other.release()
    lock.release()
    write_json(str(folder / "after.json"), {"ok": 1})  # released: no guard left
    assert (folder / "after.json").exists()


# ---------------------------------------------------------------------- checkpoints
def _spoil(path, how):
    state, meta = read_state(str(path))
    if how == "nan_step":
        state["step"] = np.array(np.nan)
    elif how == "nan_wall_steps":
        state["wall_steps"] = np.array(np.nan)
    elif how == "string_x":
        state["x"] = state["x"].astype(str)
    elif how == "string_average_from":
        meta["average_from"] = "soon"
    elif how == "string_scene":
        meta["scene"] = "cell"
    elif how == "string_params":
        meta["params"]["scene"] = "cell"
    elif how == "short_series":
        state["m_series_T"] = state["m_series_T"][:-1]
    elif how == "nan_profile":
        state["m_profile_nu"][1, 3] = np.nan
    elif how == "nan_series":
        state["m_series_T"][2] = np.nan
    elif how == "profile_rows":
        state["m_profile_nu"] = np.vstack([state["m_profile_nu"]] * 2)
    elif how == "huge_step":
        state["step"], meta["step"] = np.array(10**15), 10**15
    elif how == "altered_step":
        state["step"] = np.array(1500)
    elif how == "bogus_phase":
        meta["phase"] = "bogus"
    elif how == "trap_length":
        state["m_trap_since"] = state["m_trap_since"][:-3]
    np.savez(str(path), meta=json.dumps(meta), **state)


@pytest.mark.parametrize("how, words", [
    ("nan_step", ["step holds NaN"]),
    ("nan_wall_steps", ["wall_steps holds NaN"]),
    ("string_x", ["x holds", "not numbers"]),
    ("string_average_from", ["average_from = 'soon'"]),
    ("string_scene", ["scene entry is not a JSON object"]),
    ("string_params", ["saved parameters are not sections"]),
    ("short_series", ["m_series_T holds 3 rows"]),
    ("nan_profile", ["m_profile_nu holds NaN"]),
    ("nan_series", ["m_series_T holds NaN"]),
    ("profile_rows", ["m_profile_nu holds 6 rows"]),
    ("huge_step", ["run.steps = 3000 is below the checkpoint's step 1000000000000000"]),
    ("altered_step", ["differs from its meta entry's 2000"]),
    ("bogus_phase", ["phase 'bogus'"]),
    ("trap_length", ["m_trap_since has shape (297,)"]),
])
def test_a_spoiled_checkpoint_entry_is_named_before_any_work(done_run, tmp_path, capsys,
                                                             monkeypatch, how, words):
    """Run in this process: the refusal comes before Taichi is even initialised."""
    from taichi_shear import backend
    from taichi_shear.cli import main

    def no_init(*a, **k):
        raise AssertionError("Taichi was initialised: the checkpoint was not refused first")

    out = tmp_path / "run"
    shutil.copytree(done_run, out)
    _spoil(out / "checkpoint.npz", how)
    monkeypatch.setattr(backend, "init", no_init)
    rc = main(["run", "--resume", str(out), "--steps", "3000"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    assert strict_json(out / "summary.json")["step"] == 2000


def test_a_resume_shorter_than_its_checkpoint_is_refused(done_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(done_run, out)
    r = cli("run", "--resume", str(out), "--steps", "1000")
    one_line_error(r, 2, "run.steps = 1000 is below the checkpoint's step 2000", "--steps 2000")
    assert strict_json(out / "summary.json")["params"]["run"]["steps"] == 2000


def test_a_checkpoint_with_an_empty_slice_still_resumes():
    """The temperature of an empty slice is NaN by definition: not a spoiled entry."""
    from taichi_shear.runner import _nan_allowed

    nu = np.array([[0.0, 0.3], [0.1, 0.3]])
    T = np.array([[np.nan, 1.0], [np.nan, 2.0]])
    state = {"m_profile_nu": nu, "m_profile_T": T}
    assert _nan_allowed("m_profile_T", state).tolist() == [[True, False], [False, False]]
    assert _nan_allowed("m_profile_nu", state) is False


# ---------------------------------------------------------------------- set-up bounds
def test_a_wall_of_too_many_spheres_is_refused_at_once():
    t0 = time.perf_counter()
    r = cli("run", "--psi", "1e-9", "--steps", "0", "--out", "unused")
    one_line_error(r, 2, "scene.psi = 1e-09 rad", "1.15e+20 spheres", "10,000,000")
    assert time.perf_counter() - t0 < 60  # refused from a count, not after building


def test_a_scene_larger_than_memory_is_refused_before_anything_is_built(monkeypatch):
    from taichi_shear import simulation
    from taichi_shear.walls import hex_wall_xz

    p = Params()
    p.scene.n, p.scene.lx, p.scene.lz = 2_000_000, 400.0, 400.0
    p.validate()
    need = simulation.memory_estimate(p)
    walls = 2 * len(hex_wall_xz(p.scene.psi, 400.0, 400.0))  # the walls as built
    assert need == simulation.BYTES_BASE + (2_000_000 + walls) * simulation.BYTES_PER_SPHERE
    monkeypatch.setattr(simulation, "available_memory", lambda: need / 2)
    with pytest.raises(ParameterError, match=f"needs about {need / 1e9:.1f} GB of memory"):
        simulation.check_memory(p)
    monkeypatch.setattr(simulation, "available_memory", lambda: need * 2)
    simulation.check_memory(p)


def test_the_wall_count_is_the_built_walls():
    from taichi_shear import walls

    for psi in (math.pi / 5, math.pi / 3, 0.3, 1.2):
        for lx, lz in ((20.0, 10.0), (8.0, 6.0), (33.3, 7.1)):
            assert walls.wall_sphere_count("hex", psi, lx, lz) == len(
                walls.hex_wall_xz(psi, lx, lz))


def _lattice_loop(lx, ly, lz, periodic_y, n):
    """The lattice search written as a loop over nx then nz (a strictly larger distance wins)."""
    best = None
    for nx in range(1, int(lx) + 2):
        for nz in range(1, int(lz) + 2):
            nl = max(1, math.ceil(n / (nx * nz)))
            if periodic_y:
                nl += nl % 2
                dy = ly / nl
            else:
                dy = ly / (nl - 1) if nl > 1 else math.inf
            sx, sz = lx / nx, lz / nz
            nn = min(sx, sz, 2.0 * dy, math.sqrt((sx / 2) ** 2 + (sz / 2) ** 2 + dy ** 2))
            if nl == 1:
                nn = min(sx, sz)
            if best is None or nn > best[0]:
                best = (nn, nx, nz, nl, dy)
    return best


def test_the_lattice_search_is_the_loop_it_replaces():
    """All (nx, nz) at once in NumPy: the same choice, bit for bit, as the loop (so the jittered
    lattice start, and every run from it, is unchanged), and a 1000 x 1000 cell's capacity
    found in seconds, not minutes."""
    from taichi_shear import scenes

    rng = np.random.default_rng(3)
    for _ in range(300):
        lx, ly, lz = rng.uniform(3.0, 25.0, 3)
        periodic, n = bool(rng.integers(2)), int(rng.integers(1, 3000))
        assert scenes._lattice_shape(lx, ly, lz, periodic, n) == _lattice_loop(lx, ly, lz,
                                                                                periodic, n)
    assert scenes.lattice_capacity(1000.0, 19.0, 1000.0, False) > 10**7


def test_a_slow_random_placement_reports_its_progress(monkeypatch):
    from taichi_shear import scenes

    heard = []
    monkeypatch.setattr(scenes, "PUSH_REPORT_S", 0.0)
    x = scenes.place_random(np.random.default_rng(1), 400, 8.0, 8.0, (0.5, 7.5), (-0.5, 8.5),
                            np.zeros((0, 3)), (8.0, 10.0, 8.0), heard.append)
    assert len(x) == 400 and heard and "pushing the spheres apart: sweep 1" in heard[0]


# ---------------------------------------------------------------------- export
def _export(tmp_path, state, meta=None, target=None):
    from taichi_shear import export

    path = tmp_path / "state.npz"
    np.savez(path, meta=json.dumps(meta or {"version": "0.1.0"}), **state)
    target = target or str(tmp_path / "out.data")
    return export.main([str(path), "--lammps", target]), target


@pytest.fixture(scope="module")
def final_state(done_run):
    return read_state(str(done_run / "final_state.npz"))


@pytest.mark.parametrize("how, words", [
    ("nan_x", "x holds NaN"),
    ("box", "box = [8.0, -1.0, 6.0] must be three sides > 0"),
    ("few_velocities", "v has shape (50, 3)"),
    ("short_wall_id", "wall_id must hold one 0 or 1 for each of the 72 wall spheres"),
    ("outside_y", "outside the box's"),
    ("n_flow", "n_flow = 1000 is outside [0, 372]"),
    ("flat_x", "x has shape (1116,)"),
    ("two_columns", "x has shape (372, 2)"),
    ("nan_step", "step holds NaN"),
    ("string_v", "v holds"),
])
def test_export_refuses_what_lammps_would_reject(tmp_path, capsys, final_state, how, words):
    state = {k: np.array(v, copy=True) for k, v in final_state[0].items()}
    if how == "nan_x":
        state["x"][5, 1] = np.nan
    elif how == "box":
        state["box"][1] = -1.0
    elif how == "few_velocities":
        state["v"] = state["v"][:50]
    elif how == "short_wall_id":
        state["wall_id"] = state["wall_id"][:10]
    elif how == "outside_y":
        state["x"][7, 1] = 1e3
    elif how == "n_flow":
        state["n_flow"] = np.array(1000)
    elif how == "flat_x":
        state["x"] = state["x"].ravel()
    elif how == "two_columns":
        state["x"] = state["x"][:, :2]
    elif how == "nan_step":
        state["step"] = np.array(np.nan)
    elif how == "string_v":
        state["v"] = state["v"].astype(str)
    rc, target = _export(tmp_path, state, final_state[1])
    err = capsys.readouterr().err
    assert rc == 2 and words in err and "\n" == err[-1] and err.count("\n") == 1, err
    assert not os.path.exists(target)


def test_export_to_a_folder_or_a_full_disk_is_a_message(tmp_path, capsys, final_state,
                                                        monkeypatch):
    from taichi_shear import io

    rc, _ = _export(tmp_path, final_state[0], final_state[1], target=str(tmp_path))
    assert rc == 2 and "is a folder" in capsys.readouterr().err

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(io, "atomic_open", full)
    rc, target = _export(tmp_path, final_state[0], final_state[1])
    err = capsys.readouterr().err
    assert rc == 4 and "No space left on device" in err and not os.path.exists(target)


# ---------------------------------------------------------------------- strict JSON
def test_every_json_file_a_run_writes_is_strict_json(done_run):
    files = glob.glob(str(done_run / "*.json"))
    assert {"summary.json", "live.json"} <= {os.path.basename(f) for f in files}
    for f in files:
        strict_json(f)
    m = strict_json(done_run / "summary.json")["measurements"]
    assert m["residence_steps"]["mean"] is None  # no trapping finished: not measured
    for f in glob.glob(str(done_run / "*.csv")):  # the tables' header lines are JSON too
        with open(f) as fh:
            json.loads(fh.readline()[2:], parse_constant=lambda t: pytest.fail(t))


def test_every_committed_json_file_is_strict_json():
    files = glob.glob(os.path.join(ROOT, "results", "**", "*.json"), recursive=True)
    assert len(files) > 100
    for f in files:
        strict_json(f)


def test_strict_json_writes_null_for_what_was_not_measured(tmp_path):
    from ekt.files import json_text, write_json

    doc = {"a": float("nan"), "b": [np.float64(np.inf), 1.5], "c": np.arange(2),
           "d": {"e": np.nan}, "f": True, "g": None}
    write_json(str(tmp_path / "x.json"), doc)
    assert strict_json(tmp_path / "x.json") == {"a": None, "b": [None, 1.5], "c": [0, 1],
                                                "d": {"e": None}, "f": True, "g": None}
    assert json_text(np.float32(2.5)) == "2.5"


# ---------------------------------------------------------------------- committed cases
COMMITTED_CASES = sorted(glob.glob(os.path.join(ROOT, "results", "**", "case.toml"),
                                   recursive=True))


def test_every_committed_case_file_is_read_as_it_says():
    """'taichi-shear run case.toml reruns it alone': every committed case file is valid."""
    assert len(COMMITTED_CASES) > 100
    for path in COMMITTED_CASES:
        p = load_toml(path)
        kind_keys = {k for k in p.given if k.startswith("scene.")} - {"scene.kind"}
        from taichi_shear.params import SCENE_KIND_FIELDS

        assert {k[6:] for k in kind_keys} <= set(SCENE_KIND_FIELDS[p.scene.kind]), path


def _one_case_of_each_kind():
    seen = {}
    for path in COMMITTED_CASES:
        seen.setdefault(load_toml(path).scene.kind, path)
    return sorted(seen.items())


@pytest.mark.parametrize("kind, path", _one_case_of_each_kind())
def test_a_committed_case_of_every_kind_reruns(tmp_path, kind, path):
    r = cli("run", path, "--steps", "200", "--out", str(tmp_path / "rerun"), "--progress",
            "false", "--figures", "false", "--checkpoint_every", "0", "--snapshot_every", "0",
            "--live", "false", "--until_steady", "false", "--series_every", "100",
            "--profile_every", "100", "--average_steps", "100")
    assert r.returncode == 0, r.stderr
    assert strict_json(tmp_path / "rerun" / "summary.json")["step"] == 200


# ---------------------------------------------------------------------- small things
def test_params_into_a_closed_pipe_and_a_clean_stdout():
    r = subprocess.run(f"{sys.executable} -c '{CODE}' params | head -1", shell=True,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert r.stdout.startswith("scene.kind = ")
    full = cli("params")
    assert full.returncode == 0 and "[Taichi]" not in full.stdout
    assert "run.progress = True  true or false" in full.stdout
    assert "run.out = 'runs/shear'  a path" in full.stdout
    assert "(-inf, inf)" not in full.stdout


def test_another_kinds_parameter_is_refused_even_at_its_default():
    r = cli("run", "--phi", "0.3", "--steps", "0", "--out", "unused")
    one_line_error(r, 2, "scene.phi = 0.3 is a parameter of scene.kind")
    p = Params()
    p.scene.phi = 0.3  # a script setting the default value of another kind: harmless
    p.validate()


def test_movie_frames_have_the_size_asked(done_run, tmp_path):
    import imageio.v3 as iio

    out = tmp_path / "m.mp4"
    r = cli("movie", str(done_run), "--size", "320x240", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert iio.imread(str(out), index=0).shape == (240, 320, 3)
    for size, words in (("0x0", "width must be in [86, 8192]"), ("321x240", "must be even"),
                        ("abc", "must be WIDTHxHEIGHT")):
        one_line_error(cli("movie", str(done_run), "--size", size, "--out", str(out)), 2, words)
    helptext = cli("movie", "--help").stdout
    assert "this command's own; the parameter run.threads defaults to 1" in " ".join(
        helptext.split())


def test_the_frame_size_bound_is_the_colour_bars_strip_and_the_smallest_scene():
    from render.views import COLORBAR_PX, MIN_SCENE_PX
    from taichi_shear.params import FRAME_MIN_WIDTH

    assert FRAME_MIN_WIDTH == COLORBAR_PX + MIN_SCENE_PX


def test_movie_of_a_spoiled_frame_or_to_an_unwritable_place_is_a_message(done_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    frames = sorted((run / "snapshots").glob("frame_*.xyz"))
    frames[0].write_text(frames[0].read_text()[:300])
    one_line_error(cli("movie", str(run), "--size", "320x240"), 2, "not a readable extended-XYZ")
    assert not list(run.glob("snapshots_*.mp4")) and not list(run.glob(".tmp-*"))
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    one_line_error(cli("movie", str(done_run), "--size", "320x240", "--out",
                       str(blocker / "m.mp4")), 2, "the movie's folder", "not a folder")


def test_plot_of_a_spoiled_profile_or_an_elastic_run_is_a_message(done_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    (run / "profile.npz").write_bytes(b"PK\x03\x04 not a zip")
    one_line_error(cli("plot", str(run)), 2, "profile.npz: not a readable table")
    shutil.copy(done_run / "profile.npz", run / "profile.npz")
    with np.load(run / "profile.npz") as z:
        cols = {k: z[k] for k in z.files}
    header = json.loads(str(cols.pop("header")))
    header["params"]["contact"]["e"] = 1.0
    np.savez(run / "profile.npz", header=json.dumps(header), **cols)
    one_line_error(cli("plot", str(run), "--ekt", "corrected"), 2, "no EKT solution",
                   "e = 1.0")


def test_ekt_on_a_full_disk_is_a_message(tmp_path, capsys, monkeypatch):
    from ekt import cli as ekt_cli
    from ekt import files

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files, "atomic_open", full)
    rc = ekt_cli.main(["--e", "0.7", "--out", str(tmp_path / "ekt"), "--no-figure"])
    err = capsys.readouterr().err
    assert rc == 4 and "No space left on device" in err and "Traceback" not in err


# ---------------------------------------------------------------------- viewer
@pytest.fixture
def serve():
    from taichi_shear.viewer import make_server

    servers = []

    def start(root, host="127.0.0.1"):
        srv = make_server(str(root), host=host, port=0)
        threading.Thread(target=srv.serve_forever, daemon=True).start()
        servers.append(srv)
        return srv.server_address[1]

    yield start
    for srv in servers:
        srv.shutdown()
        srv.server_close()


def raw_request(port, text, read=True):
    """Send ``text`` as the request; the whole reply (bytes), read until the server closes."""
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(text.encode())
        if not read:
            return b""
        chunks = []
        while True:
            b = s.recv(65536)
            if not b:
                return b"".join(chunks)
            chunks.append(b)


def test_the_viewer_shows_an_elastic_run_and_spoiled_files(done_run, tmp_path, serve):
    from taichi_shear.viewer import run_report

    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    s = json.loads((run / "summary.json").read_text())
    s["params"]["contact"]["e"] = 1.0
    (run / "summary.json").write_text(json.dumps(s))
    rep = run_report(str(run))
    assert "0 < e < 1" in rep["ekt"]["message"] and rep["profile"] and not rep["problems"]
    (run / "profile.npz").write_bytes(b"garbage")
    (run / "timeseries.npz").write_bytes(b"")
    (run / "live.json").write_text('["not", "an", "object"]')
    port = serve(run)
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/run", timeout=30) as r:
        rep = json.loads(r.read())
    assert r.status == 200 and rep["state"] == "done"
    assert len(rep["problems"]) == 2 and rep["profile"] is None
    assert any("profile.npz" in p for p in rep["problems"])


def test_the_viewer_checks_host_answers_head_without_a_body_and_streams(done_run, tmp_path,
                                                                        serve, monkeypatch):
    from taichi_shear import viewer

    big = tmp_path / "big"
    big.mkdir()
    payload = np.random.default_rng(0).bytes(3 * viewer.CHUNK_BYTES + 123)
    (big / "movie_side.mp4").write_bytes(payload)
    reads = []
    real_open = open

    class Counting:
        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *a):
            self.fh.close()

        def fileno(self):
            return self.fh.fileno()

        def read(self, n=-1):
            reads.append(n)
            return self.fh.read(n)

    monkeypatch.setattr(viewer, "open", lambda p, m="r": Counting(real_open(p, m)),
                        raising=False)
    port = serve(big)
    reply = raw_request(port, "GET /files/movie_side.mp4 HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    assert reply.endswith(payload)
    assert reads and max(reads) <= viewer.CHUNK_BYTES
    rebound = raw_request(port, "GET /api/info HTTP/1.1\r\nHost: attacker.example\r\n\r\n")
    assert rebound.startswith(b"HTTP/1.0 421")
    ok = raw_request(port, f"GET /api/info HTTP/1.1\r\nHost: localhost:{port}\r\n\r\n")
    assert ok.startswith(b"HTTP/1.0 200")
    head = raw_request(port, "HEAD /files/none.png HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    assert head.startswith(b"HTTP/1.0 404") and head.endswith(b"\r\n\r\n")


def test_the_viewer_closes_idle_connections_and_logs_a_client_that_leaves(tmp_path, serve,
                                                                         monkeypatch, capfd):
    from taichi_shear import viewer

    (tmp_path / "movie_side.mp4").write_bytes(b"\0" * (8 << 20))
    monkeypatch.setattr(viewer.Handler, "timeout", 0.5)
    port = serve(tmp_path)
    idle = socket.create_connection(("127.0.0.1", port), timeout=10)
    time.sleep(1.5)
    assert idle.recv(10) == b""  # closed by the server
    idle.close()
    for _ in range(5):  # ask for 8 MB and leave at once
        s = socket.create_connection(("127.0.0.1", port), timeout=10)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
        s.sendall(b"GET /files/movie_side.mp4 HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        s.recv(100)
        s.close()
    time.sleep(1.0)
    err = capfd.readouterr().err
    assert "Traceback" not in err, err
    assert "left before its reply was sent" in err, err
