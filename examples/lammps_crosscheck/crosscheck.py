"""taichi-shear against LAMMPS from the same state.

    python examples/lammps_crosscheck/crosscheck.py STATE.npz [--steps 2500000]
        [--replicas 3] [--every 1000] [--ranks 2] [--dashpot half_step] [--out DIR]

STATE is any saved state of a shear-cell run (final_state.npz, checkpoint.npz, last_good.npz).
For each replica (replica 0 is the state itself; replica k > 0 has every flowing sphere's
velocity nudged by a relative 1e-9, seed k, so the chaotic flow gives independent trajectories)
both codes run ``--steps`` steps from it:

* taichi-shear in this process (Simulation.restore, the run's own Measurements);
* LAMMPS (``lmp``, through ``mpirun -np RANKS`` when RANKS > 1) with in.crosscheck beside this
  script, from the data file ``taichi-shear export`` writes, its contact values converted from
  the state's parameters (:func:`lammps_variables`); its dump and wall forces go through the same
  Measurements (offline), so both sides use one set of estimators.

It prints, per quantity (mean T, wall p and s, s/p, slips, trapped spheres, the mean volume
fraction of the core), each code's mean over the replicas with the replicas' standard error,
and the difference in units of the combined error; and writes <out>/crosscheck.json and
<out>/profiles.png (nu, u and T profiles of both).  Without ``lmp`` it says so and exits 0 after
checking that the data file and the deck's variables can be made (LAMMPS is optional).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np

from ekt.files import write_json
from taichi_shear.lammps_peer import deck_command, lammps_variables

HERE = os.path.dirname(os.path.abspath(__file__))
DECK = os.path.join(HERE, "in.crosscheck")
NUDGE = 1e-9
"""Relative velocity perturbation of a replica: far below any measured quantity's precision,
far above rounding, so the replicas' trajectories part within a few hundred collisions."""

QUANTITIES = ("T", "p_bottom", "p_top", "s_bottom", "s_top", "s/p", "slip_bottom", "slip_top",
              "trapped_bottom", "trapped_top", "nu_core")


def read_wall_forces(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps (k,), forces (k, 2, 3)) of fix ave/time's file: the mean force on the bottom and
    top wall spheres over each interval ending at that step."""
    rows = np.loadtxt(path, comments="#", ndmin=2)
    return rows[:, 0].astype(np.int64), rows[:, 1:7].reshape(-1, 2, 3)


def read_dump(path: str):
    """Yield (step, ids, x (n, 3), v (n, 3)) of each frame of a ``custom id x y z vx vy vz``
    dump, sorted by id."""
    with open(path) as fh:
        while True:
            line = fh.readline()
            if not line:
                return
            if not line.startswith("ITEM: TIMESTEP"):
                continue
            step = int(fh.readline())
            fh.readline()
            n = int(fh.readline())
            for _ in range(4):  # ITEM: BOX BOUNDS and its three lines
                fh.readline()
            fh.readline()  # ITEM: ATOMS ...
            data = np.array([fh.readline().split() for _ in range(n)], dtype=float)
            order = np.argsort(data[:, 0])
            data = data[order]
            yield step, data[:, 0].astype(int), data[:, 1:4], data[:, 4:7]


def lammps_snapshots(folder: str, walls: tuple, step0: int, dt: float, every: int, lx: float):
    """Snapshots of a LAMMPS run (flowing spheres from the dump, the wall spheres where they
    would be: the bottom fixed, the top moved by the wall speed) with the wall-force sums
    accumulated from wall_forces.txt, steps counted from the state's ``step0``."""
    from taichi_shear.snapshot import Snapshot

    steps, forces = read_wall_forces(os.path.join(folder, "wall_forces.txt"))
    sums = np.cumsum(forces * every, axis=0)
    at = dict(zip(steps.tolist(), sums))
    xw0, vw = walls
    for step, ids, x, v in read_dump(os.path.join(folder, "flow.dump")):
        n = len(ids)
        xw = xw0 + vw * step * dt
        xw[:, 0] %= lx
        wall_sums = at.get(step, np.zeros((2, 3)))
        # the spheres pushed the walls: LAMMPS's force on the wall atoms is the flowing
        # spheres' force on the walls, the sign taichi-shear's sums use
        yield Snapshot(x=np.vstack([x, xw]), v=np.vstack([v, vw]), n_flow=n,
                       step=step0 + step, time=(step0 + step) * dt,
                       wall_sums=wall_sums, wall_steps=step)


