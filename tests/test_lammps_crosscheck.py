"""The LAMMPS cross-check (examples/lammps_crosscheck): the contact values converted to
LAMMPS's conventions give back taichi-shear's damping, the readers parse LAMMPS's output
formats, the wall sums accumulate as taichi-shear's do, and without ``lmp`` the script says so
and stops cleanly.  With ``lmp`` installed, a short run from one state agrees with ours."""

import importlib.util
import os
import shutil

import numpy as np
import pytest
from conftest import make_params

from taichi_shear.runner import run_job
from taichi_shear.units import SPHERE_MASS, SPHERE_VOLUME

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "..", "examples", "lammps_crosscheck", "crosscheck.py")


def load_script():
    spec = importlib.util.spec_from_file_location("crosscheck", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def small_state(tmp_path, e_wall=None, steps=400):
    p = make_params({"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "seed": 3, "init": "linear",
                     "init_fluct": 0.1}, {"e": 0.7, "e_wall": e_wall},
                    {"steps": steps, "out": str(tmp_path / "state"), "checkpoint_every": 0,
                     "series_every": 200, "profile_every": 200}).validate()
    run_job(p)
    return str(tmp_path / "state" / "final_state.npz"), p


@pytest.mark.parametrize("e_wall", [None, 0.7])
def test_lammps_damping_equals_ours(e_wall):
    """gran/hooke's damping force is m_eff gnl v_n: for a pair of flowing spheres
    (m_eff = m/2) and for a wall contact (m_eff from the chosen wall density) it must be
    taichi-shear's gamma_n v_n; the flat walls' (m_eff = m) likewise."""
    from taichi_shear.simulation import Simulation, derived_contact

    cc = load_script()
    p = make_params({"n": 100, "lx": 10.0, "lz": 6.0, "h": 8.0}, {"e": 0.7, "e_wall": e_wall},
                    {}).validate()
    c = derived_contact(p)
    sim = Simulation(p)
    var = cc.lammps_variables(p, c, sim.scene, c["dt"], 1000, 100)
    m, m_w = SPHERE_MASS, var["wallrho"] * SPHERE_VOLUME
    assert var["gnl"] * m / 2 == pytest.approx(c["gamma_n"], rel=1e-12)
    assert var["gnl"] * m * m_w / (m + m_w) == pytest.approx(c["gamma_n_wall"], rel=1e-12)
    assert var["gnw"] * m == pytest.approx(c["gamma_n_wall"], rel=1e-12)
    assert var["ylo"] == -1.0 and var["yhi"] == 9.0 and var["vtop"] == 1.0


def test_readers_and_wall_sums(tmp_path):
    """A dump and a fix ave/time file in LAMMPS's formats are read back; the wall sums of the
    snapshots are the running sums of the interval means times the interval."""
    cc = load_script()
    every = 10
    with open(tmp_path / "wall_forces.txt", "w") as fh:
        fh.write("# Time-averaged data for fix wallf\n# TimeStep c_fb[1] c_fb[2] c_fb[3] "
                 "c_ft[1] c_ft[2] c_ft[3]\n")
        fh.write("10 1 -2 0 -1 2 0\n20 3 -4 0 -3 4 0\n")
    x = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    v = np.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])
    with open(tmp_path / "flow.dump", "w") as fh:
        for step in (0, 10, 20):
            fh.write(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n2\n"
                     "ITEM: BOX BOUNDS pp ff pp\n0 10\n-1 9\n0 6\n"
                     "ITEM: ATOMS id x y z vx vy vz\n")
            for k in (1, 0):  # unsorted, as several ranks write them
                fh.write(f"{k + 1} " + " ".join(repr(float(a)) for a in (*x[k], *v[k])) + "\n")
    walls = (np.array([[9.95, -0.5, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
    snaps = list(cc.lammps_snapshots(str(tmp_path), walls, 1000, 0.01, every, 10.0))
    assert [s.step for s in snaps] == [1000, 1010, 1020]
    np.testing.assert_array_equal(snaps[1].x[:2], x)
    np.testing.assert_array_equal(snaps[2].v[:2], v)
    np.testing.assert_allclose(snaps[1].x[2], [(9.95 + 10 * 0.01) % 10.0, -0.5, 1.0])
    np.testing.assert_allclose(snaps[2].wall_sums, [[40, -60, 0], [-40, 60, 0]])
    assert snaps[2].wall_steps == 20 and np.all(snaps[0].wall_sums == 0)


def test_without_lammps_the_script_says_so(tmp_path, monkeypatch, capsys):
    cc = load_script()
    state, _ = small_state(tmp_path)
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert cc.main([state, "--steps", "100", "--out", str(tmp_path / "cc")]) == 0
    out = capsys.readouterr().out
    assert "lmp not found" in out and "gnl=" in out
    assert not os.path.exists(tmp_path / "cc")


@pytest.mark.skipif(shutil.which("lmp") is None,
                    reason="LAMMPS (lmp) is not installed: apt-get install -y lammps")
def test_short_run_agrees_with_lammps(tmp_path):
    """From one state, 600 steps (20 contact times, 0.07 d/V) with the same dashpot velocity:
    the two codes' trajectories have not yet parted (they differ by the force-sum order and
    rounding only), so the mean temperature and the wall pressures agree within 1 %."""
    cc = load_script()
    state, _ = small_state(tmp_path, steps=2000)
    out = tmp_path / "cc"
    assert cc.main([state, "--steps", "600", "--every", "100", "--replicas", "1",
                    "--ranks", "1", "--dashpot", "half_step", "--out", str(out)]) == 0
    import json

    rows = {r["quantity"]: r for r in json.load(open(out / "crosscheck.json"))["rows"]}
    for k in ("T", "p_bottom", "p_top"):
        a, b = rows[k]["taichi_shear"], rows[k]["lammps"]
        assert abs(a - b) <= 0.01 * abs(a), (k, a, b)
    # a rerun of a finished replica reads both codes' saved results: the same rows without
    # running either code again (LAMMPS's dump is gone)
    os.remove(out / "replica_0" / "flow.dump")
    assert cc.main([state, "--steps", "600", "--every", "100", "--replicas", "1",
                    "--ranks", "1", "--dashpot", "half_step", "--out", str(out)]) == 0
    again = {r["quantity"]: r for r in json.load(open(out / "crosscheck.json"))["rows"]}
    for k in ("T", "p_bottom", "s/p", "nu_core"):
        assert again[k]["taichi_shear"] == rows[k]["taichi_shear"]
        assert again[k]["lammps"] == rows[k]["lammps"]
