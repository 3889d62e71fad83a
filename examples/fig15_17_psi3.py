"""Figs. 15-17 of Vescovi et al. (2014): profiles of nu (Fig. 15), u (Fig. 16) and T (Fig. 17)
at psi = pi/3 for e = 0.5, 0.7 and 0.92, DEM against EKT with (a) Richman's conditions, Eqs.
(12) and (14), and (b) neutral walls (no slip, no energy flux), both at the measured mean
volume fraction (as in the paper's caption), which excludes the spheres trapped in the gaps.

    python examples/fig15_17_psi3.py            # the paper's cell (runs the sweep cases)
    python examples/fig15_17_psi3.py --quick    # a small cell, a short run (a pipeline check)

Writes <out>/fig15.png, fig16.png, fig17.png and fig15_17.csv.
"""

from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper"))
import common as C  # noqa: E402

E_VALUES = ("0.50", "0.70", "0.92")
CASES = [f"psi3_e{e}" for e in E_VALUES]
LONG = {"psi3_e0.50": "psi3_e0.50_long", "psi3_e0.70": "psi3_e0.70_long"}  # 2450 d/V runs
FIGURES = (("fig15.png", "nu", r"$\nu$", "linear"), ("fig16.png", "u", "u / V", "linear"),
           ("fig17.png", "T", "T / V$^2$", "log"))
LINES = ("--", "-", "-.")


def solutions(run):
    """{"richman": ..., "neutral": ...}: EKT at the measured mean nu."""
    return {"richman": C.solve_ekt(run, "richman", run.nu_measured),
            "neutral": C.solve_ekt(run, "neutral", run.nu_measured)}


def main(argv=None) -> int:
    args = C.figure_parser(__doc__).parse_args(argv)
    _, out = C.folders(args)
    got = C.cases_for(CASES + list(LONG.values()), args)
    runs = {n: got[n] for n in CASES}
    longs = {n: got[m] for n, m in LONG.items()}
    ekts = {n: solutions(r) for n, r in runs.items()}
    titles = {"richman": "(a) Richman, Eqs. (12) and (14)",
              "neutral": "(b) neutral walls, u_w = Q_w = 0"}
    plt = C.pyplot()
    for fname, key, label, scale in FIGURES:
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.3), sharey=True, sharex=True)
        for a, bc in zip(axes, titles):
            for k, (name, run) in enumerate(runs.items()):
                pr = run.profile
                a.errorbar(pr[key], pr["y"], xerr=pr[key + "_err"], fmt="o", ms=4, c=f"C{k}",
                           mfc="none", label=f"DEM {run.label()}")
                if name in longs:
                    lp = longs[name].profile
                    a.plot(lp[key], lp["y"], "x", c=f"C{k}", ms=5,
                           label=f"DEM e = {run.e:g}, {longs[name].summary['time']:.0f} d/V")
                r = ekts[name][bc]
                if r.success:
                    a.plot(getattr(r, key), r.y, LINES[k % 3], c=f"C{k}",
                           label=f"EKT e = {run.e:g}")
            a.set(title=titles[bc], xlabel=label, xscale=scale)
        axes[0].set(ylabel="y / d", ylim=(0, next(iter(runs.values())).h))
        axes[0].legend(fontsize=7)
        C.save(fig, out, fname)
    cols = {}
    for name, run in runs.items():
        tag, y = f"e{run.e:g}", run.profile["y"]
        cols[f"y_{tag}"] = y
        for key in ("nu", "u", "T"):
            cols[f"{key}_dem_{tag}"] = run.profile[key]
            for bc, r in ekts[name].items():
                cols[f"{key}_{bc}_{tag}"] = np.interp(y, r.y, getattr(r, key)) if r.success \
                    else np.full(len(y), np.nan)
        if name in longs:
            for key in ("nu", "u", "T"):
                cols[f"{key}_dem_long_{tag}"] = longs[name].profile[key]
    C.write_csv(os.path.join(out, "fig15_17.csv"), cols)
    print("| e | measured mean nu | DEM slip | DEM s/p | EKT s/p Richman | EKT s/p neutral |"
          " DEM T centre / T wall |")
    print("|---|---|---|---|---|---|---|")
    for name, run in runs.items():
        T = run.profile["T"]
        print(f"| {run.e:g} | {run.nu_measured:.3f} | {run.wall('slip'):.3f} | "
              f"{run.s_over_p:.3f} | {ekts[name]['richman'].s_over_p:.3f} | "
              f"{ekts[name]['neutral'].s_over_p:.3f} | {T[len(T) // 2] / run.T0:.2f} |")
    for lr in longs.values():
        T = lr.profile["T"]
        print(f"{lr.name}: slip {lr.wall('slip'):.3f}, s/p {lr.s_over_p:.3f}, measured mean nu "
              f"{lr.nu_measured:.4f}, T centre / T wall {T[len(T) // 2] / lr.T0:.2f} after "
              f"{lr.summary['time']:.0f} d/V")
    print(f"figures in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
