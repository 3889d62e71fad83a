"""Fig. 3 of Vescovi et al. (2014): the mean granular temperature against time for several e
at psi = pi/5, on log-log axes, with Haff's slope -2 drawn for the smallest e.

    python examples/fig03_temperature.py --quick     # a small cell, 3 values of e, seconds
    python examples/fig03_temperature.py             # the paper's cell and its 7 values of e
    python examples/fig03_temperature.py --results results/paper   # the sweep's series, and
                                                     # one new run at e = 0.2 (not in the sweep)
    python examples/fig03_temperature.py --results results/paper --steps 20000000
                                                     # e = 0.2 as long as the sweep's long runs

With --results the curves of e >= 0.5 are the sweep's time series (the fixed 2450 d/V runs
where there are any, else the runs until steady), so they reach 10x further than 2M steps.

Writes <out>/fig03.png and, per e, <out>/T_e<e>.csv (time, T).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from taichi_shear.params import Params
from taichi_shear.simulation import Simulation

PAPER_E = (0.2, 0.5, 0.6, 0.7, 0.8, 0.92, 0.98)
QUICK = {"scene": {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0}, "e": (0.2, 0.7, 0.98),
         "steps": 20000, "every": 200}
FULL = {"scene": {"n": 3132}, "e": PAPER_E, "steps": 2_000_000, "every": 2000}


def temperature_history(scene: dict, e: float, steps: int, every: int) -> tuple:
    """(t, T) of one run from the linear profile: the space-averaged temperature every
    ``every`` steps (the mean over spheres of |v - u(y)|^2 / 3)."""
    p = Params.from_dict({"scene": {"psi": "pi/5", "init": "linear", "init_fluct": 0.1,
                                    "placement": "lattice",
                                    "seed": 1, **scene},
                          "contact": {"e": e}, "run": {"progress": False}}).validate()
    sim = Simulation(p)
    t, T = [0.0], [sim.mean_temperature()]
    sim.attach(every, lambda s: (t.append(s.time), T.append(s.mean_temperature())))
    sim.run(steps)
    return np.array(t), np.array(T)


def sweep_curves(results: str) -> dict:
    """{e: (t, T)} from the sweep's psi = pi/5 runs (a "_long" run where there is one)."""
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper"))
    import common as C

    curves = {}
    for e in PAPER_E:
        for name in (f"psi5_e{e:.2f}_long", f"psi5_e{e:.2f}"):
            case = C.load_case(os.path.join(results, name))
            if case is not None:
                curves[e] = (case.series["time"], case.series["T"])
                break
    return curves


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None)
    ap.add_argument("--results", default=None, help="a paper sweep's results folder")
    ap.add_argument("--steps", type=int, default=None,
                    help="steps of the runs made here (default: 2 million, 20,000 with --quick)")
    args = ap.parse_args(argv)
    cfg = dict(QUICK if args.quick else FULL)
    if args.steps is not None:
        if args.steps < cfg["every"]:
            ap.error(f"--steps = {args.steps} must be at least {cfg['every']} (one sample)")
        cfg["steps"] = args.steps
    out = args.out or os.path.join("results", "fig03" + ("_quick" if args.quick else ""))
    os.makedirs(out, exist_ok=True)
    curves = {} if args.results is None else sweep_curves(args.results)
    for e in cfg["e"]:
        if e in curves:
            t, T = curves[e]
        else:
            t, T = temperature_history(cfg["scene"], e, cfg["steps"], cfg["every"])
        curves[e] = (t, T)
        np.savetxt(os.path.join(out, f"T_e{e}.csv"), np.column_stack([t, T]), delimiter=",",
                   header="time (d/V), mean granular temperature (V^2)", comments="# ")
        print(f"e = {e}: T from {T[0]:.4g} to {T[-1]:.4g} over t = {t[-1]:.3g} d/V")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    for e, (t, T) in sorted(curves.items()):
        ax.loglog(t[1:], T[1:], label=f"e = {e}")
    e_min = min(curves)
    t, T = curves[e_min]
    tt = np.array([t[len(t) // 3], t[-1]])
    ax.loglog(tt, T[-1] * (tt / t[-1]) ** -2.0, "k--", lw=1, label="slope -2 (Haff)")
    ax.set(xlabel="t / (d/V)", ylabel=r"$\bar T$ / V$^2$",
           title=r"mean granular temperature, $\psi = \pi/5$")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "fig03.png"), dpi=110)
    print(f"written {os.path.join(out, 'fig03.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
