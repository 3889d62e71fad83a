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
