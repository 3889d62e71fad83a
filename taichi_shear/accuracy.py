"""Speed against error (``taichi-shear bench --accuracy``).

For each time step t_c/k (k in STEPS_PER_CONTACT) and precision, it measures

* the wall-clock seconds per unit of simulated time (d/V) of the paper's cell (the settings of
  one precision side by side, their timed runs interleaved);
* (a) the restitution and contact time of binary collisions (pair and wall, e = 0.7, every phase);
* (b) the largest relative energy error of an elastic dense box over a fixed simulated time;
* (c) the steady mean temperature and the wall stress ratio s/p of a sheared cell, with their
  block-averaged standard errors, against the finest setting: a difference counts as an error
  only where it exceeds twice the combined standard error.

The skin changes the speed only: the forces do not depend on when the list was rebuilt, so the
trajectories are identical whatever the skin (tests/test_hard_cases.py checks it).  The shear
cell of (c) is a reduced one (N = 412, 10 x 6 x 8, e = 0.7) so that the whole table runs in
minutes; its sizes are parameters.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from .params import Params, RunParams
from .simulation import Simulation
from .validate import collisions, total_energy

STEPS_PER_CONTACT = (10, 15, 20, 30, 50, 100)
SMALL_CELL = {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "seed": 5, "init": "linear",
              "init_fluct": 0.1}


def _params(scene: dict, contact: dict, run: dict) -> Params:
    return Params.from_dict({"scene": scene, "contact": contact,
                             "run": {"progress": False, **run}}).validate()


def paper_cell_speeds(settings, precision: str, sim_time: float = 0.25,
                      repeats: int = 5) -> list[float]:
    """Wall-clock seconds per d/V of the paper's cell for each (steps per contact, skin) of
    ``settings``, all at one precision.  The cells live side by side and their timed runs are
    interleaved (each repeat runs every setting once), so a drift of the machine's speed hits
    them alike; the median of the repeats is reported.  Each starts from the linear profile
    with noise and runs ~0.25 d/V untimed first."""
    sims = []
    for k, skin in settings:
        p = _params({"n": 3132, "psi": "pi/5", "init": "linear", "init_fluct": 0.1, "seed": 1},
                    {"e": 0.7}, {"steps_per_contact": k, "precision": precision, "skin": skin})
        sim = Simulation(p)
        steps = max(1, int(round(sim_time / sim.dt)))
        sim.run(steps)
        sims.append((sim, steps))
    rates = [[] for _ in sims]
    for _ in range(repeats):
        for r, (sim, steps) in zip(rates, sims):
            t0 = time.perf_counter()
            sim.run(steps)
            r.append((time.perf_counter() - t0) / (steps * sim.dt))
    return [statistics.median(r) for r in rates]


def energy_drift(k: float, precision: str, sim_time: float = 0.5) -> float:
    """Largest |E(t) - E(0)| / E(0) of an elastic box (400 spheres, nu = 0.45, T = 1)."""
    p = _params({"kind": "box", "n": 400, "phi": 0.45, "temperature": 1.0, "seed": 3},
                {"e": 1.0}, {"steps_per_contact": k, "precision": precision})
    sim = Simulation(p)
    e0, _ = total_energy(sim)
    steps = int(round(sim_time / sim.dt))
    worst = 0.0
    for _ in range(10):
        sim.run(max(1, steps // 10))
        worst = max(worst, abs(total_energy(sim)[0] - e0) / e0)
    return worst


def collision_errors(k: float, precision: str) -> dict:
    """Phase-averaged and worst relative errors of e, and the worst contact-time error in
    steps, for pair and wall-sphere collisions at e = 0.7."""
    out = {}
    for partner in ("sphere", "wall_sphere"):
        em, tc, sim = collisions(partner, 0.7, copies=12, steps_per_contact=k,
                                 precision=precision)
        ref = 0.7 if partner == "sphere" else sim.contact["e_wall"]
        tref = sim.contact["t_c"] if partner == "sphere" else sim.contact["t_c_wall"]
        err = em / ref - 1.0
        out[partner] = {"mean": float(err.mean()), "worst": float(np.abs(err).max()),
                        "tc_steps": float(np.abs(tc - tref).max() / sim.dt)}
    return out


def shear_observables(k: float, precision: str, transient: float = 10.0,
                      average: float = 15.0, scene: dict | None = None) -> dict:
    """Mean temperature and wall stress ratio s/p (means over both walls) of a sheared cell,
    averaged over ``average`` d/V after ``transient`` d/V, with block-averaged errors."""
    from .measure import block_average
    from .observers import Measurements

    p = _params(scene or SMALL_CELL, {"e": 0.7},
                {"steps_per_contact": k, "precision": precision})
    sim = Simulation(p)
    every = max(1, int(round(0.05 / sim.dt)))  # a sample every 0.05 d/V
    meas = Measurements(sim, 8, every, every, 0)
    sim.run(int(round(transient / sim.dt)))
    start = len(meas.series["T"])
    sim.run(int(round(average / sim.dt)))
    s = {key: np.asarray(v[start:]) for key, v in meas.series.items()}
    T, T_err = block_average(s["T"], 10)
    # s/p as the ratio of the time-averaged stresses (an interval may see no wall contact, p = 0)
    sm, s_err = block_average(0.5 * (s["s_bottom"] + s["s_top"]), 10)
    pm, p_err = block_average(0.5 * (s["p_bottom"] + s["p_top"]), 10)
    sp = sm / pm
    sp_err = abs(sp) * np.hypot(s_err / sm, p_err / pm)
    return {"T": float(T), "T_err": float(T_err), "s_over_p": float(sp),
            "s_over_p_err": float(sp_err)}


def pareto_front(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of the settings no other setting beats on both cost and error."""
    idx = []
    for i in range(len(cost)):
        dominated = np.any((cost <= cost[i]) & (error <= error[i])
                           & ((cost < cost[i]) | (error < error[i])))
        if not dominated:
            idx.append(i)
    return np.array(sorted(idx, key=lambda i: cost[i]), dtype=int)