def summarize(res: dict) -> dict:
    """The compared scalars of a Measurements.results() dict."""
    from taichi_shear.observers import core_volume_fraction

    out = {k: res[k] for k in QUANTITIES if k in res}
    out["s/p"] = (res["s_bottom"] + res["s_top"]) / (res["p_bottom"] + res["p_top"])
    out["nu_core"] = core_volume_fraction(res["profile"]["nu"])
    return out


def run_ours(params, state: dict, v0: np.ndarray, steps: int, every: int, slices: int,
             dashpot: str | None):
    """taichi-shear from the state (velocities v0): its Measurements' results over the second
    half of the steps, and the Simulation."""
    from taichi_shear.observers import Measurements
    from taichi_shear.simulation import Simulation

    params.run.progress = False
    if dashpot:
        params.contact.dashpot = dashpot
    sim = Simulation(params)
    step0 = int(state["step"])
    sim.restore(state["x"], v0, state["acc"], step0)
    meas = Measurements(sim, slices, every, every, step0 + steps // 2)
    sim.run(steps)
    return meas.results(), sim


def run_lammps(folder: str, state: dict, meta: dict, v0: np.ndarray, variables: dict,
               ranks: int) -> None:
    """LAMMPS from the state (velocities v0) in ``folder``: start.data, the dump, the forces."""
    from taichi_shear.export import write_lammps_data

    os.makedirs(folder, exist_ok=True)
    write_lammps_data(os.path.join(folder, "start.data"), dict(state, v=v0), meta)
    cmd = deck_command(DECK, dict(variables, data="start.data"), ranks, log="log.lammps",
                       quiet=True)
    subprocess.run(cmd, cwd=folder, check=True)


def cached(folder: str, name: str, key: dict) -> dict | None:
    """A replica's measured results saved by :func:`save_cached` for the same ``key`` (state,
    steps, intervals, replica), else None: a cross-check stopped part-way goes on where it was."""
    path = os.path.join(folder, name)
    if not os.path.exists(path):
        return None
    with open(path) as fh:
        saved = json.load(fh)
    if saved.get("key") != key:
        return None
    res = saved["results"]
    res["profile"] = {k: np.asarray(v, float) for k, v in res["profile"].items()}
    return res


def save_cached(folder: str, name: str, key: dict, res: dict) -> None:
    """The scalars and the profile of a replica's Measurements.results(), with ``key``."""
    keep = {k: res[k] for k in QUANTITIES if k in res}  # s/p and nu_core: summarize's own
    keep["profile"] = {k: np.asarray(v, float).tolist() for k, v in res["profile"].items()
                       if np.ndim(v) == 1}
    write_json(os.path.join(folder, name), {"key": key, "results": keep})


def lammps_finished(folder: str) -> bool:
    """Whether LAMMPS ran to its end in ``folder`` (its log's closing "Total wall time")."""
    log = os.path.join(folder, "log.lammps")
    if not (os.path.exists(log) and os.path.exists(os.path.join(folder, "flow.dump"))):
        return False
    with open(log) as fh:
        return "Total wall time" in fh.read()


def compare(ours: list[dict], theirs: list[dict]) -> list[dict]:
    """Per quantity: both codes' replica means, their standard errors and the difference in
    units of the combined error."""
    rows = []
    for k in QUANTITIES:
        a = np.array([o[k] for o in ours], float)
        b = np.array([t[k] for t in theirs], float)
        sa = a.std(ddof=1) / math.sqrt(len(a)) if len(a) > 1 else float("nan")
        sb = b.std(ddof=1) / math.sqrt(len(b)) if len(b) > 1 else float("nan")
        comb = math.hypot(sa, sb)
        rows.append({"quantity": k, "taichi_shear": float(a.mean()), "taichi_shear_err": sa,
                     "lammps": float(b.mean()), "lammps_err": sb,
                     "difference_sigma": float((a.mean() - b.mean()) / comb) if comb > 0
                     else float("nan")})
    return rows


def plot(path: str, ours: list[dict], theirs: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2), sharey=True)
    for label, runs, mk in (("taichi-shear", ours, "o"), ("LAMMPS", theirs, "s")):
        y = runs[0]["profile"]["y"]
        for ax, key in zip(axes, ("nu", "u", "T")):
            vals = np.array([r["profile"][key] for r in runs])
            err = vals.std(axis=0, ddof=1) / math.sqrt(len(vals)) if len(vals) > 1 else None
            ax.errorbar(vals.mean(axis=0), y, xerr=err, fmt=mk, mfc="none", ms=4, label=label)
            ax.set(xlabel=key)
    axes[0].set_ylabel("y / d")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state")
    ap.add_argument("--steps", type=int, default=2_500_000)
    ap.add_argument("--replicas", type=int, default=3)
    ap.add_argument("--every", type=int, default=1000)
    ap.add_argument("--slices", type=int, default=20)
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--dashpot", choices=("predicted", "half_step"), default=None,
                    help="taichi-shear's dashpot velocity (default: the state's run's)")
    ap.add_argument("--out", default="runs/lammps_crosscheck")
    args = ap.parse_args(argv)

    from taichi_shear.io import read_state
    from taichi_shear.observers import Measurements
    from taichi_shear.params import Params
    from taichi_shear.simulation import Simulation, derived_contact

    state, meta = read_state(args.state)
    params = Params.from_saved(meta["params"]).validate()
    if params.scene.kind != "shear":
        raise SystemExit(f"{args.state}: a {params.scene.kind!r} run; the cross-check runs the "
                         f"shear cell")
    contact = derived_contact(params)
    probe = Simulation(params)  # the scene (walls, flat planes) of the state's run
    scene = probe.scene
    variables = lammps_variables(params, contact, scene, contact["dt"], args.steps, args.every)
    print("LAMMPS variables:", " ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}"
                                        for k, v in variables.items()))
    if shutil.which("lmp") is None:
        print("lmp not found (apt-get install -y lammps): the LAMMPS side is skipped; the "
              "data file and the deck's variables were made without error")
        return 0
    os.makedirs(args.out, exist_ok=True)
    n_flow = int(state["n_flow"])
    walls = (np.array(state["x"][n_flow:], float), np.array(state["v"][n_flow:], float))
    ours, theirs, raw_ours, raw_theirs = [], [], [], []
    for k in range(args.replicas):
        v0 = np.array(state["v"], float)
        if k:
            rng = np.random.default_rng(k)
            v0[:n_flow] *= 1.0 + NUDGE * rng.standard_normal((n_flow, 3))
        folder = os.path.join(args.out, f"replica_{k}")
        os.makedirs(folder, exist_ok=True)
        key = {"state": os.path.abspath(args.state), "steps": args.steps, "every": args.every,
               "slices": args.slices, "dashpot": args.dashpot, "replica": k, "nudge": NUDGE}
        res = cached(folder, "ours.json", key)
        if res is None:
            res, _ = run_ours(Params.from_saved(meta["params"]).validate(), state, v0,
                              args.steps, args.every, args.slices, args.dashpot)
            save_cached(folder, "ours.json", key, res)
        raw_ours.append(res["profile"])
        ours.append(summarize(res))
        lres = cached(folder, "lammps.json", key)
        if lres is None:
            if not lammps_finished(folder):
                run_lammps(folder, state, meta, v0, variables, args.ranks)
            meas = Measurements(None, args.slices, args.every, args.every,
                                int(state["step"]) + args.steps // 2, scene=scene,
                                contact=params.contact)
            for snap in lammps_snapshots(folder, walls, int(state["step"]), contact["dt"],
                                         args.every, scene.box[0]):
                meas.sample(snap)
            lres = meas.results()
            save_cached(folder, "lammps.json", key, lres)
        raw_theirs.append(lres["profile"])
        theirs.append(summarize(lres))
        print(f"replica {k}: T {ours[-1]['T']:.4e} (taichi-shear) {theirs[-1]['T']:.4e} (LAMMPS)",
              flush=True)
    rows = compare(ours, theirs)
    print("| quantity | taichi-shear | LAMMPS | difference / combined error |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['quantity']} | {r['taichi_shear']:.5g} +- {r['taichi_shear_err']:.2g} | "
              f"{r['lammps']:.5g} +- {r['lammps_err']:.2g} | {r['difference_sigma']:+.1f} |")
    write_json(os.path.join(args.out, "crosscheck.json"),
               {"state": args.state, "steps": args.steps, "replicas": args.replicas,
                "variables": variables, "rows": rows, "ours": ours, "lammps": theirs})
    plot(os.path.join(args.out, "profiles.png"), [{"profile": p} for p in raw_ours],
         [{"profile": p} for p in raw_theirs])
    return 0


if __name__ == "__main__":
    sys.exit(main())
