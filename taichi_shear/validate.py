"""Measurements used to validate the engine against closed forms (tests and docs share them)."""

from __future__ import annotations

import numpy as np

from .contact import SPHERE_MASS, elastic_energy_np
from .measure import cell_variance_ratio  # noqa: F401  (re-exported)
from .params import Params
from .simulation import Simulation
from .space import displacement_np


def total_energy(sim) -> tuple[float, float]:
    """(kinetic + elastic energy, elastic part) of every flowing sphere, from a snapshot
    (brute-force pairs with the minimum image: an independent check of the engine)."""
    x, v = sim.engine.positions(), sim.engine.velocities()
    n = sim.scene.n_flow
    ke = 0.5 * SPHERE_MASS * float(np.einsum("ij,ij->", v[:n], v[:n]))
    pe = 0.0
    for i in range(n):
        d = displacement_np(x[i], x[i + 1:], sim.scene.box, sim.scene.periodic_y)
        r = np.sqrt(np.einsum("ij,ij->i", d, d))
        delta = np.clip(1.0 - r, 0.0, None)
        pe += float(np.sum(elastic_energy_np(delta, sim.params.contact.kn)))
    return ke + pe, pe


def collisions(partner: str, e: float, e_wall: float | None = None, speed: float = 1.0,
               copies: int = 12, steps_per_contact: float = 30.0, precision: str = "f64",
               max_steps: int = 100_000, dashpot: str = "predicted"):
    """Run ``copies`` head-on binary collisions side by side, their onsets of contact spread
    evenly over one time step, one step per launch.

    Returns (restitution (copies,), contact time (copies,) in d/V, the Simulation).  The
    restitution is the ratio of the normal relative velocities after and before; the contact time
    counts the steps with a positive overlap; ``dashpot``: contact.dashpot.
    """
    p = Params.from_dict({
        "scene": {"kind": "binary", "partner": partner, "speed": speed, "copies": copies},
        "contact": {"e": e, "e_wall": e_wall, "dashpot": dashpot},
        "run": {"progress": False, "steps_per_contact": steps_per_contact,
                "precision": precision},
    })
    sim = Simulation(p)
    k, wall_y = copies, sim.scene.y_lo

    def gaps_and_rel():
        x, v = sim.engine.positions(), sim.engine.velocities()
        if partner == "flat_wall":
            return x[:k, 1] - wall_y - 0.5, v[:k, 1]
        d = x[:k] - x[k:2 * k]
        r = np.linalg.norm(d, axis=1)
        return r - 1.0, np.einsum("ij,ij->i", v[:k] - v[k:2 * k], d / r[:, None])

    _, v_before = gaps_and_rel()
    steps_in = np.zeros(k, int)
    ended = np.zeros(k, bool)
    v_after = np.zeros(k)
    for _ in range(max_steps):
        sim.run(1)
        gap, v_rel = gaps_and_rel()
        touching = gap < 0
        steps_in += touching
        newly = (~touching) & (steps_in > 0) & (~ended)
        v_after[newly] = v_rel[newly]
        ended |= newly
        if ended.all():
            break
    if not ended.all():
        raise RuntimeError("some collisions did not finish within max_steps")
    return -v_after / v_before, steps_in * sim.dt, sim


SAMPLES_PER_TAU = 40
LATE = 4.0
"""The clustering measure of :func:`cooling_run` is taken at LATE tau (T about T0 / 25)."""


def cooling_run(e: float, nu: float, n: int, seed: int, late: bool) -> dict:
    """One run of the homogeneous cooling state (a periodic box from a Maxwellian at T0 = 1):
    the cooling-rate coefficient A fitted to 1/sqrt(T) over the first Haff time tau, beside
    Enskog's (ekt.cooling), and the clustering measure at t = 0 and, with ``late``, at LATE
    tau.  Returns the numbers and the sampled (t, T)."""
    from ekt.cooling import haff_coefficient, haff_time

    p = Params.from_dict({"scene": {"kind": "box", "n": n, "phi": nu, "temperature": 1.0,
                                    "seed": seed},
                          "contact": {"e": e}, "run": {"progress": False, "skin": 0.1}})
    sim = Simulation(p.validate())
    tau = haff_time(1.0, nu, e)
    every = max(1, int(tau / sim.dt / SAMPLES_PER_TAU))
    ts, temps = [], []

    def sample(s):
        _, v = s.flowing()
        w = v - v.mean(axis=0)
        ts.append(s.time)
        temps.append(float(np.einsum("ij,ij->", w, w)) / (3 * len(w)))

    sample(sim)
    sim.attach(every, sample)
    sim.advance(every * SAMPLES_PER_TAU)
    t, T = np.array(ts), np.array(temps)
    a_meas = 2.0 * np.polyfit(t, 1.0 / np.sqrt(T), 1)[0]
    side = sim.scene.box[0]
    start = cell_variance_ratio(sim.scene.x, side)
    end = float("nan")
    if late:
        sim.advance(every * int(SAMPLES_PER_TAU * (LATE - 1.0)))
        end = cell_variance_ratio(sim.flowing()[0], side)
    a_th = haff_coefficient(nu, e)
    return {"e": e, "nu": nu, "n": n, "seed": seed, "tau": tau, "A_theory": a_th,
            "A_measured": a_meas, "ratio": a_meas / a_th, "clustering_start": start,
            "clustering_late": end, "t": np.array(ts), "T": np.array(temps)}
