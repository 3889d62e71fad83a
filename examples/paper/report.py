"""The table of every finished run of the paper sweep (docs/reproduction.md), with EKT beside
it, and the sweep's cost; the figures are made by the examples/fig*.py scripts.

    taichi-shear sweep examples/paper/sweep.toml      # the DEM runs (resumable)
    python examples/paper/report.py [results/paper]   # the table, as Markdown
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402


def ekt_for(case: C.Case):
    """The paper's final EKT for a case: Eq. (26) at pi/5 (nominal nu), neutral walls at pi/3
    (measured nu)."""
    if case.summary["params"]["scene"]["wall"] != "hex":
        return None
    if abs(case.psi - C.PI5) < 1e-9:
        return C.solve_ekt(case, "corrected")
    return C.solve_ekt(case, "neutral", case.nu_measured)


def main(results: str) -> int:
    names = sorted(n for n in os.listdir(results) if os.path.isdir(os.path.join(results, n)))
    cases = [c for c in (C.load_case(os.path.join(results, n)) for n in names) if c]
    if not cases:
        print(f"no finished runs in {results}")
        return 1
    print("| case | t (d/V) | steady at (d/V) | mean nu (0..H) | core nu | T | s/p | slip | "
          "trapped / wall | EKT s/p | EKT slip | EKT core nu | run time (s) |")
    print("|" + "---|" * 13)
    total = 0.0
    for c in cases:
        dt = c.summary["contact"]["dt"]
        steady = f"{c.m['steady_step'] * dt:.0f}" if c.steady else "not steady" \
            if c.summary["params"]["run"]["until_steady"] else "fixed run"
        r = ekt_for(c)
        ekt = (f"{r.s_over_p:.3f} | {r.u_w:.3f} | {max(r.nu):.3f}" if r is not None and r.success
               else "- | - | -")
        t = c.summary["timings"]
        total += t["run_s"] + t["jit_s"]
        print(f"| {c.name} | {c.summary['time']:.0f} | {steady} | {c.nu_measured:.4f} | "
              f"{max(c.profile['nu']):.3f} | {c.m['T']:.3g} | {c.s_over_p:.3f} +- "
              f"{c.s_over_p_err():.3f} | {c.wall('slip'):.3f} | {c.wall('trapped'):.1f} | {ekt} | "
              f"{t['run_s']:.0f} |")
    print(f"\n{len(cases)} runs, {total / 3600:.2f} core-hours of stepping in all "
          f"(the sum of each run's time since its last start)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else C.DEFAULT_RESULTS[False]))
