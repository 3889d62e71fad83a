"""Matplotlib figures, drawn off-screen with the Agg backend."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ekt.files import save_figure  # noqa: E402
from ekt.plots import plot_ekt  # noqa: E402,F401  (the EKT figure lives with the theory)


def plot_run(path: str, profile: dict, x: np.ndarray, v: np.ndarray, scene) -> None:
    """One PNG: a side view of the cell (x-y, spheres coloured by x-velocity) beside the
    time-averaged profiles of volume fraction, u (V) and T (V^2) across the gap, with their
    block-averaged error bars (``profile``: the dict of Measurements.results()["profile"])."""
    h = scene.gap
    fig, axes = plt.subplots(1, 4, figsize=(15, 4.2),
                             gridspec_kw={"width_ratios": [2.2, 1, 1, 1]})
    ax = axes[0]
    lo, hi = 0.0, max(1.0, scene.wall_speed)
    if scene.shear_rate:  # a sliding box: u runs from -U/2 to U/2
        hi = 0.5 * scene.shear_rate * scene.box[1]
        lo = -hi
    sc = ax.scatter(x[:, 0], x[:, 1], c=v[:, 0], s=6, cmap="viridis", vmin=lo, vmax=hi)
    walls = scene.x[scene.n_flow:]
    ax.scatter(walls[:, 0], walls[:, 1], s=6, c="0.5")
    ax.set(xlim=(0, scene.box[0]), ylim=(scene.y_lo, scene.y_hi), aspect="equal",
           xlabel="x / d", ylabel="y / d", title=f"side view, N = {scene.n_flow}")
    fig.colorbar(sc, ax=ax, label="$v_x$ / V", shrink=0.8)
    y = profile["y"]
    for a, key, label, color in ((axes[1], "nu", r"$\nu$", "C2"), (axes[2], "u", "u / V", "C0"),
                                 (axes[3], "T", "T / V$^2$", "C3")):
        a.errorbar(profile[key], y, xerr=profile.get(key + "_err"), fmt="o-", ms=3, color=color)
        a.set(xlabel=label, ylim=(0, h))
    axes[1].axvline(0.49, ls="--", c="0.6", lw=0.8)
    axes[1].set(ylabel="y / d", title="volume fraction")
    axes[2].set(title="mean velocity")
    axes[3].set(title="granular temperature")
    fig.tight_layout()
    save_figure(fig, path)


def plot_profiles(path: str, profile: dict, h: float, ekt=None, label: str = "DEM") -> None:
    """Volume fraction, velocity and temperature profiles of a run (with error bars), and the
    EKT curves of ``ekt`` (an ekt.EKTResult or a list of them) overlaid when given."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2), sharey=True)
    y = profile["y"]
    for a, key in zip(axes, ("nu", "u", "T")):
        a.errorbar(profile[key], y, xerr=profile.get(key + "_err"), fmt="o", ms=4, label=label)
    for r in ([] if ekt is None else ekt if isinstance(ekt, (list, tuple)) else [ekt]):
        if r.success:
            tag = f"EKT e = {r.e:g}, {r.bc}"
            axes[0].plot(r.nu, r.y, "-", label=tag)
            axes[1].plot(r.u, r.y, "-")
            axes[2].plot(r.T, r.y, "-")
    axes[0].axvline(0.49, ls="--", c="0.6", lw=0.8)
    axes[0].set(xlabel=r"$\nu$", ylabel="y / d", ylim=(0, h), title="volume fraction")
    axes[1].set(xlabel="u / V", title="velocity")
    axes[2].set(xlabel="T / V$^2$", title="temperature")
    axes[0].legend(fontsize=8)
    _save(fig, path)


def plot_temperature_history(path: str, time: np.ndarray, temperature: np.ndarray,
                             haff: bool = False) -> None:
    """The space-averaged temperature against time on log-log axes (the paper's Fig. 3); with
    ``haff`` a line of slope -2 (Haff's law) through the last point."""
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    ok = (time > 0) & (temperature > 0)
    ax.loglog(time[ok], temperature[ok], "-")
    if haff and ok.sum() > 1:
        t1, T1 = time[ok][-1], temperature[ok][-1]
        tt = np.array([time[ok][0], t1])
        ax.loglog(tt, T1 * (tt / t1) ** -2.0, "--", c="0.4", label="slope -2")
        ax.legend()
    ax.set(xlabel="t / (d/V)", ylabel=r"$\bar T$ / V$^2$", title="mean granular temperature")
    _save(fig, path)


def plot_history(path: str, hist: dict, h: float) -> None:
    """Kymographs of the profile history (volume fraction and u against y and time) and the
    slips and core volume fraction against time: where the dense layers sit, and whether
    they move, merge or stay."""
    t, y = np.asarray(hist["time"]), np.asarray(hist["y"])
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    dt = np.diff(t).mean() if len(t) > 1 else 1.0
    edges_t = np.concatenate([[t[0] - dt], t])
    dy = y[1] - y[0] if len(y) > 1 else h
    edges_y = np.concatenate([y - dy / 2, [y[-1] + dy / 2]])
    for ax, key, label, cmap in ((axes[0], "nu", r"$\nu$", "viridis"),
                                 (axes[1], "u", "u / V", "coolwarm")):
        mesh = ax.pcolormesh(edges_t, edges_y, np.asarray(hist[key]).T, cmap=cmap,
                             shading="flat")
        fig.colorbar(mesh, ax=ax, label=label)
        ax.set(xlabel="t / (d/V)", ylabel="y / d", ylim=(0, h), title=label + " (y, t)")
    ax = axes[2]
    ax.plot(t, hist["slip_bottom"], label="slip, bottom")
    ax.plot(t, hist["slip_top"], label="slip, top")
    ax.plot(t, hist["nu_core"], label=r"core $\nu$")
    ax.set(xlabel="t / (d/V)", title="slip (V) and core volume fraction")
    ax.legend(fontsize=8)
    _save(fig, path)


def _save(fig, path: str) -> None:
    fig.tight_layout()
    save_figure(fig, path)
