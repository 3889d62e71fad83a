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

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper"))
import common as C  # noqa: E402

E_VALUES = ("0.50", "0.70", "0.92")
CASES = [f"psi3_e{e}" for e in E_VALUES]
LONG = {f"psi3_e{e}": f"psi3_e{e}_long" for e in E_VALUES}  # 2450 d/V runs
FIGURES = (("fig15.png", "nu", r"$\nu$", "linear"), ("fig16.png", "u", "u / V", "linear"),
           ("fig17.png", "T", "T / V$^2$", "log"))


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
        C.save(C.profile_figure(plt, runs, longs, ekts, key, label, scale, titles), out, fname)
    cols = C.profile_columns(runs, longs, ekts)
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
