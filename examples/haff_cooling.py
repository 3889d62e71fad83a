"""The homogeneous cooling state: the engine's dissipation alone, against Haff's law.

A fully periodic box (the ``box`` scene: no walls, no shear) starts from a Maxwellian at T0 = 1
and cools.  For each restitution e and volume fraction nu the script measures the cooling rate
from the slope of 1/sqrt(T) against t over the first Haff time tau (T falling to T0/4) and sets
it beside the Enskog rate (ekt.cooling: A = (4/3) sqrt(pi) n g0 (1 - e^2), Carnahan-Starling
g0).  It also reports a clustering measure at the end of each run: the variance of the number
of spheres in cells of about ten spheres each over its mean (about S(0) < 1 for a homogeneous
hard-sphere fluid, much more than 1 once clusters form), and, in the full mode, how it grows
with the box size at e = 0.2, where the homogeneous state is least stable.

    python examples/haff_cooling.py [--quick] [--out runs/haff] [--n 1000] [--seeds 2]

Writes cooling.csv, clustering.csv and haff.png into --out and prints the tables.
"""

from __future__ import annotations

import argparse
import math
import os

import numpy as np

from taichi_shear.validate import LATE
from taichi_shear.validate import cooling_run as cool

FULL = [(e, nu) for nu in (0.05, 0.1, 0.3) for e in (0.98, 0.9, 0.7, 0.5, 0.2)]
QUICK = [(0.98, 0.05), (0.9, 0.1)]


def write_csv(path: str, rows: list[dict], keys: tuple[str, ...]) -> None:
    with open(path, "w") as fh:
        fh.write(",".join(keys) + "\n")
        for r in rows:
            fh.write(",".join(f"{r[k]:.6g}" for k in keys) + "\n")


def figure(path: str, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    s = np.linspace(0, 1.05, 50)
    ax.plot(s, 1.0 / (1.0 + s) ** 2, "k--", label="Haff, Enskog rate")
    for r in rows:
        if r["seed"] == rows[0]["seed"]:
            ax.plot(r["t"] / r["tau"], r["T"], ".", ms=3, label=f"e = {r['e']}, nu = {r['nu']}")
    ax.set(xlabel=r"$t / \tau$", ylabel=r"$T / T_0$", title="homogeneous cooling")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="two cases, 300 spheres (CI)")
    ap.add_argument("--out", default="runs/haff")
    ap.add_argument("--n", type=int, default=1000, help="spheres per box")
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args(argv)
    cases, n, seeds = (QUICK, 300, 1) if args.quick else (FULL, args.n, args.seeds)
    os.makedirs(args.out, exist_ok=True)
    rows = [cool(e, nu, n, seed, late=e <= 0.9 and not args.quick)
            for e, nu in cases for seed in range(1, seeds + 1)]
    keys = ("e", "nu", "n", "seed", "tau", "A_theory", "A_measured", "ratio",
            "clustering_start", "clustering_late")
    write_csv(os.path.join(args.out, "cooling.csv"), rows, keys)
    figure(os.path.join(args.out, "haff.png"), rows)
    print("| e | nu | N | A (Enskog) | A measured (mean of seeds) | ratio | clustering at 0 / "
          f"{LATE:g} tau |\n|---|---|---|---|---|---|---|")
    for e, nu in cases:
        mine = [r for r in rows if r["e"] == e and r["nu"] == nu]
        ratio = np.mean([r["ratio"] for r in mine])
        late = np.mean([r["clustering_late"] for r in mine])
        print(f"| {e} | {nu} | {n} | {mine[0]['A_theory']:.4g} | "
              f"{np.mean([r['A_measured'] for r in mine]):.4g} | {ratio:.3f} | "
              f"{np.mean([r['clustering_start'] for r in mine]):.2f} / "
              f"{'-' if math.isnan(late) else f'{late:.2f}'} |")
    if not args.quick:
        sizes = []
        for m in (1000, 8000):
            r = cool(0.2, 0.1, m, 1, late=True)
            sizes.append(r)
            print(f"clustering at e = 0.2, nu = 0.1: N = {m} (side {((m * math.pi / 6) / 0.1) ** (1 / 3):.1f} d): "
                  f"{r['clustering_start']:.2f} at t = 0, {r['clustering_late']:.2f} at {LATE:g} tau; "
                  f"cooling-rate ratio {r['ratio']:.3f}")
        write_csv(os.path.join(args.out, "clustering.csv"), sizes,
                  ("e", "nu", "n", "ratio", "clustering_start", "clustering_late"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
