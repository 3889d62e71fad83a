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

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper"))
import common as C  # noqa: E402

E_VALUES = ("0.50", "0.60", "0.70", "0.80", "0.92", "0.98")
ORDERED, DISORDERED = "psi3_e0.70", "psi3_e0.70_disordered"
CASES = [DISORDERED] + [f"psi3_e{e}" for e in E_VALUES]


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
    eq27 = [r.m["trapped_thickness_eq27"] for r in sweep]
    count = [r.m["trapped_thickness_count"] for r in sweep]
    axes[1].plot(e, eq27, "o", label="Eq. (27)")
    axes[1].plot(e, count, "s", mfc="none", label="direct count")
    axes[1].set(xlabel="e", ylabel=r"$\Delta$ (spheres per unit wall area)",
                title="(b) trapped layer, psi = pi/3")
    for a in axes:
        a.legend(fontsize=8)
    C.save(fig, out, "fig18.png")
    C.write_csv(os.path.join(out, "fig18.csv"), {
        "y": runs[ORDERED].profile["y"], "nu_ordered": runs[ORDERED].profile["nu"],
        "nu_disordered": runs[DISORDERED].profile["nu"], "e": e, "delta_eq27": eq27,
        "delta_count": count, "trapped_per_wall": [r.wall("trapped") for r in sweep],
        "nu_measured": [r.nu_measured for r in sweep]})
    print("| e | trapped per wall | Delta count | Delta Eq. (27) | measured mean nu |")
    print("|---|---|---|---|---|")
    for r, a, b in zip(sweep, count, eq27):
        print(f"| {r.e:g} | {r.wall('trapped'):.1f} | {a:.3f} | {b:.3f} | {r.nu_measured:.3f} |")
    for name in (ORDERED, DISORDERED):
        r = runs[name]
        T = r.profile["T"]
        print(f"{name}: s/p {r.s_over_p:.3f}, slip {r.wall('slip'):.3f}, "
              f"T centre / T wall {T[len(T) // 2] / r.T0:.2f}")
    print(f"figures in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
