"""The dashpot's velocity on the paper's cell: the runs of
examples/dashpot/sweep.toml, "predicted" (the default) against "half_step" (LAMMPS's choice),
seed by seed.

    python examples/dashpot/compare.py [--results results/dashpot [results/dashpot_ff ...]]

Per variant: the mean over seeds of the averaged T, wall p, s/p and slip with the seeds'
standard error, and the per-seed differences (half_step - predicted) with their mean and
standard error (the same seed starts both variants from the same state, so the pairs share
their early transient); and the step rate each variant ran at (its summary's timings).
Writes <results>/dashpot.csv for each folder; with several folders (sweep.toml's step-by-step
seeds and sweep_free_flight.toml's), also the table of all their pairs pooled,
<first folder>/dashpot_pooled.csv.  A pair is always two runs of one folder (one engine).
"""

from __future__ import annotations

import argparse
import csv
import math
import os

import numpy as np

from taichi_shear.folder import RunFolder

VARIANTS = ("predicted", "half_step")
KEYS = ("T", "p", "s/p", "slip")


def numbers(folder: str) -> dict | None:
    f = RunFolder(folder)
    if not f.summary:
        return None
    m = f.summary["measurements"]
    p = 0.5 * (m["p_bottom"] + m["p_top"])
    return {"T": m["T"], "p": p, "s/p": 0.5 * (m["s_bottom"] + m["s_top"]) / p,
            "slip": 0.5 * (m["slip_bottom"] + m["slip_top"]),
            "steps_per_s": f.summary["timings"]["steps_per_s"]}


def mean_err(vals) -> tuple[float, float]:
    a = np.asarray(vals, float)
    return float(a.mean()), (float(a.std(ddof=1) / math.sqrt(len(a))) if len(a) > 1
                             else float("nan"))


def collect(folder: str) -> dict:
    """{variant: {seed: numbers}} of the finished runs in ``folder``."""
    runs = {v: {} for v in VARIANTS}
    for name in sorted(os.listdir(folder)):
        for v in VARIANTS:
            if name.startswith(v + "_s"):
                got = numbers(os.path.join(folder, name))
                if got:
                    runs[v][name[len(v) + 2:]] = got
    return runs


def table(runs: dict, csv_path: str, title: str) -> None:
    """Print the paired comparison of ``runs`` ({variant: {seed: numbers}}) and write it to
    ``csv_path``."""
    seeds = sorted(set(runs["predicted"]) & set(runs["half_step"]))
    if not seeds:
        raise SystemExit(f"{title}: no seed with both variants finished")
    rows = []
    print(f"\n## {title}: {len(seeds)} pairs\nseeds: {', '.join(seeds)}")
    print("| quantity | predicted | half_step | half_step - predicted (paired) | relative |")
    print("|---|---|---|---|---|")
    for k in KEYS + ("steps_per_s",):
        a = [runs["predicted"][s][k] for s in seeds]
        b = [runs["half_step"][s][k] for s in seeds]
        ma, ea = mean_err(a)
        mb, eb = mean_err(b)
        md, ed = mean_err(np.subtract(b, a))
        rows.append({"quantity": k, "predicted": ma, "predicted_err": ea, "half_step": mb,
                     "half_step_err": eb, "difference": md, "difference_err": ed,
                     "relative": md / ma, "relative_err": ed / abs(ma), "seeds": len(seeds)})
        print(f"| {k} | {ma:.5g} +- {ea:.2g} | {mb:.5g} +- {eb:.2g} | {md:+.3g} +- {ed:.2g} | "
              f"{md / ma:+.2%} +- {ed / abs(ma):.2%} |")
    with open(csv_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", nargs="+", default=["results/dashpot"],
                    help="result folders (each one sweep's)")
    args = ap.parse_args(argv)
    pooled = {v: {} for v in VARIANTS}
    for folder in args.results:
        runs = collect(folder)
        table(runs, os.path.join(folder, "dashpot.csv"), folder)
        for v in VARIANTS:  # seeds keyed by folder: a pair never spans two engines
            pooled[v].update({f"{folder}:{s}": x for s, x in runs[v].items()})
    if len(args.results) > 1:
        table(pooled, os.path.join(args.results[0], "dashpot_pooled.csv"), "all folders pooled")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
