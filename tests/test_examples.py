"""The examples' quick modes run and give physically sensible outputs."""

import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
EXAMPLES = os.path.join(HERE, "..", "examples")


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
