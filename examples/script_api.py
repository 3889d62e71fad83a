"""A simulation script with taichi-shear's Python API, the way a user writes one.

It builds a small shear cell, attaches the measurements, a live viewer and an observer of its
own, advances the run, prints what it measured, then runs the same parameters as a whole job
(every output file, as ``taichi-shear run`` writes them) and reads that folder back.

    python examples/script_api.py [--arch cpu|gpu] [--steps 20000] [--out runs/script_api]
"""

from __future__ import annotations

import argparse
import os

import taichi_shear as ts


def build_params(arch: str, steps: int, out: str) -> ts.Params:
    """A 300-sphere cell of the paper's density, e = 0.8, started with the linear profile."""
    return ts.Params.from_dict({
        "scene": {"n": 300, "lx": 8.0, "lz": 6.0, "h": 6.0, "psi": "pi/5", "init": "linear",
                  "init_fluct": 0.1},
        "contact": {"e": 0.8},
        "run": {"arch": arch, "steps": steps, "out": out, "series_every": 500,
                "profile_every": 500, "sample_from": 0.5, "progress": False},
    }).validate()


def by_hand(p: ts.Params, out: str) -> dict:
    """Simulation + observers, stepped by the script."""
    sim = ts.Simulation(p, out=out)
    meas = ts.Measurements(sim, nslices=12, series_every=500, profile_every=500,
                           average_from=p.run.steps // 2)
    live = ts.LiveViewer(sim, out, every=p.run.steps // 4, width=320, height=180)
    peaks = []
    sim.attach(1000, lambda s: peaks.append(s.mean_temperature()))  # an observer of our own
    try:
        sim.advance(p.run.steps)
    finally:
        live.close()  # the MP4 is complete whatever happened
    res = meas.results()
    print(f"by hand: {sim.step} steps, mean T {res['T']:.4g} V^2, wall s/p "
          f"{res['s_bottom'] / res['p_bottom']:.3f}, slip {res['slip_bottom']:.3f}, "
          f"{len(peaks)} samples of our own observer, frames in {out}")
    return res


def as_a_job(p: ts.Params) -> ts.RunFolder:
    """The whole run as the command line does it, then its folder read back."""
    ts.run_job(p, overwrite=True)
    folder = ts.RunFolder(p.run.out)
    prof = folder.profile()
    print(f"as a job: {folder.state}, {folder.summary['step']} steps, core volume fraction "
          f"{prof['nu'][len(prof['nu']) // 2]:.3f}, scene {folder.scene().n_flow} spheres, "
          f"files in {folder.path}")
    return folder


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arch", default="cpu", choices=("cpu", "gpu", "cuda", "vulkan"))
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--out", default="runs/script_api")
    args = ap.parse_args(argv)
    p = build_params(args.arch, args.steps, os.path.join(args.out, "job"))
    by_hand(p, os.path.join(args.out, "by_hand"))
    as_a_job(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
