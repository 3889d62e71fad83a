"""Fig. 10 of Vescovi et al. (2014): p/T and s/(T^1/2 u') measured across a bounded shear flow
against f1 and f2 of Table I (kinetic theory), at e = 0.7 and psi = pi/5.

The pressure p and shear stress s are the wall values (constant across the gap in a steady
plane shear); T, nu and u' are the slice profiles.  The shear stress of each slice (its own
kinetic + contact stress) is drawn beside it: in a flow that is still reorganising it differs
from the walls' (docs/reproduction.md, "Stress estimators"), and the figure shows by how much.

    python examples/fig10_closures.py --quick          # a small cell, a short run
    python examples/fig10_closures.py --run RUN_DIR    # an existing run's profile.npz

Writes <out>/fig10.png and <out>/fig10.csv (nu, p/T, s/(T^1/2 u') with the wall s and with
the slice s, f1, f2).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from ekt import table1


def measured(run_dir: str):
    """(nu, p/T, s/(T^1/2 u') with the walls' s, the same with each slice's s, e) per slice
    of a finished run."""
    from taichi_shear.folder import RunFolder

    prof, meta = RunFolder(run_dir).table("profile")
    m = meta["measurements"]
    p = 0.5 * (m["p_bottom"] + m["p_top"])
    s = 0.5 * (m["s_bottom"] + m["s_top"])
    T, du = prof["T"], prof["du"]
    return (prof["nu"], p / T, s / (np.sqrt(T) * du), prof["s"] / (np.sqrt(T) * du),
            meta["params"]["contact"]["e"])


def quick_run(out: str) -> str:
    from taichi_shear.params import Params
    from taichi_shear.runner import run_job

    p = Params.from_dict({
        "scene": {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "init": "linear",
                  "init_fluct": 0.1, "seed": 1},
        "contact": {"e": 0.7},
        "run": {"steps": 40000, "series_every": 1000, "profile_every": 1000, "slices": 8,
                "sample_from": 0.5, "out": os.path.join(out, "run"), "progress": False,
                "checkpoint_every": 0},
    }).validate()
    run_job(p)
    return p.run.out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--run", default=None, help="a finished run's folder")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    out = args.out or os.path.join("results", "fig10" + ("_quick" if args.quick else ""))
    os.makedirs(out, exist_ok=True)
    if args.run is None and not args.quick:
        ap.error("give --run RUN_DIR (a steady run of the paper's cell at e = 0.7) or --quick")
    run_dir = args.run or quick_run(out)
    nu, pT, sT, sT_slice, e = measured(run_dir)
    t = table1(nu, e)
    np.savetxt(os.path.join(out, "fig10.csv"),
               np.column_stack([nu, pT, sT, sT_slice, t["f1"], t["f2"]]), delimiter=",",
               header="nu,p_over_T,s_over_sqrtT_du,s_slice_over_sqrtT_du,f1,f2", comments="")
    grid = np.linspace(0.05, 0.6, 200)
    tg = table1(grid, e)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    axes[0].semilogy(grid, tg["f1"], "-", label="$f_1$ (Table I)")
    axes[0].semilogy(nu, pT, "s", label="DEM, bounded shear")
    axes[0].set(xlabel=r"$\nu$", ylabel="p / T")
    axes[1].semilogy(grid, tg["f2"], "-", label="$f_2$ (Table I)")
    axes[1].semilogy(nu, sT, "s", label="DEM, bounded shear (the walls' s)")
    axes[1].semilogy(nu, sT_slice, "^", mfc="none", label="DEM, each slice's own s")
    axes[1].set(xlabel=r"$\nu$", ylabel=r"s / (T$^{1/2}$ u')")
    for a in axes:
        a.legend(fontsize=8)
    fig.suptitle(f"e = {e}")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "fig10.png"), dpi=110)
    ratio = pT / t["f1"]
    print(f"p/T over f1 across the slices: median {np.median(ratio):.3f}, "
          f"range {ratio.min():.3f}-{ratio.max():.3f}")
    dense = nu > 0.44
    for label, vals in (("walls' s", sT), ("slices' s", sT_slice)):
        r = vals / t["f2"]
        print(f"s/(T^1/2 u') over f2 ({label}): dense slices (nu > 0.44) "
              f"{r[dense].min():.2f}-{r[dense].max():.2f}, median {np.median(r[dense]):.2f}; "
              f"the others {r[~dense].min():.2f}-{r[~dense].max():.2f}")
    print(f"written {out}/fig10.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
