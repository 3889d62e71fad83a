"""The analysis behind docs/reproduction.md's low-e sections (examples/long_time/analyze.py):
the dense-layer finder counts one broad core once, two separated layers twice and ignores
bumps below its prominence; the momentum balance's two sides agree on a history built to obey
it and vanish on a steady one."""

import importlib.util
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def load(path):
    spec = importlib.util.spec_from_file_location(os.path.basename(path)[:-3], path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


AN = load(os.path.join(HERE, "..", "examples", "long_time", "analyze.py"))
Y = (np.arange(20) + 0.5) * 0.9


def test_dense_layers():
    core = 0.45 + 0.08 * np.exp(-((Y - 9.0) / 3.0) ** 2)
    assert AN.dense_layers(core, Y) == [float(Y[9])]
    two = 0.44 + 0.08 * (np.exp(-((Y - 3.0) / 1.2) ** 2) + np.exp(-((Y - 15.0) / 1.2) ** 2))
    got = AN.dense_layers(two, Y)
    assert len(got) == 2 and abs(got[0] - 3.0) < 1.0 and abs(got[1] - 15.0) < 1.0
    # bumps of 0.005 on a broad core (a row's noise) do not make more layers
    bumpy = core + 0.005 * np.cos(np.arange(20) * np.pi)
    assert len(AN.dense_layers(bumpy, Y)) == 1


def history(rate, rows=60, k=20, gap=18.0):
    """A history whose lower half gains momentum at ``rate`` per unit time while the mid-gap
    stress exceeds the bottom wall's by ``rate``: the balance holds exactly."""
    t = np.arange(1, rows + 1) * 2.5
    step = np.arange(1, rows + 1) * 20000
    nu = np.full((rows, k), 0.5)
    dy = gap / k
    u = np.tile(np.linspace(0.05, 0.95, k), (rows, 1))
    # raise the lower half's u uniformly so that sum(nu u dy) grows at ``rate``
    u[:, : k // 2] += (rate * t / (0.5 * dy * (k // 2)))[:, None]
    s = np.full((rows, k), 1e-3 + rate)
    h = {"step": step, "time": t, "nu": nu, "u": u, "s": s, "T": np.full((rows, k), 1e-3),
         "slip_bottom": np.zeros(rows), "slip_top": np.zeros(rows), "nu_core": np.zeros(rows),
         "y": (np.arange(k) + 0.5) * dy}
    series_step = np.arange(1, rows * 20 + 1) * 1000
    series = {"step": series_step, "s_bottom": np.full(len(series_step), 1e-3)}
    return h, series


def test_momentum_balance_sides_agree():
    for rate in (0.0, 2e-4):
        h, series = history(rate)
        m = AN.momentum_balance(h, series, 18.0)
        assert abs(m["dM_dt"] - rate) < 1e-12 and abs(m["s_mid_minus_wall"] - rate) < 1e-12


def test_steady_profile_halves_and_projected():
    """A flat history holds both readings as soon as the window allows (200 d/V).  A slip that
    drifts by 0.12 V per 1000 d/V (e = 0.6's was ~0.09) passes the halves' 0.02 V at once
    (its halves 100 d/V apart differ by 0.012 V) but never the projected reading: the drift
    times the run so far exceeds 0.02 V from 167 d/V on."""
    t = np.arange(1, 801) * 2.5  # 2000 d/V in 2.5 d/V rows
    flat = {"time": t, "slip_bottom": np.full(len(t), 0.3), "slip_top": np.full(len(t), 0.3),
            "nu_core": np.full(len(t), 0.6)}
    got = AN.steady_profile(flat)
    assert got["halves"] == got["projected"] == 200.0
    drifting = dict(flat, slip_top=0.3 + 1.2e-4 * t)
    got = AN.steady_profile(drifting)
    assert got["halves"] == 200.0 and got["projected"] is None


def test_cooling_slopes_of_a_power_law_and_of_haff_law():
    """Octave bins of a power law are self-similar, so t^-2 gives -2 to rounding between full
    bins; Haff's law with tau = 100 d/V gives slopes that steepen towards -2, each near the
    local -2 t / (t + tau) at the bins' times (within 0.05: the bins' means are not the law at
    one time)."""
    t = np.arange(1, 400001) * 0.01  # 4000 d/V, even rows
    got = AN.cooling_slopes({"time": t, "T": t ** -2.0})
    assert len(got) == 4 and all(abs(c["slope"] + 2.0) < 1e-3 for c in got)
    tau = 100.0
    got = AN.cooling_slopes({"time": t, "T": 1e-3 / (1 + t / tau) ** 2})
    slopes = [c["slope"] for c in got]
    assert all(b < a for a, b in zip(slopes, slopes[1:])) and slopes[-1] > -2.0
    for c in got:
        mid = np.sqrt(c["t"][0] * c["t"][1])
        assert abs(c["slope"] + 2 * mid / (mid + tau)) < 0.05
