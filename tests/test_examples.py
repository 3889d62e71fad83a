"""The examples' quick modes run and give physically sensible outputs."""

import os
import subprocess
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
EXAMPLES = os.path.join(HERE, "..", "examples")


@pytest.mark.slow
def test_fig03_quick(tmp_path):
    r = subprocess.run([sys.executable, os.path.join(EXAMPLES, "fig03_temperature.py"),
                        "--quick", "--out", str(tmp_path)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "fig03.png").stat().st_size > 1000
    T = {e: np.loadtxt(tmp_path / f"T_e{e}.csv", delimiter=",") for e in (0.2, 0.7, 0.98)}
    for data in T.values():
        assert data.shape[1] == 2 and np.all(data[:, 1] > 0) and np.all(np.diff(data[:, 0]) > 0)
    # the most inelastic flow cools the most; at e = 0.2 the temperature falls by more than half
    assert T[0.2][-1, 1] < T[0.7][-1, 1] < T[0.98][-1, 1]
    assert T[0.2][-1, 1] < 0.5 * T[0.2][0, 1]


@pytest.mark.slow
def test_fig10_quick(tmp_path):
    """Kinetic theory's f1 and f2 against a short bounded-shear run: the pressure closure should
    hold to tens of percent (the paper's point in Fig. 10); a wrong stress, temperature or
    volume fraction would miss it by far more."""
    r = subprocess.run([sys.executable, os.path.join(EXAMPLES, "fig10_closures.py"), "--quick",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "fig10.png").stat().st_size > 1000
    data = np.genfromtxt(tmp_path / "fig10.csv", delimiter=",", names=True)
    ratio1 = data["p_over_T"] / data["f1"]
    ratio2 = data["s_over_sqrtT_du"] / data["f2"]
    assert 0.7 < np.median(ratio1) < 1.4
    assert np.all(ratio2 > 1 / 3) and np.all(ratio2 < 3)


# ---------------------------------------------------------------- the paper's figure scripts
# Their --quick mode runs examples/paper/sweep_quick.toml (the sweep's case names in a small
# cell, 5 d/V): far from steady, so the checks are of the pipeline and of what must hold in any
# sheared cell, not of the paper's numbers (those are in docs/reproduction.md).


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory):
    """One results folder shared by the figure scripts, so each quick case runs once."""
    return tmp_path_factory.mktemp("paper_quick")


def figure(script, results, *extra):
    out = results / "figures"
    r = subprocess.run([sys.executable, os.path.join(EXAMPLES, script), "--quick", "--results",
                        str(results), "--out", str(out), "--jobs", "2", *extra],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    return out, r.stdout


def csv(path):
    return np.genfromtxt(path, delimiter=",", names=True, deletechars="")


@pytest.mark.slow
def test_fig04_quick_slicings_agree(quick_results):
    out, text = figure("fig04_profiles.py", quick_results)
    assert (out / "fig04.png").stat().st_size > 1000 and "core volume fraction" in text
    d = csv(out / "fig04.csv")
    nu20 = d["nu20"][~np.isnan(d["nu20"])]
    nu40 = d["nu40"]
    assert len(nu40) == 2 * len(nu20)
    # the two runs share a trajectory (same seed) and sampling steps, and slab volume fractions
    # are exact, so each coarse slice is the mean of its two fine slices up to rounding
    np.testing.assert_allclose(nu20, 0.5 * (nu40[0::2] + nu40[1::2]), rtol=1e-6)  # CSV: 8 digits
    u20 = d["u20"][:len(nu20)]
    assert 0 < u20[0] < u20[-1] < 1 and np.all(d["T20"][:len(nu20)] > 0)


@pytest.mark.slow
def test_fig11_13_quick(quick_results):
    out, text = figure("fig11_13_psi5.py", quick_results)
    for f in ("fig11.png", "fig12.png", "fig13.png"):
        assert (out / f).stat().st_size > 1000
    d = csv(out / "fig11_13.csv")
    for e in ("0.5", "0.7", "0.92"):
        for bc in ("richman", "corrected"):
            assert np.all(np.isfinite(d[f"nu_{bc}_e{e}"]))  # every EKT solution converged
        assert np.all((d[f"u_dem_e{e}"] > 0) & (d[f"u_dem_e{e}"] < 1))
    assert sum(line.startswith("| 0.") for line in text.splitlines()) == 3  # a row per e


@pytest.mark.slow
def test_fig14_quick(quick_results):
    out, _ = figure("fig14_slip.py", quick_results)
    d = csv(out / "fig14.csv")
    assert len(d) == 6 and np.all((d["slip_dem"] > 0) & (d["slip_dem"] < 0.5))
    np.testing.assert_allclose(d["eq26"], np.exp(7.3 - 8.6 * d["e"]), rtol=1e-6)
    # EKT with Eq. (26) has more slip than Richman's condition at e = 0.5 (the correction is
    # exp(7.3 - 4.3) = 20 there) and less at e = 0.98 (0.32)
    assert d["slip_ekt_eq26"][0] > d["slip_ekt_richman"][0]
    assert d["slip_ekt_eq26"][-1] < d["slip_ekt_richman"][-1]
    assert np.all(np.isfinite(d["ratio_over_h"]) & (d["ratio_over_h"] > 0))


@pytest.mark.slow
def test_fig15_17_quick(quick_results):
    out, _ = figure("fig15_17_psi3.py", quick_results)
    d = csv(out / "fig15_17.csv")
    for e in ("0.5", "0.7", "0.92"):
        # neutral walls: no slip, so the EKT velocity runs from 0 to 1 across the gap
        u = d[f"u_neutral_e{e}"]
        assert np.all(np.diff(u) > 0) and u[0] < 0.1 and u[-1] > 0.9


@pytest.mark.slow
def test_fig18_quick(quick_results):
    out, text = figure("fig18_walls.py", quick_results)
    d = csv(out / "fig18.csv")
    e = d["e"][~np.isnan(d["e"])]
    assert len(e) == 6
    # psi = pi/3 walls trap spheres in their gaps even in a short run
    assert np.all(d["delta_count"][:6] > 0) and np.all(d["trapped_per_wall"][:6] >= 1)
    # trapped spheres lower the mean of the 0..H profile below its untrapped value
    assert np.all(d["delta_eq27"][:6] > 0)
    assert np.all(np.isfinite(d["nu_disordered"]))


@pytest.mark.slow
def test_fig19_quick(quick_results):
    out, text = figure("fig19_stress_ratio.py", quick_results)
    d = csv(out / "fig19.csv")
    for g in ("psi5", "psi3"):
        assert np.all((d[f"s_over_p_dem_{g}"] > 0.05) & (d[f"s_over_p_dem_{g}"] < 1.0))
    # EKT alone (at the quick cell's mean nu and gap) reproduces the paper's shape: s/p peaks
    # inside the range at psi = pi/5 (Eq. 26) and falls with e at pi/3 (neutral walls)
    ekt5, ekt3 = d["s_over_p_ekt_psi5"], d["s_over_p_ekt_psi3"]
    assert 0 < np.argmax(ekt5) < 5
    assert np.all(np.diff(ekt3) < 0)


@pytest.mark.slow
def test_initial_states_quick(quick_results):
    out, text = figure("initial_states.py", quick_results)
    assert (out / "initial_states.png").stat().st_size > 1000
    assert "from linear" in text and "from rest + noise" in text
    d = csv(out / "initial_states.csv")
    # from rest the cell is sheared only through the top wall in 10 d/V: the lower half
    # barely moves, while the linear start keeps its profile
    half = len(d) // 2
    assert np.all(d["u_rest"][:half] < d["u_linear"][:half])
    assert np.all(d["u_rest_noise"][:half] < d["u_linear"][:half])


@pytest.mark.slow
def test_movies_quick(quick_results):
    out, text = figure("movies.py", quick_results)
    import imageio.v3 as iio

    for name in ("trapped_psi3.mp4", "s_shape_psi5.mp4"):
        frames = iio.imread(out / name)  # (frames, height, width, 3)
        assert frames.shape[0] == 4 and frames.shape[1] == 270 and frames.std() > 10


def test_script_api_example(tmp_path):
    """The README's script: by hand (Simulation + Measurements + LiveViewer + an observer of
    its own) and as a job read back through RunFolder; the two runs are the same trajectory,
    so they must measure the same mean temperature (to the 4 digits printed)."""
    r = subprocess.run([sys.executable, os.path.join(EXAMPLES, "script_api.py"), "--steps",
                        "6000", "--out", str(tmp_path)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    by_hand = r.stdout.split("by hand: ")[1]
    job = r.stdout.split("as a job: ")[1]
    assert "6000 steps" in by_hand and "6 samples of our own observer" in by_hand
    assert job.startswith("done, 6000 steps") and "scene 300 spheres" in job
    assert (tmp_path / "by_hand" / "latest.png").stat().st_size > 1000
    import json

    summary = json.loads((tmp_path / "job" / "summary.json").read_text())
    t_hand = float(by_hand.split("mean T ")[1].split()[0])
    assert t_hand == pytest.approx(summary["measurements"]["T"], rel=1e-3)  # printed to 4 digits


@pytest.mark.slow
def test_haff_cooling_quick(tmp_path):
    r = subprocess.run([sys.executable, os.path.join(EXAMPLES, "haff_cooling.py"), "--quick",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    rows = np.genfromtxt(tmp_path / "cooling.csv", delimiter=",", names=True)
    assert len(rows) == 2 and np.all(np.abs(rows["ratio"] - 1) < 0.1)
    assert (tmp_path / "haff.png").stat().st_size > 1000


@pytest.mark.slow
def test_simple_shear_figures_quick(tmp_path):
    """The quick map (4 cases of 300 spheres through the sweep tool) and Figs. 5-10 from it:
    every figure is written, the table has a row per case, and the DEM's s/p lies within 25 %
    of EKT's (a short, small run: the full map's agreement is in docs/simple_shear.md)."""
    import csv

    r = subprocess.run([sys.executable, os.path.join(EXAMPLES, "simple_shear", "figures.py"),
                        "--quick", "--results", str(tmp_path / "map")],
                       capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-3000:]
    figs = tmp_path / "map" / "figures"
    for k in range(5, 11):
        assert (figs / f"fig{k:02d}.png").stat().st_size > 10_000
    with open(figs / "table.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4
    for row in rows:
        ratio = float(row["s_over_p"]) / float(row["s_over_p_ekt"])
        assert 0.75 < ratio < 1.25, row
