"""The long-time state of a shear-cell run from its profile history:
where the dense layers sit and whether they move or merge, whether the slip, the core and T
still drift, and the momentum balance that ties the slices' shear stress to the walls'.

    python examples/long_time/analyze.py results/long_time/psi5_e0.50 [more run folders]
        [--out results/long_time/figures]

A run still going is read from its last checkpoint.  Per run it writes <out>/<name>_layers.png
(the volume-fraction kymograph with the dense layers marked, u(y, t), slip, core and T against
time) and <out>/<name>.json with:

* ``layers``: per stretch of 10 % of the run, the number of dense layers and their mean heights.
  A dense layer is a local maximum of the 3-slice running mean of nu, away from the two outer
  slices at each wall, at least LAYER_PROMINENCE above the lowest nu between it and the next
  maximum (so one broad core counts once);
* ``drifts``: the change of each wall's slip, the core volume fraction and T between the two
  halves of the run's last half (the steady criterion's test);
* ``steady_profile``: the first time the profile part of the run's steady criterion holds
  (each wall's slip within STEADY_SLIP V and the core within STEADY_NU between the halves of
  a window of the run's last half, at least STEADY_WINDOW d/V: run.steady_slip_drift,
  run.steady_nu_drift, run.steady_window and run.steady_fraction's defaults), and the first
  time it holds for the halves' change projected over the whole run so far (the change times
  t / (half the window): a drift that would carry the slip by more than the bound since the
  start is not steady);
* ``cooling_slopes``: the log-log slope of the mean T between consecutive octaves of time
  (Haff's law steepens towards -2);
* ``momentum``: the momentum balance of the spheres below mid-gap, d/dt sum(rho nu u dy) =
  s(H/2) - s_bottom: the left side from the history's nu and u (a straight-line fit over the
  last half), the right side from the slices' shear stress at mid-gap and the bottom wall's
  (their means over the same rows).  In a steady flow both vanish; a flow still reorganising
  carries a mid-gap stress above the wall's exactly as fast as the lower half gains momentum.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from ekt.files import write_json
from taichi_shear.folder import RunFolder

LAYER_PROMINENCE = 0.015
"""How far (volume fraction) a dense layer's peak must rise above the dip that separates it
from the next one: above the noise of a 2.5 d/V row (about 0.005 in the core) and well below
the 0.05-0.1 contrast of the two layers seen at e = 0.5."""

COOLING_FROM = 125.0
"""First octave of the cooling slopes (d/V): after the start's transient (the first plateau of
the low-e runs is reached at 50-200 d/V)."""

EDGE_SLICES = 2
"""Slices at each wall left out of the layer search (the wall's own layering)."""


def dense_layers(nu: np.ndarray, y: np.ndarray) -> list[float]:
    """Heights (d) of the dense layers of one profile (see the module doc)."""
    smooth = np.convolve(nu, np.ones(3) / 3.0, mode="same")
    lo, hi = EDGE_SLICES, len(nu) - EDGE_SLICES
    peaks = [k for k in range(lo, hi)
             if smooth[k] >= smooth[max(k - 1, lo)] and smooth[k] >= smooth[min(k + 1, hi - 1)]
             and (k == lo or smooth[k] > smooth[k - 1])]
    kept: list[int] = []
    for k in peaks:  # merge peaks whose separating dip is shallower than the prominence
        if kept:
            dip = smooth[kept[-1]:k + 1].min()
            if min(smooth[kept[-1]], smooth[k]) - dip < LAYER_PROMINENCE:
                if smooth[k] > smooth[kept[-1]]:
                    kept[-1] = k
                continue
        kept.append(k)
    return [float(y[k]) for k in kept]


def layer_summary(h: dict, parts: int = 10) -> list[dict]:
    """Per tenth of the run: its time span, the mean profile's dense layers."""
    out = []
    for rows in np.array_split(np.arange(len(h["step"])), parts):
        if len(rows) == 0:
            continue
        nu = h["nu"][rows].mean(axis=0)
        out.append({"t": [float(h["time"][rows[0]]), float(h["time"][rows[-1]])],
                    "layers_y": dense_layers(nu, h["y"]),
                    "nu_centre": float(nu[len(nu) // 2 - 1: len(nu) // 2 + 1].mean()),
                    "nu_max": float(nu.max())})
    return out


def drifts(h: dict) -> dict:
    """Second quarter against last quarter of the run (the halves of its last half)."""
    n = len(h["step"])
    a, b = np.arange(n // 2, 3 * n // 4), np.arange(3 * n // 4, n)
    t_mean = h["T"].mean(axis=1)
    out = {k: float(h[k][b].mean() - h[k][a].mean()) for k in ("slip_bottom", "slip_top",
                                                               "nu_core")}
    out["T_relative"] = float((t_mean[b].mean() - t_mean[a].mean()) / t_mean[a].mean())
    out["t"] = [float(h["time"][a[0]]), float(h["time"][-1])]
    return out


STEADY_WINDOW, STEADY_SLIP, STEADY_NU = 200.0, 0.02, 0.01
"""The product's default steady window (d/V) and profile bounds (V; volume fraction)."""


def steady_profile(h: dict, fraction: float = 0.5) -> dict:
    """First time (d/V) at which the profile part of the steady criterion holds, with the
    halves' change as it is (``halves``) and projected over the run so far (``projected``);
    None where it never holds.  Windows are whole history rows; each half needs 4 rows."""
    t = np.asarray(h["time"], dtype=float)
    out = {"halves": None, "projected": None}
    for k in range(len(t)):
        window = max(STEADY_WINDOW, fraction * t[k])
        rows = np.nonzero((t > t[k] - window) & (t <= t[k]))[0]
        half = len(rows) // 2
        if t[k] < STEADY_WINDOW or half < 4:
            continue
        a, b = rows[:half], rows[len(rows) - half:]
        change = {q: abs(float(h[q][b].mean() - h[q][a].mean()))
                  for q in ("slip_bottom", "slip_top", "nu_core")}
        bound = {"slip_bottom": STEADY_SLIP, "slip_top": STEADY_SLIP, "nu_core": STEADY_NU}
        for name, scale in (("halves", 1.0), ("projected", t[k] / (0.5 * window))):
            if out[name] is None and all(change[q] * scale <= bound[q] for q in change):
                out[name] = float(t[k])
        if None not in out.values():
            break
    return out


def momentum_balance(h: dict, series: dict, gap: float) -> dict:
    """Both sides of d/dt sum_{y < H/2}(rho nu u dy) = s(H/2) - s_bottom over the last half
    (rho_p = 1, so the mass per volume is nu), with standard errors from 5 blocks."""
    n = len(h["step"])
    rows = np.arange(n // 2, n)
    k = h["nu"].shape[1]
    dy = gap / k
    below = slice(0, k // 2)
    mom = (h["nu"][:, below] * h["u"][:, below]).sum(axis=1) * dy
    t = h["time"][rows]
    slope, _ = np.polyfit(t, mom[rows], 1)
    s_mid = h["s"][:, k // 2 - 1: k // 2 + 1].mean(axis=1)
    # the bottom wall's stress over each row's window, from the series
    s_wall = np.array([np.nanmean(series["s_bottom"][(series["step"] > h["step"][j] -
                                                      (h["step"][1] - h["step"][0]))
                                                     & (series["step"] <= h["step"][j])])
                       for j in rows])
    excess = s_mid[rows] - s_wall
    blocks = np.array_split(np.arange(len(rows)), 5)
    slopes = [np.polyfit(t[b], mom[rows][b], 1)[0] for b in blocks if len(b) > 2]
    return {"dM_dt": float(slope),
            "dM_dt_err": float(np.std(slopes, ddof=1) / np.sqrt(len(slopes))),
            "s_mid_minus_wall": float(excess.mean()),
            "s_mid_minus_wall_err": float(np.std([excess[b].mean() for b in blocks], ddof=1)
                                          / np.sqrt(len(blocks))),
            "s_wall": float(s_wall.mean()), "s_mid": float(s_mid[rows].mean()),
            "t": [float(t[0]), float(t[-1])]}


def cooling_slopes(series: dict, t_from: float = COOLING_FROM) -> list[dict]:
    """The log-log slope of the mean temperature between consecutive octaves of time: the rows
    with t in [t_from 2^k, t_from 2^(k+1)) d/V form bin k (the last one the rest of the run,
    if at least half an octave), and the slope between bins k and k + 1 is
    ln(T_{k+1} / T_k) / ln(t_{k+1} / t_k) with each bin's mean T and mean t.  Haff's law,
    T = T0 / (1 + t/tau)^2, gives -2 t / (t + tau): slopes that steepen towards -2; a power
    law t^a gives a in every pair of full bins."""
    t, T = np.asarray(series["time"], float), np.asarray(series["T"], float)
    bins, lo = [], t_from
    while lo < t[-1]:
        rows = (t >= lo) & (t < 2.0 * lo)
        if rows.sum() >= 2 and t[rows][-1] >= 1.5 * lo:
            bins.append((lo, float(t[rows].mean()), float(T[rows].mean())))
        lo *= 2.0
    return [{"t": (a[0], 2.0 * b[0]), "slope": float(np.log(b[2] / a[2]) / np.log(b[1] / a[1]))}
            for a, b in zip(bins, bins[1:])]


def plot(path: str, name: str, h: dict, gap: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, y = h["time"], h["y"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.3))
    dt = np.diff(t).mean()
    dy = y[1] - y[0]
    te = np.concatenate([[t[0] - dt], t])
    ye = np.concatenate([y - dy / 2, [y[-1] + dy / 2]])
    mesh = axes[0].pcolormesh(te, ye, h["nu"].T, cmap="viridis", shading="flat")
    fig.colorbar(mesh, ax=axes[0], label=r"$\nu$")
    for part in layer_summary(h, 20):
        for yl in part["layers_y"]:
            axes[0].plot(part["t"], [yl, yl], "w-", lw=2)
    axes[0].set(xlabel="t / (d/V)", ylabel="y / d", ylim=(0, gap),
                title=f"{name}: volume fraction (white: dense layers)")
    mesh = axes[1].pcolormesh(te, ye, h["u"].T, cmap="coolwarm", shading="flat")
    fig.colorbar(mesh, ax=axes[1], label="u / V")
    axes[1].set(xlabel="t / (d/V)", ylabel="y / d", ylim=(0, gap), title="u (y, t)")
    ax = axes[2]
    ax.plot(t, h["slip_bottom"], label="slip, bottom (V)")
    ax.plot(t, h["slip_top"], label="slip, top (V)")
    ax.plot(t, h["nu_core"], label=r"core $\nu$")
    tw = ax.twinx()
    tw.semilogy(t, h["T"].mean(axis=1), "k:", label="T (right)")
    tw.set_ylabel(r"slice-mean T / V$^2$")
    ax.set(xlabel="t / (d/V)", title="slip, core and T")
    ax.legend(fontsize=8, loc="center right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def analyze(folder: str, out: str) -> dict:
    f = RunFolder(folder)
    h, series = f.history(), f.series()
    if h is None or len(h["step"]) < 8:
        raise SystemExit(f"{folder}: no profile history (run.history_window = 0?) or too short")
    gap = float(f.params["scene"]["h"])
    name = os.path.basename(os.path.normpath(folder))
    res = {"run": folder, "state": f.state, "t_end": float(h["time"][-1]),
           "step_end": int(h["step"][-1]), "layers": layer_summary(h), "drifts": drifts(h),
           "steady_profile": steady_profile(h),
           "momentum": momentum_balance(h, series, gap),
           "cooling_slopes": cooling_slopes(series)}
    os.makedirs(out, exist_ok=True)
    plot(os.path.join(out, f"{name}_layers.png"), name, h, gap)
    write_json(os.path.join(out, f"{name}.json"), res)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--out", default="results/long_time/figures")
    args = ap.parse_args(argv)
    for folder in args.runs:
        r = analyze(folder, args.out)
        m, d = r["momentum"], r["drifts"]
        print(f"{folder} ({r['state']}, t = {r['t_end']:.0f} d/V):")
        for part in r["layers"][-3:]:
            ys = ", ".join(f"{v:.1f}" for v in part["layers_y"])
            print(f"  t = {part['t'][0]:.0f}-{part['t'][1]:.0f}: {len(part['layers_y'])} dense "
                  f"layer(s) at y = {ys}; nu max {part['nu_max']:.3f}, centre "
                  f"{part['nu_centre']:.3f}")
        print(f"  drift over t = {d['t'][0]:.0f}-{d['t'][1]:.0f}: slip {d['slip_bottom']:+.3f} / "
              f"{d['slip_top']:+.3f} V, core nu {d['nu_core']:+.4f}, T {d['T_relative']:+.1%}")
        sp = r["steady_profile"]
        print("  profile criterion first holds at t = "
              + ", ".join(f"{'never' if v is None else f'{v:.0f} d/V'} ({k})"
                          for k, v in sp.items()))
        print("  log-log slope of T between octaves: " + ", ".join(
            f"{c['slope']:+.2f} ({c['t'][0]:.0f}-{c['t'][1]:.0f})" for c in r["cooling_slopes"]))
        print(f"  momentum below H/2: dM/dt = {m['dM_dt']:.2e} +- {m['dM_dt_err']:.1e}; "
              f"s(H/2) - s_wall = {m['s_mid_minus_wall']:.2e} +- {m['s_mid_minus_wall_err']:.1e}"
              f" (s_wall {m['s_wall']:.2e})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
