"""The paper's check that the steady state does not depend on the initial state (Sec. III):
psi = pi/5, e = 0.8, from the linear velocity profile (with 0.1 V noise), from rest, and from
rest with the same noise; same N and seed, 2400 d/V each.  Plots the mean temperature against
time and the final profiles, and prints the averaged T, s/p and slip of each start against the
linear one, with block-averaged errors.

    python examples/initial_states.py            # the paper's cell (runs the sweep cases)
    python examples/initial_states.py --quick    # a small cell, a short run (a pipeline check)

Writes <out>/initial_states.png and initial_states.csv.
"""

from __future__ import annotations

import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper"))
import common as C  # noqa: E402

CASES = {"linear": "psi5_e0.80_long", "rest": "psi5_e0.80_rest",
         "rest + noise": "psi5_e0.80_rest_noise"}


def main(argv=None) -> int:
    args = C.figure_parser(__doc__).parse_args(argv)
    _, out = C.folders(args)
    got = C.cases_for(list(CASES.values()), args)
    runs = {k: got[v] for k, v in CASES.items()}
    plt = C.pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(15, 4.2))
    for k, (start, r) in enumerate(runs.items()):
        t, T = r.series["time"], r.series["T"]
        ok = (t > 0) & (T > 0)
        axes[0].loglog(t[ok], T[ok], "-", c=f"C{k}", label=f"from {start} ({r.label()})")
        for a, key in zip(axes[1:], ("nu", "u", "T")):
            pr = r.profile
            a.errorbar(pr[key], pr["y"], xerr=pr[key + "_err"], fmt="osD"[k], ms=4, c=f"C{k}",
                       mfc="none", label=f"from {start}")
    axes[0].set(xlabel="t / (d/V)", ylabel=r"$\bar T$ / V$^2$", title="mean temperature")
    for a, label in zip(axes[1:], (r"$\nu$", "u / V", "T / V$^2$")):
        a.set(xlabel=label, ylabel="y / d")
    for a in axes[:2]:
        a.legend(fontsize=8)
    C.save(fig, out, "initial_states.png")
    lin = runs["linear"]
    C.write_csv(os.path.join(out, "initial_states.csv"), {
        "y": lin.profile["y"], **{f"{key}_{s.replace(' + ', '_')}": runs[s].profile[key]
                                 for s in runs for key in ("nu", "u", "T")}})
    for start in ("rest", "rest + noise"):
        other = runs[start]
        for name in ("T", "s_over_p", "slip"):
            a, b = value(lin, name), value(other, name)
            sigma = math.hypot(a[1], b[1])
            diff = f"{abs(a[0] - b[0]) / sigma:.1f} combined errors" if sigma > 0 else \
                f"{abs(a[0] - b[0]) / abs(a[0]):.1%}"
            print(f"{name}: from linear {a[0]:.4g} +- {a[1]:.2g}, from {start} {b[0]:.4g} +- "
                  f"{b[1]:.2g}; difference {diff}")
        print(f"{start}: core nu {max(other.profile['nu']):.3f} (linear "
              f"{max(lin.profile['nu']):.3f}), slip bottom / top {other.m['slip_bottom']:.3f} / "
              f"{other.m['slip_top']:.3f} (linear {lin.m['slip_bottom']:.3f} / "
              f"{lin.m['slip_top']:.3f})")
    print(f"figures in {out}")
    return 0


def value(run, name: str) -> tuple[float, float]:
    """(mean, block error) of T, s/p or slip (slip: no error bar, 0: the relative
    difference is printed instead)."""
    if name == "T":
        return run.m["T"], run.m["T_err"]
    if name == "slip":
        return run.wall("slip"), 0.0
    return run.s_over_p, run.s_over_p_err()


if __name__ == "__main__":
    sys.exit(main())
