"""The two readings of the wall-contact model side by side, psi = pi/5.

    python examples/wall_contact/compare.py [--ewall results/wall_contact]
        [--default results/paper] [--out results/wall_contact/figures]

"gamma": a wall contact keeps the pair's gamma_n (our default; e_wall > e), the runs of
results/paper (psi5_e<e>_long, and for e = 0.2 the series of examples/fig03_temperature.py in
results/paper/figures/T_e0.2.csv); "e": a wall contact has the pair's restitution
(contact.e_wall = e), the runs of examples/wall_contact/sweep.toml.  Both readings start from the
same state (lattice, linear profile, seed 1) and run equally long (20 million steps; 8 million
at e = 0.92, compared with the default run's series over the same times).

Per e and reading it prints and writes (<out>/wall_contact.csv): the mean T over the last 10 % of
the run, the log-log slope of T between 1000-1500 and 2000-2450 d/V, the wall pressure and s/p,
the slip, the core volume fraction (densest quarter of the slices), the slice temperature next
to the walls over the centre's (are the walls hotter?), and the runs' lengths (the profile
numbers are each run's own last 10 %: at e = 0.92 the default run's is from 2400 d/V); and plots
<out>/wall_contact_T.png (T against t, both readings) and <out>/wall_contact_profiles.png.
"""

from __future__ import annotations

import argparse
import csv
import os

import numpy as np

from taichi_shear.folder import RunFolder
from taichi_shear.observers import core_volume_fraction

E_VALUES = (0.2, 0.5, 0.7, 0.92)


def slope(t: np.ndarray, T: np.ndarray, a: tuple, b: tuple) -> float:
    """Log-log slope of T between the means over the time windows a and b (d/V)."""
    ia, ib = (t >= a[0]) & (t < a[1]), (t >= b[0]) & (t < b[1])
    if ia.sum() < 2 or ib.sum() < 2:
        return float("nan")
    return float(np.log(T[ib].mean() / T[ia].mean())
                 / np.log(t[ib].mean() / t[ia].mean()))


def row_of(e: float, reading: str, folder: str | None, series: dict, t_end: float) -> dict:
    """The compared numbers of one run; ``series`` has time and T (and, for a run folder, the
    wall stresses); averages over the last 10 % of [0, t_end]."""
    t, T = series["time"], series["T"]
    last = (t > 0.9 * t_end) & (t <= t_end)
    row = {"e": e, "reading": reading, "t_end": float(t_end), "T": float(T[last].mean()),
           "slope_T": slope(t, T, (1000, 1500), (2000, 2450))}
    if "p_bottom" in series:
        p = 0.5 * (series["p_bottom"][last] + series["p_top"][last])
        s = 0.5 * (series["s_bottom"][last] + series["s_top"][last])
        row.update(p=float(np.nanmean(p)), s_over_p=float(np.nanmean(s) / np.nanmean(p)))
    if folder is not None:
        f = RunFolder(folder)
        prof = f.profile()
        m = (f.summary or {}).get("measurements", {})
        if prof is not None and m:
            row.update(slip=0.5 * (m["slip_bottom"] + m["slip_top"]),
                       nu_core=core_volume_fraction(prof["nu"]),
                       T_wall_over_centre=float(0.5 * (prof["T"][0] + prof["T"][-1])
                                                / prof["T"][9:11].mean()),
                       profile_t=float(f.summary["time"]))
    return row


