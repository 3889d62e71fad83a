"""``taichi-shear view``: JSON endpoints on a finished and on a running run, a sweep's table,
path traversal refused, read-only, and the page drawn in headless Chromium."""

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from taichi_shear.viewer import make_server, safe_path

SMALL = ["--n", "300", "--lx", "8", "--lz", "6", "--h", "6", "--init", "linear",
         "--init_fluct", "0.1", "--series_every", "500", "--profile_every", "500",
         "--progress", "false", "--figures", "false"]  # the run's PNGs: test_cli.py draws them


def run_cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "taichi_shear.cli", *args],
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("view") / "run"
    r = run_cli("run", *SMALL, "--steps", "4000", "--out", str(out), "--live", "true",
                "--movie_every", "2000", "--movie_width", "320", "--movie_height", "180")
    assert r.returncode == 0, r.stderr
    assert f"taichi-shear view {out}" in r.stdout  # --live prints how to watch it
    return out


@pytest.fixture
def serve():
    servers = []

    def start(root):
        srv = make_server(str(root), port=0)
        threading.Thread(target=srv.serve_forever, daemon=True).start()
        servers.append(srv)
        return f"http://127.0.0.1:{srv.server_address[1]}"

    yield start
    for srv in servers:
        srv.shutdown()
        srv.server_close()


def get(url, raw=False):
    with urllib.request.urlopen(url, timeout=30) as r:
        body = r.read()
    return body if raw else json.loads(body)


def status_of(url):
    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            return r.status
    except urllib.error.HTTPError as exc:
        return exc.code


def test_json_of_a_finished_run(finished, serve):
    base = serve(finished)
    assert get(base + "/api/info") == {"kind": "run", "name": "run"}
    r = get(base + "/api/run")
    assert r["state"] == "done" and r["step"] == r["target"] == 4000
    assert r["params"]["e"] == 0.7 and r["params"]["n"] == 300
    series = np.load(finished / "timeseries.npz")
    assert r["series"]["T"] == pytest.approx(series["T"].tolist())
    prof = np.load(finished / "profile.npz")
    assert r["profile"]["nu"] == pytest.approx(prof["nu"].tolist())
    assert len(r["profile"]["nu_err"]) == len(r["profile"]["y"]) == 20
    assert r["ekt"] is not None and ("y" in r["ekt"] or r["ekt"]["message"])
    assert r["frame"] == "latest.png"
    png = get(base + "/files/latest.png", raw=True)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_json_of_a_running_run_updates_and_sees_it_stop(tmp_path, serve):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "taichi_shear.cli", "run", *SMALL,
                             "--steps", "100000000", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while not (out / "live.json").exists() and time.time() < deadline:
            time.sleep(0.2)
        base = serve(out)
        first = get(base + "/api/run")
        assert first["state"] == "running" and first["target"] == 100000000
        time.sleep(4.0)  # live.json is rewritten every 3 s
        second = get(base + "/api/run")
        assert second["step"] > first["step"] and second["steps_per_s"] > 0
        assert second["eta_s"] > 0 and len(second["series"]["T"]) > 0
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=120)
    assert get(base + "/api/run")["state"] == "stopped"


def test_a_sweep_folder_lists_its_cases(tmp_path, finished, serve):
    root = tmp_path / "sweep"
    root.mkdir()
    shutil.copytree(finished, root / "a")
    rows = [{"name": "a", "state": "done", "step": 4000, "T": 0.01},
            {"name": "b", "state": "new"}]
    (root / "index.json").write_text(json.dumps(rows))
    base = serve(root)
    assert get(base + "/api/info")["kind"] == "sweep"
    cases = get(base + "/api/sweep")["cases"]
    assert [c["name"] for c in cases] == ["a", "b"] and cases[0]["state"] == "done"
    assert get(base + "/api/run?case=a")["step"] == 4000
    assert status_of(base + "/api/run?case=..") == 404


