"""Copy the small result files of a finished sweep into a folder meant for the repository:
per case summary.json, profile.{csv,npz}, temperature.png and the time series block-averaged
to at most --samples points (timeseries.{csv,npz}, same columns; a long run's full series is
1.4 MB); plus index.{csv,json} and the figures folder.  State files (checkpoint, final_state)
are left out.  The figure scripts read the copy like the original (--results DEST --no-run).

    python examples/paper/collect.py results/paper DEST [--samples 500]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys

import numpy as np

from taichi_shear.io import write_profile

CASE_FILES = ("summary.json", "profile.csv", "profile.npz", "temperature.png")
TOP_FILES = ("index.csv", "index.json")


def block_mean(a: np.ndarray, n: int) -> np.ndarray:
    """``a`` averaged over consecutive blocks so that at most n values remain (the last block
    takes the remainder); integer steps keep each block's last step."""
    k = -(-len(a) // n) if len(a) > n else 1
    if k == 1:
        return a
    edges = np.arange(0, len(a), k)
    return np.add.reduceat(a.astype(float), edges) / np.diff(np.append(edges, len(a)))


def decimate_series(src: str, dest_base: str, samples: int) -> int:
    with np.load(src) as z:
        header = json.loads(str(z["header"]))
        cols = {k: z[k] for k in z.files if k != "header"}
    out = {}
    for k, v in cols.items():
        if k == "step":
            k_ = -(-len(v) // samples) if len(v) > samples else 1
            out[k] = v[np.minimum(np.arange(k_ - 1, len(v) + k_ - 1, k_), len(v) - 1)]
        else:
            out[k] = block_mean(v, samples)
    header["decimated"] = {"from_samples": int(len(cols["step"])), "to_samples": int(len(out["T"])),
                           "how": "block means; step = each block's last"}
    write_profile(dest_base, out, header)
    return len(out["T"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results")
    ap.add_argument("dest")
    ap.add_argument("--samples", type=int, default=500)
    args = ap.parse_args(argv)
    if args.samples < 10:
        ap.error("--samples must be at least 10")
    os.makedirs(args.dest, exist_ok=True)
    for name in sorted(os.listdir(args.results)):
        src = os.path.join(args.results, name)
        if name in TOP_FILES:
            shutil.copy2(src, args.dest)
        elif name == "figures" and os.path.isdir(src):
            shutil.copytree(src, os.path.join(args.dest, name), dirs_exist_ok=True)
        elif os.path.exists(os.path.join(src, "summary.json")):
            dest = os.path.join(args.dest, name)
            os.makedirs(dest, exist_ok=True)
            for f in CASE_FILES:
                if os.path.exists(os.path.join(src, f)):
                    shutil.copy2(os.path.join(src, f), dest)
            n = decimate_series(os.path.join(src, "timeseries.npz"),
                                os.path.join(dest, "timeseries"), args.samples)
            print(f"{name}: copied, time series {n} samples")
    return 0


if __name__ == "__main__":
    sys.exit(main())