def collect(ewall: str, default: str) -> tuple[list[dict], dict]:
    rows, curves = [], {}
    for e in E_VALUES:
        new = os.path.join(ewall, f"psi5_e{e:.2f}_ewall")
        if not os.path.exists(os.path.join(new, "summary.json")):
            continue
        fn = RunFolder(new)
        sn = fn.series()
        t_end = float(fn.summary["time"])
        old = os.path.join(default, f"psi5_e{e:.2f}_long")
        if os.path.exists(os.path.join(old, "timeseries.npz")):
            so = RunFolder(old).series()
            # its profile numbers are from its own end (profile_t says when)
            rows.append(row_of(e, "gamma", old, so, t_end))
        else:
            txt = os.path.join(default, "figures", f"T_e{e:g}.csv")
            if os.path.exists(txt):
                tT = np.loadtxt(txt, delimiter=",", comments="#")
                so = {"time": tT[:, 0], "T": tT[:, 1]}
                rows.append(row_of(e, "gamma", None, so, t_end))
        rows.append(row_of(e, "e", new, sn, t_end))
        curves[e] = {"e": (sn["time"], sn["T"]), "gamma": (so["time"], so["T"])}
    return rows, curves


def plot(out: str, curves: dict, ewall: str, default: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    for k, (e, c) in enumerate(sorted(curves.items())):
        for reading, ls in (("gamma", "-"), ("e", "--")):
            t, T = c[reading]
            ok = (t > 0) & (T > 0)
            ax.loglog(t[ok], T[ok], ls, c=f"C{k}",
                      label=f"e = {e}, wall: same {'gamma_n' if reading == 'gamma' else 'e'}")
    ax.set(xlabel="t / (d/V)", ylabel=r"$\bar T$ / V$^2$",
           title=r"mean temperature, $\psi = \pi/5$: the two wall-contact readings")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "wall_contact_T.png"), dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.3), sharey=True)
    for k, e in enumerate(sorted(curves)):
        for reading, folder, mk in (("gamma", os.path.join(default, f"psi5_e{e:.2f}_long"), "o"),
                                    ("e", os.path.join(ewall, f"psi5_e{e:.2f}_ewall"), "s")):
            if not os.path.exists(os.path.join(folder, "profile.npz")):
                continue
            prof = RunFolder(folder).profile()
            for ax, key in zip(axes, ("nu", "u", "T")):
                ax.plot(prof[key], prof["y"], mk + ("-" if reading == "gamma" else "--"),
                        c=f"C{k}", mfc="none", ms=4,
                        label=f"e = {e}, same {'gamma_n' if reading == 'gamma' else 'e'}")
    axes[2].set_xscale("log")
    for ax, label in zip(axes, (r"$\nu$", "u / V", "T / V$^2$")):
        ax.set(xlabel=label)
    axes[0].set_ylabel("y / d")
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "wall_contact_profiles.png"), dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ewall", default="results/wall_contact")
    ap.add_argument("--default", default="results/paper")
    ap.add_argument("--out", default="results/wall_contact/figures")
    args = ap.parse_args(argv)
    rows, curves = collect(args.ewall, args.default)
    if not rows:
        raise SystemExit(f"no finished runs in {args.ewall}")
    os.makedirs(args.out, exist_ok=True)
    keys = ["e", "reading", "t_end", "T", "slope_T", "p", "s_over_p", "slip", "nu_core",
            "T_wall_over_centre", "profile_t"]
    with open(os.path.join(args.out, "wall_contact.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in keys})
    print("| e | wall contact keeps | t (d/V) | T (last 10 %) | slope of T | p | s/p | slip | "
          "core nu | T wall / T centre | profile at t (d/V) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")

    def fmt(r, k, f):
        return f.format(r[k]) if k in r and r[k] == r[k] else "-"

    for r in rows:
        print(f"| {r['e']} | {'gamma_n' if r['reading'] == 'gamma' else 'e'} | "
              f"{r['t_end']:.0f} | {fmt(r, 'T', '{:.3e}')} | {fmt(r, 'slope_T', '{:+.2f}')} | "
              f"{fmt(r, 'p', '{:.3e}')} | {fmt(r, 's_over_p', '{:.3f}')} | "
              f"{fmt(r, 'slip', '{:.3f}')} | {fmt(r, 'nu_core', '{:.3f}')} | "
              f"{fmt(r, 'T_wall_over_centre', '{:.2f}')} | {fmt(r, 'profile_t', '{:.0f}')} |")
    plot(args.out, curves, args.ewall, args.default)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
