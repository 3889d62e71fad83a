"""Compare the DEM sweep of examples/paper/sweep.toml with EKT and print the numbers of
docs/reproduction.md; writes the figures next to the results.

    taichi-shear sweep examples/paper/sweep.toml      # the DEM runs (resumable)
    python examples/paper/report.py [results/paper]   # figures + numbers
"""

from __future__ import annotations

import json
import math
import os
import sys

import numpy as np

from ekt import h_coefficient, solve

HERE = os.path.dirname(os.path.abspath(__file__))


def load_case(folder: str):
    """(summary dict, profile dict) of a finished run, or None."""
    summary = os.path.join(folder, "summary.json")
    prof = os.path.join(folder, "profile.npz")
    if not (os.path.exists(summary) and os.path.exists(prof)):
        return None
    with open(summary) as fh:
        s = json.load(fh)
    with np.load(prof) as z:
        p = {k: z[k] for k in z.files if k != "header"}
    return s, p


def wall_values(s: dict, p: dict) -> dict:
    """DEM values the paper plots: mean nu, wall p and s (mean of both walls), s/p, slip
    (mean of both walls), the wall slice's T and nu, and u_w p / (T0^1/2 s)."""
    m = s["measurements"]
    pw = 0.5 * (m["p_bottom"] + m["p_top"])
    sw = 0.5 * (m["s_bottom"] + m["s_top"])
    slip = 0.5 * (m["slip_bottom"] + m["slip_top"])
    T0 = 0.5 * (p["T"][0] + p["T"][-1])
    nu0 = 0.5 * (p["nu"][0] + p["nu"][-1])
    return {"nu_mean": float(np.mean(p["nu"])), "p": pw, "s": sw, "s_over_p": sw / pw,
            "slip": slip, "T0": float(T0), "nu0": float(nu0),
            "slip_ratio": slip * pw / (math.sqrt(T0) * sw), "T_core": float(p["T"][len(p["T"]) // 2]),
            "nu_core": float(np.max(p["nu"])), "steady_step": m.get("steady_step"),
            "trapped": 0.5 * (m.get("trapped_bottom", 0) + m.get("trapped_top", 0)),
            "delta_count": m.get("trapped_thickness_count"),
            "delta_eq27": m.get("trapped_thickness_eq27"), "step": s["step"]}


def main(results: str) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = []
    for name in sorted(os.listdir(results)):
        got = load_case(os.path.join(results, name))
        if got is None:
            continue
        s, p = got
        e = s["params"]["contact"]["e"]
        psi = s["params"]["scene"]["psi"]
        rows.append({"name": name, "e": e, "psi": psi, "prof": p, **wall_values(s, p)})
    if not rows:
        print(f"no finished runs in {results}")
        return 1
    print("| case | e | psi | steps | mean nu | core nu | wall s/p | slip | u_w p/(T0^1/2 s) / h |"
          " EKT s/p (bc) | EKT slip |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        small = abs(r["psi"] - math.pi / 5) < 1e-6
        bc = "corrected" if small else "neutral"
        ekt = solve(r["e"], r["psi"], r["nu_mean"], 18.0, bc=bc)
        rich = solve(r["e"], r["psi"], r["nu_mean"], 18.0, bc="richman")
        r["ekt"], r["rich"] = ekt, rich
        h = float(h_coefficient(r["nu0"], r["e"], r["psi"]))
        r["slip_ratio_h"] = r["slip_ratio"] / h
        print(f"| {r['name']} | {r['e']} | {'pi/5' if small else 'pi/3'} | {r['step']} | "
              f"{r['nu_mean']:.3f} | {r['nu_core']:.3f} | {r['s_over_p']:.3f} | {r['slip']:.3f} | "
              f"{r['slip_ratio_h']:.2f} (Eq. 26: {math.exp(7.3 - 8.6 * r['e']):.2f}) | "
              f"{ekt.s_over_p:.3f} ({bc}) | {ekt.u_w:.3f} |")
    for psi_tag, psi in (("psi5", math.pi / 5), ("psi3", math.pi / 3)):
        sel = [r for r in rows if abs(r["psi"] - psi) < 1e-6]
        if not sel:
            continue
        fig, axes = plt.subplots(1, 3, figsize=(13, 4.3), sharey=True)
        for k, r in enumerate(sel):
            c = f"C{k}"
            pr = r["prof"]
            for a, key in zip(axes, ("nu", "u", "T")):
                a.errorbar(pr[key], pr["y"], xerr=pr.get(key + "_err"), fmt="o", ms=3, c=c,
                           label=f"DEM e = {r['e']}" if key == "nu" else None)
                a.plot(getattr(r["ekt"], key), r["ekt"].y, "-", c=c)
                a.plot(getattr(r["rich"], key), r["rich"].y, ":", c=c)
        axes[0].set(xlabel=r"$\nu$", ylabel="y / d",
                    title=f"{'pi/5' if psi_tag == 'psi5' else 'pi/3'}: DEM (dots), EKT "
                          f"{'Eq. 26' if psi_tag == 'psi5' else 'neutral'} (solid), Richman (dotted)")
        axes[1].set(xlabel="u / V")
        axes[2].set(xlabel="T / V$^2$", xscale="log")
        axes[0].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(os.path.join(results, f"profiles_{psi_tag}.png"), dpi=100)
        plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for psi, mk in ((math.pi / 5, "o"), (math.pi / 3, "s")):
        sel = sorted([r for r in rows if abs(r["psi"] - psi) < 1e-6], key=lambda r: r["e"])
        if not sel:
            continue
        e = [r["e"] for r in sel]
        tag = "pi/5" if mk == "o" else "pi/3"
        axes[0].plot(e, [r["s_over_p"] for r in sel], mk, label=f"DEM {tag}")
        axes[0].plot(e, [r["ekt"].s_over_p for r in sel], mk + "--", mfc="none",
                     label=f"EKT {tag}")
        axes[1].plot(e, [r["slip"] for r in sel], mk, label=f"DEM {tag}")
    axes[0].set(xlabel="e", ylabel="s/p", title="stress ratio (Fig. 19)")
    axes[1].set(xlabel="e", ylabel="$u_w$", title="slip velocity (Fig. 14a)")
    for a in axes:
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(results, "stress_ratio_and_slip.png"), dpi=100)
    plt.close(fig)
    print(f"\nfigures written to {results}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else os.path.join("results", "paper")))
