"""Fig. 14 of Vescovi et al. (2014) at psi = pi/5: (a) the slip velocity against e, DEM and
EKT (Richman's Eq. 12 and the corrected Eq. 26); (b) the measured u_w p / (T0^1/2 s) over h of
Eq. (13), against the correction exp(7.3 - 8.6 e) of Eq. (26).

    python examples/fig14_slip.py            # the paper's cell (runs the sweep cases)
    python examples/fig14_slip.py --quick    # a small cell, a short run (a pipeline check)

T0 and nu0 are the outer slices' values (mean of both walls).  Writes <out>/fig14.png and
fig14.csv.
"""

from __future__ import annotations

import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper"))
import common as C  # noqa: E402

E_VALUES = ("0.50", "0.60", "0.70", "0.80", "0.92", "0.98")
CASES = [f"psi5_e{e}" for e in E_VALUES]
LONG = [f"psi5_e{e}_long" for e in ("0.50", "0.60", "0.70", "0.80", "0.92", "0.98")]  # fixed 2450 d/V runs


def eq26(e: float) -> float:
    """The slip correction of Eq. (26): u_w = h exp(7.3 - 8.6 e) (s/p) T0^1/2."""
    return math.exp(7.3 - 8.6 * e)


def main(argv=None) -> int:
    args = C.figure_parser(__doc__).parse_args(argv)
    _, out = C.folders(args)
    from ekt import h_coefficient

    got = C.cases_for(CASES + LONG, args)
    runs = [got[n] for n in CASES]
    longs = [got[n] for n in LONG]
    e = [r.e for r in runs]
    slip = [r.wall("slip") for r in runs]
    rich = [C.solve_ekt(r, "richman") for r in runs]
    corr = [C.solve_ekt(r, "corrected") for r in runs]
    h = [float(h_coefficient(r.nu0, r.e, r.psi)) for r in runs]
    ratio = [r.slip_ratio() / hh for r, hh in zip(runs, h)]
    plt = C.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    axes[0].plot(e, slip, "o", label=C.dem_label(runs))
    axes[0].plot([r.e for r in longs], [r.wall("slip") for r in longs], "x", c="C0", ms=8,
                 label=f"DEM, after {longs[0].summary['time']:.0f} d/V")
    axes[0].plot(e, [r.u_w for r in rich], "s--", mfc="none", label="EKT, Eq. (12)")
    axes[0].plot(e, [r.u_w for r in corr], "^-", mfc="none", label="EKT, Eq. (26)")
    axes[0].set(xlabel="e", ylabel="$u_w$ / V", title="(a) slip velocity")
    grid = [0.45 + 0.01 * k for k in range(55)]
    axes[1].semilogy(e, ratio, "o", label=C.dem_label(runs))
    axes[1].semilogy([r.e for r in longs],
                     [r.slip_ratio() / float(h_coefficient(r.nu0, r.e, r.psi)) for r in longs],
                     "x", c="C0", ms=8, label="DEM, long runs")
    axes[1].semilogy(grid, [eq26(x) for x in grid], "-", label="Eq. (26)")
    axes[1].set(xlabel="e", ylabel=r"$u_w p / (T_0^{1/2} s)$ / h", title="(b) slip correction")
    for a in axes:
        a.legend(fontsize=8)
    C.save(fig, out, "fig14.png")
    C.write_csv(os.path.join(out, "fig14.csv"), {
        "e": e, "slip_dem": slip, "slip_ekt_richman": [r.u_w for r in rich],
        "slip_ekt_eq26": [r.u_w for r in corr], "T0": [r.T0 for r in runs],
        "nu0": [r.nu0 for r in runs], "h_eq13": h, "ratio_over_h": ratio,
        "eq26": [eq26(x) for x in e], "steady": [float(r.steady) for r in runs],
        "e_long": [r.e for r in longs], "slip_long": [r.wall("slip") for r in longs],
        "ratio_over_h_long": [r.slip_ratio() / float(h_coefficient(r.nu0, r.e, r.psi))
                              for r in longs]})
    print("| e | DEM slip | EKT (12) | EKT (26) | u_w p/(T0^1/2 s)/h | Eq. (26) | steady |")
    print("|---|---|---|---|---|---|---|")
    for k, r in enumerate(runs):
        print(f"| {r.e:g} | {slip[k]:.3f} | {rich[k].u_w:.3f} | {corr[k].u_w:.3f} | "
              f"{ratio[k]:.2f} | {eq26(r.e):.2f} | {'yes' if r.steady else 'no'} |")
    for r in longs:
        print(f"{r.name}: slip {r.wall('slip'):.3f}, T {r.m['T']:.3g}, s/p {r.s_over_p:.3f} "
              f"after {r.summary['time']:.0f} d/V")
    print(f"figures in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
