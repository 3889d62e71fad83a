"""``taichi-shear bench --scaling``: steps/s, particle-steps/s and memory per sphere against N, for
taichi-shear's CPU configurations and LAMMPS (1 and 2 ranks) side by side.

For each N of ``--sizes`` the cell is the paper's, widened in x and z at its density
(benchcell.cell_size: same gap, same volume fraction, same e = 0.7 and dt = t_c/30).  Each round
times, in turn:

* taichi-shear in a fresh process per configuration (Taichi's thread count is fixed per
  process): the serial mode on one thread, its team of two, the parallel mode (the GPU path)
  on two threads, and one thread with the spheres in a random order in memory and never sorted
  (what a long sheared run reaches without the spatial sort); each starts from the bench's
  lattice (re-sorted in memory at step 0 from N = 20,000 up) and runs ``steps(N)`` untimed
  steps, then ``steps(N)`` timed ones (``taichi-shear bench --n N --repeats 1 --bare``
  underneath: the engine alone, as LAMMPS's lean deck writes nothing either);
* LAMMPS from the state of this process's own copy of the cell after the same untimed steps
  (taichi_shear.lammps_peer: the data file ``taichi-shear export`` writes and the lean deck), on
  1 and 2 MPI ranks, 100 untimed steps and then ``steps(N)`` timed ones.

Rounds alternate the codes so all see the same machine state; the median of ``--repeats``
rounds is reported.  Memory: the resident size of the taichi-shear process after set-up and JIT,
per sphere (flowing and wall); LAMMPS's own "Per MPI rank memory allocation" (average) times the
ranks, per sphere.
"""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import sys
import tempfile

from .benchcell import MEMORY_LINE, REPEAT_LINE

TARGET_PARTICLE_STEPS = 4e8
"""Particle-steps timed per measurement: about 4 s of the engine at ~1e8 particle-steps/s, long
next to a launch (~0.1 ms) and a list build, short enough for several rounds at N = 10^6."""
MIN_STEPS, MAX_STEPS = 200, 20000
LAMMPS_EQUIL = 100
LAMMPS_SKIN = 0.1
"""LAMMPS's neighbour skin (d): the peer's fastest setting on this cell (its bench.sh)."""
CONFIGS = (
    ("taichi-shear serial, 1 thread", "serial", 1, ()),
    ("taichi-shear serial, 1 thread, step by step", "serial", 1, ("--no-free-flight",)),
    ("taichi-shear serial, team of 2", "serial", 2, ()),
    ("taichi-shear parallel, 2 threads", "parallel", 2, ()),
    ("taichi-shear serial, 1 thread, spheres shuffled, never sorted", "serial", 1,
     ("--shuffle", "--sort-every", "0")),
)
"""(label, mode, threads, extra bench flags) of the timed taichi-shear configurations: the
second is the engine before the free flight (run.free_flight = false), the last the memory
order a long run would reach without the spatial sort."""

LAMMPS_MEMORY = re.compile(r"Per MPI rank memory allocation \(min/avg/max\) = "
                           r"[\d.]+ \| ([\d.]+) \| [\d.]+ Mbytes")


def steps_for(n: int) -> int:
    """Timed (and untimed) steps of one measurement at N flowing spheres."""
    return int(min(MAX_STEPS, max(MIN_STEPS, TARGET_PARTICLE_STEPS / n)))


def time_taichi(n: int, mode: str, threads: int, extra: tuple, steps: int,
                skin: float) -> tuple[float, float]:
    """(steps/s, resident bytes per sphere) of one configuration, in a fresh process."""
    cmd = [sys.executable, "-m", "taichi_shear.bench", "--no-lammps", "--no-jit", "--no-launch",
           "--no-render", "--no-measure", "--n", str(n), "--mode", mode, "--threads",
           str(threads), "--skin", str(skin), "--steps", str(steps), "--equil", str(steps),
           "--repeats", "1", "--no-stepping", "--bare", *extra]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    rate, mem = REPEAT_LINE.search(r.stdout), MEMORY_LINE.search(r.stdout)
    if not rate:
        sys.stderr.write(f"taichi-shear {mode}/{threads} at N = {n} gave no timing "
                         f"(rc {r.returncode}): {r.stderr[-800:]}\n")
        return float("nan"), float("nan")
    return (float(rate.group(1).replace(",", "")),
            float(mem.group(1).replace(",", "")) if mem else float("nan"))


