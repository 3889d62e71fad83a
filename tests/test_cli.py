"""``taichi-shear run`` end to end: outputs written and readable, bad input refused up front."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from taichi_shear.io import read_state, read_xyz

HERE = os.path.dirname(os.path.abspath(__file__))
QUICK = os.path.join(HERE, "..", "examples", "quick_shear.toml")


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "taichi_shear.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_figures_false_writes_the_data_files_and_no_picture(tmp_path):
    """run.figures = false: the same data files, no PNG (a sweep's short cases skip drawing);
    it is a resume-safe output setting (the trajectory does not read it)."""
    from taichi_shear.params import RESUME_SAFE

    out = tmp_path / "run"
    r = run_cli("run", "--n", "300", "--lx", "8", "--lz", "6", "--h", "6", "--init", "linear",
                "--steps", "2000", "--series_every", "500", "--profile_every", "500",
                "--sample_from", "0", "--history_window", "1", "--figures", "false",
                "--progress", "false", "--out", str(out))
    assert r.returncode == 0, r.stderr
    for name in ("summary.json", "profile.csv", "profile.npz", "timeseries.csv", "history.npz"):
        assert (out / name).stat().st_size > 0, name
    assert not [f for f in os.listdir(out) if f.endswith(".png")], os.listdir(out)
    assert "run.figures" in RESUME_SAFE


def test_run_writes_all_outputs(tmp_path):
    out = tmp_path / "run"
    r = run_cli("run", QUICK, "--steps", "3000", "--series_every", "500", "--profile_every", "500",
                "--sample_from", "0", "--out", str(out),
                "--n", "1500")
    assert r.returncode == 0, r.stderr
    assert "steps/s" in r.stderr  # progress line
    for name in ("summary.json", "final_state.npz", "final_state.xyz", "final_state.vtk",
                 "profile.csv", "profile.npz", "profile.png", "timeseries.csv", "checkpoint.npz"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["step"] == 3000
    assert summary["contact"]["t_c_over_dt"] == 30.0
    assert summary["contact"]["e_wall"] > summary["contact"]["e"]
    assert summary["scene"]["n_wall"] == 340
    assert summary["timings"]["steps_per_s"] > 0
    state, meta = read_state(str(out / "final_state.npz"))
    species, x, v, comment = read_xyz(str(out / "final_state.xyz"))
    assert np.allclose(x, state["x"]) and np.allclose(v, state["v"])
    assert (species == "F").sum() == 1500 and (species == "T").sum() == 170
    assert 'Lattice="20 0 0 0 20 0 0 0 10"' in comment
    prof = np.genfromtxt(out / "profile.csv", delimiter=",", names=True, skip_header=1)
    assert len(prof) == 20 and np.all(np.isfinite(prof["u"]))
    assert not [f for f in os.listdir(out) if f.startswith(".tmp")]  # no half-written files
    vtk = (out / "final_state.vtk").read_text().splitlines()
    assert vtk[0].startswith("# vtk DataFile") and vtk[4] == f"POINTS {1500 + 340} double"
    pts = np.array([[float(t) for t in line.split()] for line in vtk[5:5 + 1840]])
    assert np.allclose(pts, state["x"], rtol=1e-9)


def test_bad_input_is_refused_before_any_work(tmp_path):
    out = tmp_path / "never"
    r = run_cli("run", "--e", "1.5", "--out", str(out))
    assert r.returncode == 2
    assert "contact.e = 1.5" in r.stderr and "(0, 1]" in r.stderr
    assert not out.exists()
    r = run_cli("run", "--colour", "red")
    assert r.returncode != 0


@pytest.mark.slow
def test_plot_with_ekt_overlay(tmp_path):
    out = tmp_path / "run"
    r = run_cli("run", QUICK, "--steps", "2000", "--series_every", "500", "--profile_every", "500",
                "--sample_from", "0", "--out", str(out), "--progress", "false")
    assert r.returncode == 0, r.stderr
    r = run_cli("plot", str(out), "--ekt", "corrected")
    assert r.returncode == 0, r.stderr
    assert (out / "profiles_ekt.png").stat().st_size > 1000


def test_arch_gpu_runs_the_parallel_path_or_falls_back_to_the_cpu(tmp_path):
    """--arch gpu picks CUDA, else Vulkan, else the CPU with a warning (never a crash); the
    parallel stepping mode runs either way."""
    out = tmp_path / "gpu"
    r = run_cli("run", QUICK, "--arch", "gpu", "--steps", "300", "--n", "500", "--series_every",
                "100", "--profile_every", "100", "--out", str(out), "--progress", "false")
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mode"] == "parallel" and summary["step"] == 300
    assert summary["backend"]["backend"] in ("x64", "arm64", "cuda", "vulkan")


def test_export_writes_a_lammps_data_file_of_the_exact_state(tmp_path):
    """The paper's cell as LAMMPS reads it: 3132 flowing atoms of type 1, 170 + 170 wall atoms
    of types 2 and 3, positions and velocities exactly the saved ones (17 digits), the box."""
    from taichi_shear.export import read_lammps_data

    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "taichi_shear.cli", "run", "--steps", "200",
                        "--init", "linear", "--out", str(out), "--progress", "false"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    data = tmp_path / "cell.data"
    r = subprocess.run([sys.executable, "-m", "taichi_shear.cli", "export",
                        str(out / "final_state.npz"), "--lammps", str(data)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    state, _ = read_state(str(out / "final_state.npz"))
    got = read_lammps_data(str(data))
    assert list(np.bincount(got["type"])[1:]) == [3132, 170, 170]
    assert list(got["id"]) == list(range(1, len(state["x"]) + 1))
    np.testing.assert_array_equal(got["x"], state["x"])
    np.testing.assert_array_equal(got["v"], state["v"])
    assert got["box"] == {"x": (0.0, 20.0), "y": (-1.0, 19.0), "z": (0.0, 10.0)}
    bad = subprocess.run([sys.executable, "-m", "taichi_shear.cli", "export", str(data),
                          "--lammps", str(tmp_path / "x.data")], capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


def test_the_run_reports_its_compile_apart_and_says_when_kernels_came_from_the_cache(tmp_path):
    """In a fresh offline cache the stepping kernel is compiled; the same run again reads it
    from the cache and says so; the final line and summary.json give the compile apart from
    the stepping, with the kernels compiled and read (jit.CompileClock)."""
    env = {**os.environ, "TI_OFFLINE_CACHE_FILE_PATH": str(tmp_path / "cache")}
    args = [sys.executable, "-m", "taichi_shear.cli", "run", "--n", "300", "--lx", "8", "--lz",
            "6", "--h", "6", "--init", "linear", "--steps", "2000", "--series_every", "500",
            "--profile_every", "500", "--figures", "false", "--overwrite", "--out",
            str(tmp_path / "run")]
    first, second = (subprocess.run(args, capture_output=True, text=True, env=env, timeout=600)
                     for _ in range(2))
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    assert "compiling the stepping kernel" in first.stderr
    assert "(compiled;" in first.stderr and "(from the cache)" not in first.stderr
    assert "(from the cache)" in second.stderr
    assert ", 0 from the cache)" in first.stdout and "0 kernels compiled" in second.stdout
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    t = summary["timings"]
    assert t["kernels_compiled"] == 0 and t["kernels_from_cache"] >= 5 and t["jit_s"] > 0
    assert summary["kernel_build"] == "quick"  # the suite's build (tests/conftest.py)
    m = summary["machine"]
    assert {"vendor", "instruction_sets", "numpy", "numpy_power_path", "libc"} <= set(m)


def test_an_unknown_command_is_named_with_the_commands_there_are():
    r = run_cli("frobnicate")
    assert r.returncode == 2
    assert "unknown command 'frobnicate'" in r.stderr and "run, bench, params" in r.stderr
