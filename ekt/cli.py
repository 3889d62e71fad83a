"""``python -m ekt`` (also ``taichi-shear ekt``): solve one plane-shear case, or sweep e, and write
the profiles (.npz, .csv) and a figure.  Needs no Taichi."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

from .angles import angle_arg
from .boundary import BC_KINDS
from .bvp import solve, sweep_e
from .closures import G0_KINDS
from .files import write_json, write_table


def write_result(base: str, r, header: dict) -> None:
    """base.csv (one JSON header line, then y,nu,u,T,Q) and base.npz, atomically."""
    write_table(base, {"y": r.y, "nu": r.nu, "u": r.u, "T": r.T, "Q": r.Q}, header)


def summary(r) -> dict:
    return {"e": r.e, "psi": r.psi, "nu_mean": r.nu_mean, "H": r.H, "bc": r.bc, "g0": r.g0,
            "half": r.half, "success": bool(r.success), "message": r.message, "p": r.p,
            "s": r.s, "s_over_p": r.s_over_p, "u_w": r.u_w, "Q_w": r.Q_w,
            "continuation_steps": r.steps}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ekt", description=__doc__)
    ap.add_argument("--e", type=float, default=0.7, help="restitution, (0, 1)")
    ap.add_argument("--psi", type=angle_arg, default=math.pi / 5, help="bumpiness (rad or pi/5)")
    ap.add_argument("--nu", type=float, default=0.45, help="mean volume fraction")
    ap.add_argument("--H", type=float, default=18.0, help="gap (d)")
    ap.add_argument("--bc", default="corrected", choices=BC_KINDS)
    ap.add_argument("--g0", default="paper", choices=G0_KINDS)
    ap.add_argument("--half", action="store_true", help="solve on half the gap (symmetry)")
    ap.add_argument("--sweep", default=None,
                    help="comma-separated e values: sweep them instead of one case")
    ap.add_argument("--out", default="runs/ekt", help="output folder")
    ap.add_argument("--no-figure", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        print(f"ekt: error: --out {args.out!r} is a file, not a folder", file=sys.stderr)
        return 2
    kw = dict(H=args.H, bc=args.bc, g0=args.g0, half=args.half)
    try:  # solved before the folder is made: a refused input leaves nothing behind
        if args.sweep:
            es = [float(v) for v in args.sweep.split(",")]
            results = sweep_e(sorted(es, reverse=True), args.psi, args.nu, **kw)
        else:
            results = [solve(args.e, args.psi, args.nu, **kw)]
    except ValueError as exc:
        print(f"ekt: error: {exc}", file=sys.stderr)
        return 2
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as exc:
        print(f"ekt: error: --out {args.out!r} cannot be created: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    try:
        write_outputs(args.out, results, not args.no_figure)
    except OSError as exc:  # the disk is full, the folder went away, ...
        print(f"ekt: I/O error: {exc}; the outputs in {args.out} are incomplete (each file "
              f"there is whole: they are written atomically)", file=sys.stderr)
        return 4
    print(f"{len(results)} case(s) in {time.perf_counter() - t0:.2f} s; outputs in {args.out}")
    return 0 if all(r.success for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())


def write_outputs(out: str, results: list, figure: bool) -> None:
    """Each case's profile table, ekt_summary.json and (``figure``) ekt_profiles.png in
    ``out``; a case's line on stdout as it is written."""
    rows = []
    for r in results:
        tag = f"ekt_e{r.e:g}_{r.bc}"
        write_result(os.path.join(out, tag), r, summary(r))
        rows.append(summary(r))
        state = "ok" if r.success else f"FAILED ({r.message})"
        print(f"e = {r.e:g}: {state}; s/p = {r.s_over_p:.4f}, p = {r.p:.4g}, u_w = {r.u_w:.4f}")
    write_json(os.path.join(out, "ekt_summary.json"), rows)
    if figure:
        from .plots import plot_ekt

        plot_ekt(os.path.join(out, "ekt_profiles.png"), results)
