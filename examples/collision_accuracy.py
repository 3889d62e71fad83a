"""Restitution and contact time of binary collisions against the closed forms, over the phase of
contact onset within a time step (docs/accuracy.md).

    python examples/collision_accuracy.py [--steps-per-contact 30] [--copies 12]
        [--dashpot predicted|half_step]
"""

import argparse

import numpy as np

from taichi_shear.validate import collisions


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps-per-contact", type=float, default=30.0)
    ap.add_argument("--copies", type=int, default=12)
    ap.add_argument("--precision", default="f64")
    ap.add_argument("--dashpot", default="predicted", choices=("predicted", "half_step"))
    args = ap.parse_args()
    print(f"t_c/dt = {args.steps_per_contact:g}, {args.copies} onset phases, {args.precision}, "
          f"dashpot velocity: {args.dashpot}")
    print("| partner | e | e expected | e error: mean | min | max | t_c error / dt: max |")
    print("|---|---|---|---|---|---|---|")
    for partner in ("sphere", "wall_sphere", "flat_wall"):
        for e in (0.2, 0.5, 0.7, 0.92, 0.98, 1.0):
            em, tc, sim = collisions(partner, e, copies=args.copies,
                                     steps_per_contact=args.steps_per_contact,
                                     precision=args.precision, dashpot=args.dashpot)
            ref = e if partner == "sphere" else sim.contact["e_wall"]
            tref = sim.contact["t_c"] if partner == "sphere" else sim.contact["t_c_wall"]
            err = em / ref - 1
            print(f"| {partner} | {e} | {ref:.4f} | {err.mean():+.2%} | {err.min():+.2%} | "
                  f"{err.max():+.2%} | {np.abs(tc - tref).max() / sim.dt:.2f} |")


if __name__ == "__main__":
    main()