def lammps_memory_per_sphere(files: dict, ranks: int, n_all: int) -> float:
    """LAMMPS's allocation (bytes) per sphere for a 0-step run of the bench files."""
    from .lammps_peer import run_bench_deck

    m = LAMMPS_MEMORY.search(run_bench_deck(files, 0, 0, ranks).stdout)
    return float(m.group(1)) * 2**20 * ranks / n_all if m else float("nan")


def measure(n: int, repeats: int, lammps: bool, skin: float, work: str) -> dict:
    """{label: {"rates": [...], "bytes": per sphere}} at N = n, rounds alternated."""
    from .benchcell import make_params
    from .lammps_peer import time_lammps, write_bench_files
    from .simulation import Simulation

    steps = steps_for(n)
    out = {label: {"rates": [], "bytes": float("nan"), "config": (mode, t, extra)}
           for label, mode, t, extra in CONFIGS}
    files = None
    if lammps:
        sim = Simulation(make_params("cpu", 1, "serial", "f64", skin, n))
        sim.run(steps)
        files = write_bench_files(sim, os.path.join(work, f"n{n}"), LAMMPS_SKIN)
        n_all = len(sim.scene.x)
        del sim
        for ranks in (1, 2):
            out[f"LAMMPS {ranks} rank(s)"] = {
                "rates": [], "ranks": ranks,
                "bytes": lammps_memory_per_sphere(files, ranks, n_all)}
    for _ in range(repeats):
        for label, row in out.items():
            if "config" in row:
                rate, mem = time_taichi(n, *row["config"], steps, skin)
                row["bytes"] = mem
            else:
                rate = time_lammps(files, LAMMPS_EQUIL, steps, row["ranks"])
            row["rates"].append(rate)
            print(f"  N = {n:,}: {label}: {rate:,.1f} steps/s", flush=True)
    return out


def report(sizes: list[int], repeats: int, lammps: bool, skin: float, plot: str | None) -> int:
    """Print the scaling table (and save the plot); 0 on success."""
    from .lammps_peer import have_lammps

    if lammps and not have_lammps():
        print("LAMMPS not run: lmp is not on the PATH (apt-get install -y lammps)")
        lammps = False
    results = {}
    with tempfile.TemporaryDirectory(prefix="taichi-shear-scaling-") as work:
        for n in sizes:
            print(f"N = {n:,}: {steps_for(n)} timed steps a run, {repeats} round(s)", flush=True)
            results[n] = measure(n, repeats, lammps, skin, work)
    print("\n| N | code | steps/s (median) | particle-steps/s | bytes a sphere | "
          "/ best LAMMPS |")
    print("|---|---|---|---|---|---|")
    for n, rows in results.items():
        meds = {label: statistics.median(r["rates"]) for label, r in rows.items()}
        best = max((m for label, m in meds.items() if label.startswith("LAMMPS")), default=None)
        for label, r in rows.items():
            ratio = f"{meds[label] / best:.2f}" if best else "-"
            print(f"| {n:,} | {label} | {meds[label]:,.1f} | {meds[label] * n:.3g} | "
                  f"{r['bytes']:,.0f} | {ratio} |")
    if plot:
        save_plot(results, plot)
        print(f"\nplot: {plot}")
    return 0


def save_plot(results: dict, path: str) -> None:
    """Particle-steps/s against N, one line per code (log-log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    labels = list(next(iter(results.values())))
    for label in labels:
        ns = [n for n in results if label in results[n]]
        ax.plot(ns, [statistics.median(results[n][label]["rates"]) * n for n in ns],
                "o-" if label.startswith("taichi") else "s--", label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("flowing spheres N")
    ax.set_ylabel("particle-steps per second")
    ax.set_title("shear cell at the paper's density, e = 0.7, f64, CPU")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
