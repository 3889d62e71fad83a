"""Figs. 11-13 of Vescovi et al. (2014): profiles of nu (Fig. 11), u (Fig. 12) and T (Fig. 13)
at psi = pi/5 for e = 0.5, 0.7 and 0.92, DEM against EKT with (a) Richman's slip condition,
Eq. (12), and (b) the corrected slip of Eq. (26).  EKT uses the cell's mean volume fraction.

    python examples/fig11_13_psi5.py            # the paper's cell (runs the sweep cases)
    python examples/fig11_13_psi5.py --quick    # a small cell, a short run (a pipeline check)

Writes <out>/fig11.png, fig12.png, fig13.png and fig11_13.csv (DEM and both EKT profiles on
the DEM slices); prints slip and wall temperature, DEM against both EKT variants.  At e = 0.5
and 0.7 the fixed 2450 d/V runs (crosses) are drawn beside those steady by the criterion.
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper"))
import common as C  # noqa: E402

E_VALUES = ("0.50", "0.70", "0.92")
CASES = [f"psi5_e{e}" for e in E_VALUES]
LONG = {f"psi5_e{e}": f"psi5_e{e}_long" for e in E_VALUES}  # the fixed 2450 d/V runs
BCS = (("richman", "(a) Richman, Eq. (12)"), ("corrected", "(b) Eq. (26)"))
FIGURES = (("fig11.png", "nu", r"$\nu$", "linear"), ("fig12.png", "u", "u / V", "linear"),
           ("fig13.png", "T", "T / V$^2$", "log"))


def main(argv=None) -> int:
    args = C.figure_parser(__doc__).parse_args(argv)
    _, out = C.folders(args)
    got = C.cases_for(CASES + list(LONG.values()), args)
    runs = {n: got[n] for n in CASES}
    longs = {n: got[m] for n, m in LONG.items()}
    ekts = {n: {bc: C.solve_ekt(r, bc) for bc, _ in BCS} for n, r in runs.items()}
    plt = C.pyplot()
    for fname, key, label, scale in FIGURES:
        C.save(C.profile_figure(plt, runs, longs, ekts, key, label, scale, dict(BCS)), out,
               fname)
    cols = C.profile_columns(runs, longs, ekts)
    C.write_csv(os.path.join(out, "fig11_13.csv"), cols)
    print("| e | DEM slip | EKT slip Richman | EKT slip Eq. 26 | DEM T0 | EKT T0 Richman | "
          "EKT T0 Eq. 26 |")
    print("|---|---|---|---|---|---|---|")
    for name, run in runs.items():
        rr, rc = ekts[name]["richman"], ekts[name]["corrected"]
        print(f"| {run.e:g} | {run.wall('slip'):.3f} | {rr.u_w:.3f} | {rc.u_w:.3f} | "
              f"{run.T0:.2e} | {rr.T[0]:.2e} | {rc.T[0]:.2e} |")
    for lr in longs.values():
        print(f"{lr.name}: slip {lr.wall('slip'):.3f}, T0 {lr.T0:.2e}, core nu "
              f"{max(lr.profile['nu']):.3f} after {lr.summary['time']:.0f} d/V")
    print(f"figures in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