def test_traversal_and_writes_are_refused(tmp_path, finished, serve):
    secret = tmp_path / "secret.txt"
    secret.write_text("not yours")
    os.symlink(secret, finished / "link.txt")
    base = serve(finished)
    for path in ("/files/%2e%2e/secret.txt", "/files/..%2fsecret.txt", "/files/%2Fetc%2Fpasswd",
                 "/files/%2e%2e%2f%2e%2e%2fetc%2fpasswd", "/files/a%00b.png", "/files/link.txt",
                 "/files/..%5csecret.txt"):
        assert status_of(base + path) in (403, 404), path
    assert status_of(base + "/files/checkpoint.npz") == 404  # only pictures and text files
    assert status_of(base + "/api/run?case=%2Ftmp") == 404
    req = urllib.request.Request(base + "/files/summary.json", data=b"x", method="POST")
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(req, timeout=30)
    assert err.value.code == 405
    assert safe_path(str(finished), "summary.json") == os.path.realpath(finished / "summary.json")
    assert safe_path(str(finished), "../x") is None and safe_path(str(finished), "/etc") is None


def test_binding_beyond_loopback_warns(finished):
    proc = subprocess.Popen([sys.executable, "-m", "taichi_shear.cli", "view", str(finished),
                             "--host", "0.0.0.0", "--port", "0"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()  # stdout holds the command's own lines only
        assert "open http://127.0.0.1:" in line, line
    finally:
        proc.kill()
    _, err = proc.communicate(timeout=30)
    assert "warning: binding 0.0.0.0" in err


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed "
                    "(Debian: apt-get install chromium)")
def test_the_page_draws_its_plots_and_frame_in_chromium(tmp_path, finished, serve):
    base = serve(finished)
    attrs = page_status(base, tmp_path)
    assert attrs["data-errors"] == "0", attrs  # no JavaScript error
    assert attrs["data-frame"] == "1", attrs  # the frame image loaded
    assert int(attrs["data-drawn"]) == 8, attrs  # all eight canvases drawn on
    shot = tmp_path / "shot.png"
    subprocess.run([CHROMIUM, *chromium_flags(tmp_path), "--window-size=1400,1100",
                    f"--screenshot={shot}", base + "/"], capture_output=True, timeout=120)
    import imageio.v3 as iio

    img = iio.imread(shot)
    assert img.shape[0] == 1100 and img[..., :3].std() > 20  # not a blank page


def chromium_flags(tmp_path) -> list[str]:
    """Headless Chromium with its own profile and 8 s of virtual time for the page's script."""
    return ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=8000"]


def page_status(base, tmp_path):
    """The page's status element's attributes after headless Chromium ran its script."""
    dom = subprocess.run([CHROMIUM, *chromium_flags(tmp_path), "--dump-dom", base + "/"],
                         capture_output=True, text=True, timeout=120).stdout
    start = dom.index('<div id="status"')
    tag = dom[start:dom.index(">", start)]
    return {k: v.strip('"') for k, v in (part.split("=", 1) for part in tag.split()[2:])}


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed "
                    "(Debian: apt-get install chromium)")
def test_the_page_shows_a_simple_shear_run(tmp_path, serve):
    """A Lees-Edwards run has no walls: the page plots the box's p, s, s/p and contacts and
    EKT's simple-shear s/p, with no JavaScript error."""
    out = tmp_path / "box"
    r = run_cli("run", "--kind", "simple_shear", "--n", "300", "--phi", "0.3", "--shear_rate",
                "1.5", "--init_fluct", "1", "--steps", "6000", "--series_every", "500",
                "--profile_every", "1000", "--progress", "false", "--out", str(out))
    assert r.returncode == 0, r.stderr
    rep = get(serve(out) + "/api/run")
    assert rep["params"]["kind"] == "simple_shear" and rep["ekt"]["s_over_p"] > 0
    assert rep["series"]["p"] and rep["series"]["contacts"]
    attrs = page_status(serve(out), tmp_path)
    assert attrs["data-errors"] == "0", attrs
    assert int(attrs["data-drawn"]) == 7, attrs  # all but u' (a box has no gradient profile)
