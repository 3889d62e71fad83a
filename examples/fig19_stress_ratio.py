"""Fig. 19 of Vescovi et al. (2014): the stress ratio s/p (wall values) against e for
psi = pi/5 and pi/3, DEM and EKT with the paper's modified boundary conditions: Eq. (26) at
psi = pi/5 (nominal mean nu 0.45) and neutral walls at psi = pi/3 (measured mean nu).

    python examples/fig19_stress_ratio.py            # the paper's cell (runs the sweep cases)
    python examples/fig19_stress_ratio.py --quick    # a small cell, a short run (a pipeline check)

Writes <out>/fig19.png and fig19.csv; prints where s/p peaks (paper: e = 0.8 at pi/5).
"""

from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper"))
import common as C  # noqa: E402

E_VALUES = ("0.50", "0.60", "0.70", "0.80", "0.92", "0.98")
GROUPS = (("psi5", "corrected", False, "o"), ("psi3", "neutral", True, "s"))
LONG = [f"psi5_e{e}_long" for e in ("0.50", "0.60", "0.70", "0.80", "0.92", "0.98")]  # fixed 2450 d/V runs
LONG3 = [f"psi3_e{e}_long" for e in E_VALUES]  # fixed 2450 d/V runs


def main(argv=None) -> int:
    args = C.figure_parser(__doc__).parse_args(argv)
    _, out = C.folders(args)
    runs = C.cases_for([f"{g}_e{e}" for g, *_ in GROUPS for e in E_VALUES] + LONG + LONG3, args)
    plt = C.pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.3))
    cols = {}
    for group, bc, measured_nu, mk in GROUPS:
        sel = [runs[f"{group}_e{e}"] for e in E_VALUES]
        e = np.array([r.e for r in sel])
        dem = np.array([r.s_over_p for r in sel])
        err = np.array([r.s_over_p_err() for r in sel])
        ekt = np.array([C.solve_ekt(r, bc, r.nu_measured if measured_nu else None).s_over_p
                        for r in sel])
        tag = C.psi_tag(sel[0].psi)
        ax.errorbar(e, dem, yerr=err, fmt=mk, c="k", mfc="k" if group == "psi5" else "none",
                    label=f"DEM, psi = {tag}")
        ax.plot(e, ekt, mk + "--", c="C0" if group == "psi5" else "C1", mfc="none",
                label=f"EKT ({bc}), psi = {tag}")
        cols.update({f"e_{group}": e, f"s_over_p_dem_{group}": dem, f"err_{group}": err,
                     f"s_over_p_ekt_{group}": ekt})
        print(f"psi = {tag}: DEM s/p = {', '.join(f'{x:.3f}' for x in dem)} "
              f"(peak at e = {e[np.argmax(dem)]:g}); EKT ({bc}) = "
              f"{', '.join(f'{x:.3f}' for x in ekt)} (peak at e = {e[np.argmax(ekt)]:g})")
    longs = [runs[n] for n in LONG]
    ax.errorbar([r.e for r in longs], [r.s_over_p for r in longs],
                yerr=[r.s_over_p_err() for r in longs], fmt="x", c="k", ms=8,
                label=f"DEM, psi = pi/5, after {longs[0].summary['time']:.0f} d/V")
    longs3 = [runs[n] for n in LONG3]
    ax.errorbar([r.e for r in longs3], [r.s_over_p for r in longs3],
                yerr=[r.s_over_p_err() for r in longs3], fmt="+", c="k", ms=9,
                label=f"DEM, psi = pi/3, after {longs3[0].summary['time']:.0f} d/V")
    cols.update({"e_long": [r.e for r in longs], "s_over_p_long": [r.s_over_p for r in longs],
                 "e_long_psi3": [r.e for r in longs3],
                 "s_over_p_long_psi3": [r.s_over_p for r in longs3]})
    for tag, sel in (("pi/5", longs), ("pi/3", longs3)):
        print(f"long runs (psi = {tag}): " + ", ".join(f"e = {r.e:g}: s/p {r.s_over_p:.3f}"
                                                        for r in sel))
    ax.set(xlabel="e", ylabel="s / p", title="stress ratio at the walls")
    ax.legend(fontsize=8)
    C.save(fig, out, "fig19.png")
    C.write_csv(os.path.join(out, "fig19.csv"), cols)
    print(f"figures in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
