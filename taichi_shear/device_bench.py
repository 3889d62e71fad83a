"""``taichi-shear bench --arch gpu`` (or ``--device-check`` on any arch): the GPU path checked and
timed in one call, so that a short loan of a GPU is spent on one prepared run.

1. **Agreement** (:func:`agreement`): the paper's cell (the bench's start: lattice, linear
   profile, seed 12345, e = 0.7, f64) run ``steps`` steps twice from the same state: on the
   CPU in the serial mode (the reference) and on the chosen arch in the parallel mode (the GPU
   path).  Reported: the largest difference of any position (d) and velocity (V), and the mean
   temperature and wall pressures of both.  On the CPU the two modes agree bit for bit; on a
   GPU the compiler may fuse multiplies and adds, and the chaotic flow amplifies those
   roundings, so the check asks for agreement of the measured means to ``MEANS_RTOL`` and
   reports the positions' difference.
2. **Scaling** (:func:`scaling`): steps/s and particle-steps/s of the parallel mode for each N
   of ``sizes`` (the paper's cell widened at its density, bench.cell_size) in f32 and f64.

Taichi is initialised once per arch (backend.init re-initialises between the two runs of the
agreement check; each Simulation is built after its own init).
"""

import statistics
import time

import numpy as np

MEANS_RTOL = 1e-6
"""Largest relative difference of the mean temperature and wall pressures (over the check's
last sample) between the CPU reference and the device: rounding differences amplified by
10,000 steps of chaotic flow stay far below it, a wrong force or a race does not."""

SIZES = (3132, 25000, 200000, 1000000)
PRECISIONS = ("f64", "f32")


def _cell(arch: str, mode: str, precision: str, n: int, threads: int = 1, skin: float = 0.1):
    from .benchcell import make_params
    from .simulation import Simulation

    return Simulation(make_params(arch, threads, mode, precision, skin, n))


def _means(sim) -> dict:
    """The mean temperature (V^2) and each wall's pressure over the run so far (force summed
    over the steps, per area; rho_p d^3 V^2 / d^2 = 1 in the code's units)."""
    sums, steps = sim.wall_impulse()
    area = sim.scene.box[0] * sim.scene.box[2]
    f = sums / max(steps, 1) / area
    return {"T": sim.mean_temperature(), "p_bottom": float(-f[0, 1]), "p_top": float(f[1, 1])}


def _relative(a: float, ref: float) -> float:
    """|a - ref| / |ref| (0 where both are 0, inf where only ref is)."""
    if ref == 0.0:
        return 0.0 if a == 0.0 else float("inf")
    return abs(a - ref) / abs(ref)


def agreement(arch: str, steps: int = 10000, n: int = 3132) -> dict:
    """The CPU serial reference against ``arch`` in parallel mode over ``steps`` steps (f64):
    {"max_dx", "max_dv", "ref", "device", "worst_rtol", "ok", "backend"}."""
    ref = _cell("cpu", "serial", "f64", n)
    ref.run(steps)
    x0, v0, m0 = ref.engine.positions(), ref.engine.velocities(), _means(ref)
    del ref
    dev = _cell(arch, "parallel", "f64", n)
    dev.run(steps)
    x1, v1, m1 = dev.engine.positions(), dev.engine.velocities(), _means(dev)
    worst = max(_relative(m1[k], m0[k]) for k in m0)
    return {"max_dx": float(np.max(np.abs(x1 - x0))), "max_dv": float(np.max(np.abs(v1 - v0))),
            "ref": m0, "device": m1, "worst_rtol": float(worst), "ok": bool(worst <= MEANS_RTOL),
            "backend": dev.backend["backend"]}


def scaling(arch: str, sizes=SIZES, precisions=PRECISIONS, steps: int = 200,
            equil: int = 100, repeats: int = 3, threads: int = 1) -> list[dict]:
    """Parallel-mode steps/s for each N and precision: {"n", "precision", "steps_per_s",
    "particle_steps_per_s", "setup_s"} (median of ``repeats`` timed runs after ``equil``;
    ``threads``: CPU threads, where the arch is the CPU)."""
    rows = []
    for precision in precisions:
        for n in sizes:
            t0 = time.perf_counter()
            sim = _cell(arch, "parallel", precision, n, threads)
            setup = time.perf_counter() - t0
            sim.run(equil)
            rates = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                sim.run(steps)
                rates.append(steps / (time.perf_counter() - t0))
            med = statistics.median(rates)
            rows.append({"n": sim.scene.n_flow, "precision": precision, "steps_per_s": med,
                         "particle_steps_per_s": med * sim.scene.n_flow, "setup_s": setup})
            del sim
    return rows


def report(arch: str, check_steps: int, sizes, steps: int, repeats: int,
           threads: int = 1, check_n: int = 3132) -> int:
    """Print the agreement check and the scaling table (markdown); 1 if the check failed."""
    a = agreement(arch, check_steps, check_n)
    print(f"\n## agreement: CPU serial (reference) against {arch} parallel "
          f"(backend {a['backend']}), N = {check_n:,} (the paper's cell widened at its "
          f"density), {check_steps} steps, f64")
    print(f"max |dx| = {a['max_dx']:.3g} d, max |dv| = {a['max_dv']:.3g} V")
    for k in a["ref"]:
        print(f"{k}: reference {a['ref'][k]:.10g}, device {a['device'][k]:.10g}")
    verdict = "agree" if a["ok"] else "DISAGREE"
    print(f"worst relative difference of the means {a['worst_rtol']:.3g} "
          f"(bound {MEANS_RTOL:g}): {verdict}")
    if not sizes:
        return 0 if a["ok"] else 1
    rows = scaling(arch, sizes, steps=steps, repeats=repeats, threads=threads)
    print(f"\n## scaling: {arch} parallel mode, {steps} steps a run, median of {repeats}")
    print("| N | precision | steps/s | particle-steps/s | set-up (s) |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['n']:,} | {r['precision']} | {r['steps_per_s']:,.0f} | "
              f"{r['particle_steps_per_s']:.3g} | {r['setup_s']:.1f} |")
    return 0 if a["ok"] else 1
