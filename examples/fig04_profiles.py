"""Fig. 4 of Vescovi et al. (2014): profiles of nu, u, T and u' at psi = pi/5, e = 0.8, with 20
and 40 slices, and the EKT curves (Eq. 18 for g0, Eq. 26 for the slip).

The 20- and 40-slice profiles come from two runs with the same seed (bit-identical
trajectories), so they differ only by the slicing; both stop once the 10 % criterion holds
(~290 d/V).  The diamonds are the fixed 2400 d/V run, whose dense core formed after that.

    python examples/fig04_profiles.py            # the paper's cell (runs the sweep cases)
    python examples/fig04_profiles.py --quick    # a small cell, a short run (a pipeline check)

Writes <out>/fig04.png and fig04.csv; prints the core volume fraction (paper: > 0.49).
"""

from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper"))
import common as C  # noqa: E402

CASES = ["psi5_e0.80", "psi5_e0.80_s40", "psi5_e0.80_long"]
KEYS = (("nu", r"$\nu$"), ("u", "u / V"), ("T", "T / V$^2$"), ("du", "u' / (V/d)"))


def main(argv=None) -> int:
    args = C.figure_parser(__doc__).parse_args(argv)
    _, out = C.folders(args)
    runs = C.cases_for(CASES, args)
    coarse, fine, long = (runs[n] for n in CASES)
    ekt = C.solve_ekt(coarse, "corrected")
    ekt_du = np.gradient(ekt.u, ekt.y)
    plt = C.pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(15, 4.3), sharey=True)
    for a, (key, label) in zip(axes, KEYS):
        for run, fmt in ((coarse, "o"), (fine, "x")):
            pr = run.profile
            a.errorbar(pr[key], pr["y"], xerr=pr[key + "_err"], fmt=fmt, ms=4, mfc="none",
                       label=f"DEM, {len(pr['y'])} slices, {run.summary['time']:.0f} d/V")
        lp = long.profile
        a.errorbar(lp[key], lp["y"], xerr=lp[key + "_err"], fmt="D", ms=4, c="C2",
                   label=f"DEM, {len(lp['y'])} slices, {long.summary['time']:.0f} d/V")
        if ekt.success:
            a.plot(ekt_du if key == "du" else getattr(ekt, key), ekt.y, "-", c="k",
                   label="EKT, Eq. (26)")
        a.set(xlabel=label)
    axes[0].axvline(0.49, ls="--", c="0.5", lw=0.8)
    axes[0].set(ylabel="y / d", ylim=(0, coarse.h))
    axes[0].legend(fontsize=8)
    fig.suptitle(f"psi = pi/5, e = {coarse.e:g}, mean nu = {coarse.nu_nominal:.3f}")
    C.save(fig, out, "fig04.png")
    pc, pf = coarse.profile, fine.profile
    C.write_csv(os.path.join(out, "fig04.csv"), {
        "y20": pc["y"], "nu20": pc["nu"], "u20": pc["u"], "T20": pc["T"], "du20": pc["du"],
        "y40": pf["y"], "nu40": pf["nu"], "u40": pf["u"], "T40": pf["T"], "du40": pf["du"]})
    ekt_core = float(np.max(ekt.nu)) if ekt.success else float("nan")
    print(f"core volume fraction: DEM {np.max(pc['nu']):.3f} ({len(pc['y'])} slices), "
          f"{np.max(pf['nu']):.3f} ({len(pf['y'])}) at {coarse.summary['time']:.0f} d/V; "
          f"{np.max(long.profile['nu']):.3f} at {long.summary['time']:.0f} d/V; "
          f"EKT {ekt_core:.3f}; freezing 0.49")
    print(f"slip: DEM {coarse.wall('slip'):.3f}, {long.wall('slip'):.3f} (long); "
          f"EKT {ekt.u_w:.3f}; figures in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
