"""Fig. 18 of Vescovi et al. (2014): (a) the volume-fraction profile at e = 0.7 between ordered
(hexagonal, psi = pi/3) and disordered bumpy walls; (b) the thickness of the trapped layer at
psi = pi/3 against e, from Eq. (27) (the drop of the measured mean volume fraction below the
nominal one) and counted directly (spheres whose centres sink below the wall-sphere tops, per
unit wall area).

    python examples/fig18_walls.py            # the paper's cell (runs the sweep cases)
    python examples/fig18_walls.py --quick    # a small cell, a short run (a pipeline check)

Writes <out>/fig18.png and fig18.csv.
"""

from __future__ import annotations

import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper"))
import common as C  # noqa: E402

E_VALUES = ("0.50", "0.60", "0.70", "0.80", "0.92", "0.98")
ORDERED, DISORDERED = "psi3_e0.70", "psi3_e0.70_disordered"
CASES = [DISORDERED] + [f"psi3_e{e}" for e in E_VALUES]


def untrapped_mean(run) -> float:
    """The mean of the 0..H profile if every sphere lay wholly inside it: N (pi/6) / (H Lx Lz)."""
    lx, _, lz = run.summary["scene"]["box"]
    return run.summary["scene"]["n_flow"] * math.pi / 6.0 / (run.h * lx * lz)


def eq27_delta(run, nu_ref: float) -> float:
    """Eq. (27): Delta = N / (2 Lx Lz) (1 - nu_DEM / nu_ref), nu_DEM the measured mean."""
    lx, _, lz = run.summary["scene"]["box"]
    return run.summary["scene"]["n_flow"] / (2 * lx * lz) * (1 - run.nu_measured / nu_ref)


def main(argv=None) -> int:
    args = C.figure_parser(__doc__).parse_args(argv)
    _, out = C.folders(args)
    runs = C.cases_for(CASES, args)
    sweep = [runs[f"psi3_e{e}"] for e in E_VALUES]
    plt = C.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.3))
    for name, mk, tag in ((ORDERED, "o", "ordered, psi = pi/3"), (DISORDERED, "D", "disordered")):
        pr = runs[name].profile
        axes[0].errorbar(pr["nu"], pr["y"], xerr=pr["nu_err"], fmt=mk, ms=4, mfc="none",
                         label=f"{tag} ({runs[name].label()})")
    axes[0].set(xlabel=r"$\nu$", ylabel="y / d", ylim=(0, runs[ORDERED].h),
                title="(a) e = 0.7")
    e = [r.e for r in sweep]
    eq27 = [eq27_delta(r, untrapped_mean(r)) for r in sweep]
    eq27_paper = [eq27_delta(r, 0.44) for r in sweep]
    count = [r.m["trapped_thickness_count"] for r in sweep]
    axes[1].plot(e, eq27, "o", label=r"Eq. (27), $\nu_0$ = untrapped mean of the slices")
    axes[1].plot(e, eq27_paper, "^", mfc="none", label=r"Eq. (27), $\nu_0$ = 0.44 (paper)")
    axes[1].plot(e, count, "s", mfc="none", label="direct count")
    axes[1].axhline(0.0, c="0.6", lw=0.8)
    axes[1].set(xlabel="e", ylabel=r"$\Delta$ (spheres per unit wall area)",
                title="(b) trapped layer, psi = pi/3")
    for a in axes:
        a.legend(fontsize=8)
    C.save(fig, out, "fig18.png")
    C.write_csv(os.path.join(out, "fig18.csv"), {
        "y": runs[ORDERED].profile["y"], "nu_ordered": runs[ORDERED].profile["nu"],
        "nu_disordered": runs[DISORDERED].profile["nu"], "e": e, "delta_eq27": eq27,
        "delta_eq27_paper": eq27_paper, "delta_count": count,
        "trapped_per_wall": [r.wall("trapped") for r in sweep],
        "nu_measured": [r.nu_measured for r in sweep]})
    print("| e | trapped per wall | Delta count | Delta Eq. (27) | Delta Eq. (27), 0.44 | "
          "measured mean nu |")
    print("|---|---|---|---|---|---|")
    for r, a, b, c in zip(sweep, count, eq27, eq27_paper):
        print(f"| {r.e:g} | {r.wall('trapped'):.1f} | {a:.3f} | {b:.3f} | {c:.3f} | "
              f"{r.nu_measured:.4f} |")
    for name in (ORDERED, DISORDERED):
        r = runs[name]
        T = r.profile["T"]
        print(f"{name}: s/p {r.s_over_p:.3f}, slip {r.wall('slip'):.3f}, "
              f"T centre / T wall {T[len(T) // 2] / r.T0:.2f}")
    print(f"figures in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