def run_table(ks=STEPS_PER_CONTACT, precisions=("f64", "f32"), skins=(0.01, 0.02, 0.05),
              transient: float = 10.0, average: float = 15.0, plot: str | None = None,
              log=print) -> list[dict]:
    """Measure every setting; print a markdown table; optionally save the speed-error plot."""
    rows = []
    for prec in precisions:
        speeds = paper_cell_speeds([(k, RunParams().skin) for k in ks], prec)
        for k, speed in zip(ks, speeds):
            row = {"k": k, "precision": prec}
            row["s_per_time"] = speed
            row["collisions"] = collision_errors(k, prec)
            row["energy"] = energy_drift(k, prec)
            row.update(shear_observables(k, prec, transient, average))
            rows.append(row)
            log(f"t_c/{k} {prec}: {row['s_per_time']:.2f} s per d/V, "
                f"e error {row['collisions']['sphere']['mean']:+.3%}, "
                f"energy {row['energy']:.2e}, T {row['T']:.5f}+-{row['T_err']:.5f}, "
                f"s/p {row['s_over_p']:.4f}+-{row['s_over_p_err']:.4f}")
    ref = next(r for r in rows if r["k"] == max(ks) and r["precision"] == precisions[0])
    for r in rows:
        for key in ("T", "s_over_p"):
            diff = r[key] - ref[key]
            noise = 2.0 * np.hypot(r[key + "_err"], ref[key + "_err"])
            r[key + "_dev"] = diff / ref[key]
            r[key + "_significant"] = bool(abs(diff) > noise) and r is not ref
    skin_rows = [{"skin": sk, "s_per_time": t}
                 for sk, t in zip(skins, paper_cell_speeds([(30, sk) for sk in skins], "f64"))]
    log("")
    log("| dt | precision | s per d/V (paper cell) | e error pair: mean / worst | e error wall: "
        "mean / worst | t_c error (steps) | energy drift (elastic box) | T vs finest | "
        "s/p vs finest |")
    log("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        c = r["collisions"]
        mark = {True: " (beyond noise)", False: " (within noise)"}
        tdev = "reference" if r is ref else f"{r['T_dev']:+.1%}{mark[r['T_significant']]}"
        sdev = "reference" if r is ref else \
            f"{r['s_over_p_dev']:+.1%}{mark[r['s_over_p_significant']]}"
        log(f"| t_c/{r['k']} | {r['precision']} | {r['s_per_time']:.2f} | "
            f"{c['sphere']['mean']:+.2%} / {c['sphere']['worst']:.2%} | "
            f"{c['wall_sphere']['mean']:+.2%} / {c['wall_sphere']['worst']:.2%} | "
            f"{max(c['sphere']['tc_steps'], c['wall_sphere']['tc_steps']):.2f} | "
            f"{r['energy']:.1e} | {tdev} | {sdev} |")
    log("")
    log("| skin (t_c/30, f64) | s per d/V (paper cell) |")
    log("|---|---|")
    for r in skin_rows:
        log(f"| {r['skin']} | {r['s_per_time']:.2f} |")
    if plot:
        _plot(plot, rows)
    return rows


def _plot(path: str, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cost = np.array([r["s_per_time"] for r in rows])
    err_e = np.array([abs(r["collisions"]["sphere"]["worst"]) + 1e-6 for r in rows])
    err_w = np.array([abs(r["collisions"]["wall_sphere"]["worst"]) + 1e-6 for r in rows])
    err_E = np.array([r["energy"] + 1e-12 for r in rows])
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.3))
    for ax, err, title in ((axes[0], err_e, "pair restitution, worst phase"),
                           (axes[1], err_w, "wall restitution, worst phase"),
                           (axes[2], err_E, "energy drift, elastic box")):
        for prec, marker in (("f64", "o"), ("f32", "s")):
            sel = np.array([r["precision"] == prec for r in rows])
            ax.loglog(cost[sel], err[sel], marker, label=prec)
            for r, c, e in zip(np.array(rows)[sel], cost[sel], err[sel]):
                ax.annotate(f"t_c/{r['k']}", (c, e), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        front = pareto_front(cost, err)
        ax.loglog(cost[front], err[front], "-", c="0.3", lw=1, label="Pareto front")
        ax.set(xlabel="wall-clock s per d/V (paper cell, 1 core)", ylabel="relative error",
               title=title)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
