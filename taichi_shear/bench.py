"""``taichi-shear bench``: the paper's cell timed against LAMMPS, side by side, in one run.

The cell: N = 3132 flowing + 340 wall spheres, psi = pi/5, e = 0.7, dt = t_c/30, f64, started
like the LAMMPS peer (linear velocity profile plus Gaussian noise of 0.1), equilibrated for
``--equil`` steps untimed, then timed for ``--steps`` steps, ``--repeats`` times; the median is
reported.  LAMMPS runs the peer's bench.sh given with ``--lammps-bench PATH`` (same scene,
same dt, skin 0.1, its fastest settings) between the Taichi repeats, so both see the same
machine state.  JIT time is measured in fresh processes: cold (an empty offline cache) and
warm (the cache just filled).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

from .benchcell import PAPER_N, REPEAT_LINE, cell_size, make_params  # noqa: F401  (the bench's cell)

MEASURE_STEPS = 4_000
"""Steps of each timed run of the measurements' cost (4 series rows, 2 of them with the slice
fields, at the default intervals)."""
MEASURE_PAIRS = 160
"""Rounds of the measurements' cost (:func:`measurement_cost`), each a pair of runs with and
without the device's measurements and a pair through NumPy snapshots: this VM's speed drifts
in bursts, so many short pairs (each pair's two runs side by side in time, on the same
trajectory) give a steadier median than a few long runs."""
LAMMPS_LINE = re.compile(r"LAMMPS (\d+) rank\(s\): (\d+) steps in ([\d.]+) s = (\d+) steps/s")


def find_lammps_bench(explicit: str | None) -> str | None:
    """The LAMMPS peer's bench.sh, only from a path the user gave (``--lammps-bench``, a file or
    the folder holding it; or the TAICHI_SHEAR_LAMMPS_BENCH environment variable): a script is
    never picked up from the current directory or beside the package by itself.  None if none
    was given; a given path that holds no bench.sh is an error."""
    given = explicit or os.environ.get("TAICHI_SHEAR_LAMMPS_BENCH")
    if not given:
        return None
    path = os.path.join(given, "bench.sh") if os.path.isdir(given) else given
    if not os.path.isfile(path):
        raise FileNotFoundError(f"--lammps-bench {given!r}: no LAMMPS bench script there")
    return os.path.abspath(path)


def run_lammps(script: str, steps: int) -> dict[int, float]:
    """{ranks: steps/s} from one bench.sh run (empty if LAMMPS is missing or fails)."""
    r = subprocess.run(["bash", script, str(steps)], capture_output=True, text=True, timeout=1800)
    out = {}
    for m in LAMMPS_LINE.finditer(r.stdout):
        out[int(m.group(1))] = float(m.group(4))
    if not out:
        sys.stderr.write(f"LAMMPS run gave no timing (rc {r.returncode}): {r.stderr[-500:]}\n")
    return out


def rss_bytes() -> int:
    """This process's resident memory (bytes), from /proc (0 where it cannot be read)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def shuffle(sim, seed: int = 0) -> None:
    """Renumber the flowing spheres in a random order (the state itself is unchanged)."""
    import numpy as np

    s = sim.snapshot()
    n = s.n_flow
    perm = np.random.default_rng(seed).permutation(n)
    x, v = s.x.copy(), s.v.copy()
    x[:n], v[:n] = x[:n][perm], v[:n][perm]
    sim.restore(x, v, s.acc[perm], s.step, s.wall_sums, s.wall_steps)


def simple_shear_params(cell, args, temperature: float, n: int = PAPER_N):
    """The Lees-Edwards box beside the cell: n spheres at the cell's mean volume fraction and
    e, sheared at the rate whose EKT temperature (Eq. 22) is ``temperature`` (V^2), and
    started at it."""
    from ekt.simple_shear import simple_shear

    from .params import Params

    nu, e = cell.scene.mean_volume_fraction, cell.params.contact.e
    rate = (temperature / float(simple_shear(nu, e)["T_over_du2"])) ** 0.5
    p = Params.from_dict({
        "scene": {"kind": "simple_shear", "n": n, "phi": nu, "shear_rate": rate,
                  "init_fluct": temperature**0.5, "seed": 12345},
        "contact": {"kn": cell.params.contact.kn, "e": e},
        "run": {"arch": args.arch, "threads": args.threads, "mode": args.mode,
                "precision": args.precision, "skin": args.skin, "progress": False, "kernels": "full",
                "steps_per_launch": 1000},
    })
    return p.validate()


def simple_shear_comparison(cell, args) -> list[tuple[str, float, float, float, float]]:
    """Steps/s of the cell and of Lees-Edwards boxes of the same N, interleaved repeat by
    repeat: (label, shear rate, median steps/s, steps per list build, mean T) for the cell,
    the box at the cell's temperature (the same collision rate per step) and the box at the
    map's velocity scale (T = 1 V^2).  All three bare: the cell's observers are set aside
    meanwhile (the boxes carry none)."""
    kept, cell.observers = cell.observers, []
    try:
        return _simple_shear_rates(cell, args)
    finally:
        cell.observers = kept


def _simple_shear_rates(cell, args) -> list[tuple[str, float, float, float, float]]:
    """simple_shear_comparison's runs, the cell without observers."""
    from .simulation import Simulation

    boxes = {"box, T of the cell": Simulation(simple_shear_params(cell, args,
                                                                  cell.mean_temperature())),
             "box, T = 1 V^2 (the map's)": Simulation(simple_shear_params(cell, args, 1.0))}
    sims = {"cell": cell, **boxes}
    for sim in boxes.values():
        sim.run(args.equil)
    rates = {k: [] for k in sims}
    builds0 = {k: (s.engine.list_builds(), s.step) for k, s in sims.items()}
    for _ in range(args.repeats):
        for k, sim in sims.items():
            t0 = time.perf_counter()
            sim.run(args.steps)
            rates[k].append(args.steps / (time.perf_counter() - t0))
    out = []
    for k, sim in sims.items():
        b0, s0 = builds0[k]
        per_build = (sim.step - s0) / max(1, sim.engine.list_builds() - b0)
        out.append((k, sim.scene.shear_rate, statistics.median(rates[k]), per_build,
                    sim.mean_temperature()))
    return out


def stepping_twin(sim, args):
    """The bench cell on the step-by-step engine (run.free_flight = false), started from sim's
    state (the same equilibrated cell; off the position grid by at most half a quantum)."""
    from .simulation import Simulation

    twin = Simulation(make_params(args.arch, args.threads, args.mode, args.precision, args.skin,
                                  args.n, args.sort_every, free_flight=False))
    s = sim.snapshot()
    twin.restore(s.x, s.v, s.acc, s.step, s.wall_sums, s.wall_steps)
    if not args.bare:
        default_measurements(twin)
    return twin


def jit_probe(args) -> int:
    """Child process: build the simulation, print the JIT time."""
    from .simulation import Simulation

    t0 = time.perf_counter()
    sim = Simulation(make_params(args.arch, args.threads, args.mode, args.precision, args.skin))
    sim.run(0)  # the free flight's kernel compiles at the first run (Simulation.run)
    total = time.perf_counter() - t0
    print(f"JIT {sim.timing_summary()['jit_s']:.3f} SETUP {total:.3f}")
    return 0


def measure_jit(args) -> dict:
    """Cold and warm JIT seconds, each in a fresh process (cold: an empty offline cache)."""
    cache = tempfile.mkdtemp(prefix="ti-cache-")
    out = {}
    try:
        for label in ("cold", "warm"):
            env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=cache)
            cmd = [sys.executable, "-m", "taichi_shear.bench", "--jit-probe", "--arch", args.arch,
                   "--threads", str(args.threads), "--mode", args.mode, "--precision",
                   args.precision, "--skin", str(args.skin)]
            r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
            m = re.search(r"JIT ([\d.]+) SETUP ([\d.]+)", r.stdout)
            out[label] = float(m.group(1)) if m else float("nan")
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    return out


def default_measurements(sim, device: bool = True):
    """Attach the shear cell's Measurements at the default intervals (run.slices,
    series_every, profile_every, history_window), as ``taichi-shear run`` attaches them, on the
    device or (``device=False``) through NumPy snapshots; returns it."""
    from .observers import Measurements
    from .params import RunParams

    d = RunParams()
    return Measurements(sim, d.slices, d.series_every, d.profile_every, 0,
                        history_every=d.history_window * d.profile_every, device=device)


def measurement_cost(sim, steps: int, rounds: int) -> dict:
    """The default measurements' cost, timed on one trajectory run twice: ``sim`` and a twin
    Simulation of the same parameters, both restored from sim's state, step in lockstep
    through ``rounds`` rounds of two runs of ``steps`` each.  In a round's first run one of
    the two carries the default Measurements on the device and the other none; in its second
    run one carries them through NumPy snapshots and the other none; the two swap roles each
    round, and which of a pair runs first alternates.  The measurements only read the state,
    so the paired runs do the same work step for step (the same list builds, the same
    contacts): their ratio is the measurements' cost, free of the trajectory's own variation
    (the free flight's work per 1000 steps varies by ~10 % along a run).  Two rounds first,
    untimed, compile what each copy uses in each role.

    Returns {"without", "device", "numpy" (median steps/s), "overhead" (per set: the median
    and quartiles of the paired overheads, a pair's time with over its time without, minus
    1), "total_overhead" (per set: the summed times with over without, minus 1: the
    copy-outs of full buffers (every DEFAULT_CAPACITY rows) counted at their share), "observers_share"
    (per set: the share of its wall time spent in its observers), "identical" (whether the
    two copies ended with the same positions and velocities, bit for bit), "teams" (the
    copies' threads at the start and at the end: a team that went on with one thread makes
    the pairs unlike), "sample_s" (:func:`sampler_time`)}.  A team's watch (run.team_watch)
    is off in both copies during the paired runs and restored after: on a busy machine it
    sent one copy, or both at different times, to one thread mid-way, so the pairs compared
    unlike runs; it runs with or without the measurements, so it is no part of their cost."""
    from .simulation import Simulation

    user = list(sim.observers)
    twin = Simulation(sim.params)
    s = sim.snapshot()
    copies = (sim, twin)
    watch = [c.params.run.team_watch for c in copies]
    try:
        for c in copies:
            c.params.run.team_watch = False
        return _paired_rounds(sim, copies, s, user, steps, rounds)
    finally:
        for c, w in zip(copies, watch):
            c.params.run.team_watch = w


def _paired_rounds(sim, copies, s, user, steps, rounds) -> dict:
    """:func:`measurement_cost`'s rounds on the two ``copies`` (sim first) from snapshot ``s``;
    ``user``: sim's own observers, given back at the end."""
    import numpy as np

    from .observers import Measurements
    from .params import RunParams

    bare = [o for o in user if not isinstance(o[1], Measurements)]
    for c in copies:  # both from the same state, the same sphere order, a fresh list
        c.restore(s.x, s.v, s.acc, s.step, s.wall_sums, s.wall_steps, sim.engine.order)
    teams = [c.team for c in copies]  # threads at the start (sim's may have gone on with one)
    sets = []  # per copy: {label: observers}
    for c in copies:
        c.observers = list(bare)
        obs = {"without": list(bare)}
        for label, device in (("device", True), ("numpy", False)):
            c.observers = list(bare)
            default_measurements(c, device)
            obs[label] = list(c.observers)
        sets.append(obs)
    times = {label: {"with": [], "without": []} for label in ("device", "numpy")}
    share = {label: [0.0, 0.0] for label in ("without", "device", "numpy")}
    for k in range(rounds + 2):  # rounds 0 and 1 untimed: each copy's compiles, in each role
        with_, without = copies if k % 2 == 0 else copies[::-1]
        for label in times:
            runs = [(with_, label, "with"), (without, "without", "without")]
            for c, lab, key in (runs if (k // 2) % 2 == 0 else runs[::-1]):
                c.observers = sets[copies.index(c)][lab]
                o0, t0 = c.timings["observers_s"], time.perf_counter()
                c.run(steps)
                wall = time.perf_counter() - t0
                if k >= 2:
                    times[label][key].append(wall)
                    share[lab][0] += c.timings["observers_s"] - o0
                    share[lab][1] += wall
    end = [c.snapshot() for c in copies]
    # a copy that went on with one thread (the watch in sim's timing before the pairs, or the
    # team's stall guard, ERR_TEAM, during them): the pairs compared unlike runs
    teams += [c.team for c in copies]
    every = times["device"]["without"] + times["numpy"]["without"]
    out = {"without": steps / statistics.median(every)}
    out.update({label: steps / statistics.median(t["with"]) for label, t in times.items()})
    out["overhead"] = {label: _quartiles([a / b - 1 for a, b in zip(t["with"], t["without"])])
                       for label, t in times.items()}
    out["total_overhead"] = {label: sum(t["with"]) / sum(t["without"]) - 1
                             for label, t in times.items()}
    out["observers_share"] = {label: o / w for label, (o, w) in share.items()}
    out["identical"] = bool(np.array_equal(end[0].x, end[1].x)
                            and np.array_equal(end[0].v, end[1].v))
    out["teams"] = teams
    dev = sets[0]["device"][-1][1]
    dev.sync()  # its rows copied out before the timing below refills its buffer
    sim.observers = sets[0]["device"]
    d = RunParams()
    out["sample_s"] = sampler_time(dev.dev, d.profile_every // d.series_every)
    sim.observers = user
    return out


def sampler_time(dev, rows_per_profile: int, buffers: int = 20) -> float:
    """Seconds the DeviceSampler ``dev`` spends per profile interval: ``rows_per_profile``
    series rows, one of them with the slice fields, then its share of the copy-out of a full
    buffer; the median over ``buffers`` buffers filled at the current step."""
    times = []
    for _ in range(buffers):
        t0 = time.perf_counter()
        for row in range(dev.capacity):
            dev.sample(row % rows_per_profile == 0)
        dev.take()
        times.append((time.perf_counter() - t0) * rows_per_profile / dev.capacity)
    return statistics.median(times)


def _interleaved_rates(sim, sets: dict, steps: int, repeats: int) -> dict:
    """Median steps/s with each set of observers in ``sets`` (label: observer list), runs
    alternated so all see the same machine state (each round in the other order), under
    "overhead" each later set's paired overhead against the first (median, lower and upper
    quartile of the rounds' rate ratios minus 1) and under "observers_share" each set's share
    of the timed wall time spent in its observers (Simulation.timings["observers_s"]); leaves
    the first set attached."""
    rates = {label: [] for label in sets}
    share = {label: [0.0, 0.0] for label in sets}  # seconds in the observers, seconds in all
    for k in range(repeats):
        for label, obs in (list(sets.items()) if k % 2 == 0 else list(sets.items())[::-1]):
            sim.observers = obs
            o0, t0 = sim.timings["observers_s"], time.perf_counter()
            sim.run(steps)
            wall = time.perf_counter() - t0
            rates[label].append(steps / wall)
            share[label][0] += sim.timings["observers_s"] - o0
            share[label][1] += wall
    sim.observers = next(iter(sets.values()))
    out = {label: statistics.median(r) for label, r in rates.items()}
    first = next(iter(sets))
    out["overhead"] = {label: _quartiles([a / b - 1 for a, b in zip(rates[first], r)])
                       for label, r in rates.items() if label != first}
    out["observers_share"] = {label: o / w for label, (o, w) in share.items()}
    return out


def _quartiles(x: list) -> tuple[float, float, float]:
    """(median, lower quartile, upper quartile) of x."""
    q = statistics.quantiles(x, n=4) if len(x) > 1 else [x[0]] * 3
    return statistics.median(x), q[0], q[2]


def busy_comparison(args) -> dict:
    """Steps/s of one thread and of a team of ``args.threads`` on a machine kept busy by
    ``args.busy`` CPU-bound child processes: each timed in a fresh process (this bench with
    --repeats 1, after --equil steps), alternated ``args.repeats`` times while the children
    spin.  Returns {threads: {"rates": [...], "fell_back": runs that went on with one
    thread}}."""
    spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
                for _ in range(args.busy)]
    out = {t: {"rates": [], "fell_back": 0} for t in (1, args.threads)}
    try:
        for _ in range(args.repeats):
            for t in out:
                cmd = [sys.executable, "-m", "taichi_shear.bench", "--no-lammps", "--no-jit",
                       "--no-launch", "--no-render", "--no-measure", "--no-stepping", "--bare",
                       "--threads", str(t), "--steps", str(args.steps), "--equil",
                       str(args.equil), "--repeats", "1"]
                r = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
                m = REPEAT_LINE.search(r.stdout)
                out[t]["rates"].append(float(m.group(1).replace(",", "")) if m else float("nan"))
                out[t]["fell_back"] += "slower than one thread" in r.stderr
    finally:
        for p in spinners:
            p.kill()
            p.wait()
    return out


def render_costs(sim, steps: int, repeats: int, out_dir: str) -> dict:
    """Seconds per 1280x720 frame of the cell (side and oblique views) and the slowdown of a run
    with live frames at the default interval (run.movie_every), interleaved with plain runs."""
    from render.movie import LiveViewer
    from render.views import Renderer

    from .params import RunParams

    r = Renderer(sim.scene, 1280, 720)
    x, v = sim.engine.positions(), sim.engine.velocities()
    out = {}
    for view in ("side", "oblique"):
        r.frame(x, v, view)
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            r.frame(x, v, view)
            times.append(time.perf_counter() - t0)
        out[view] = statistics.median(times)
    every = RunParams().movie_every
    bare = list(sim.observers)
    live = LiveViewer(sim, out_dir, every)
    live(sim)  # compile the renderer outside the timing
    r = _interleaved_rates(sim, {"without": bare, "with": list(sim.observers)},
                           max(steps, every), repeats)
    out["with"], out["without"] = r["with"], r["without"]
    live.close()
    out["every"] = every
    return out


def measure_launch_costs(n: int = 3472, reps: int = 2000) -> dict:
    """Microseconds per launch of: an empty kernel, one parallel top-level loop over n items,
    and the same loop serialized; median of 5 batches of ``reps`` launches."""
    import taichi as ti

    buf = ti.field(ti.f64, n)

    @ti.kernel
    def empty():
        pass

    @ti.kernel
    def parallel_loop():
        for i in range(n):
            buf[i] += 1.0

    @ti.kernel
    def serial_loop():
        ti.loop_config(serialize=True)
        for i in range(n):
            buf[i] += 1.0

    out = {}
    for name, k in (("empty", empty), ("parallel loop", parallel_loop),
                    ("serialized loop", serial_loop)):
        k()
        batches = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(reps):
                k()
            ti.sync()
            batches.append((time.perf_counter() - t0) / reps * 1e6)
        out[name] = statistics.median(batches)
    return out


BENCH_BOUNDS = {"steps": (1, 10**9), "equil": (0, 10**9), "repeats": (1, 1000),
                "n": (1, 10**7), "busy": (0, 256), "check_steps": (1, 10**9),
                "check_n": (1, 10**7)}
"""The allowed range of each whole-number flag of ``taichi-shear bench`` (--check-steps is
check_steps)."""


def check_args(args) -> None:
    """Refuse flags outside BENCH_BOUNDS and a --sizes that is not whole numbers >= 1,
    naming the flag and its range (ValueError), before anything is timed."""
    for name, (lo, hi) in BENCH_BOUNDS.items():
        value = getattr(args, name)
        if not lo <= value <= hi:
            raise ValueError(f"--{name.replace('_', '-')} {value} is outside the allowed "
                             f"range [{lo}, {hi}]")
    try:
        sizes = [int(t) for t in args.sizes.split(",") if t.strip()]
    except ValueError:
        sizes = []
    if not sizes or min(sizes) < 1 or max(sizes) > BENCH_BOUNDS["n"][1]:
        raise ValueError(f"--sizes {args.sizes!r} must be whole numbers in [1, "
                         f"{BENCH_BOUNDS['n'][1]}] separated by commas")


def main(argv: list[str] | None = None) -> int:
    from .params import parameter_option

    ap = argparse.ArgumentParser(prog="taichi-shear bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20000, help="timed steps per repeat")
    ap.add_argument("--equil", type=int, default=20000, help="untimed equilibration steps")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--n", type=int, default=PAPER_N,
                    help="flowing spheres: the paper's cell (3132) widened in x and z at its "
                         "density (25000, 200000, 1000000: scaling in N)")
    # the run's own parameters, with their types and ranges taken from the schema
    for flag, name in (("--arch", "run.arch"), ("--threads", "run.threads"),
                       ("--mode", "run.mode"), ("--precision", "run.precision"),
                       ("--skin", "run.skin"), ("--sort-every", "run.sort_every")):
        parameter_option(ap, flag, name)
    ap.add_argument("--lammps-bench", "--lammps-dir", dest="lammps_bench", default=None,
                    metavar="PATH", help="the LAMMPS peer's bench.sh (or its folder); without "
                    "it (or TAICHI_SHEAR_LAMMPS_BENCH) LAMMPS is not run")
    ap.add_argument("--no-lammps", action="store_true")
    ap.add_argument("--no-jit", action="store_true", help="skip the cold/warm JIT measurement")
    ap.add_argument("--no-launch", action="store_true", help="skip the launch-cost measurement")
    ap.add_argument("--no-render", action="store_true",
                    help="skip the frame time and live-rendering cost")
    ap.add_argument("--no-measure", action="store_true",
                    help="skip the cost of the measurements at their default intervals")
    ap.add_argument("--bare", action="store_true",
                    help="time the engine alone: the main run (and the step-by-step twin) "
                         "without the default measurements a user's run carries")
    ap.add_argument("--simple-shear", action="store_true",
                    help="also time Lees-Edwards boxes of the same N against the cell")
    ap.add_argument("--accuracy", action="store_true",
                    help="speed against error over dt, precision and skin (taichi_shear.accuracy)")
    ap.add_argument("--plot", default="docs/speed_vs_error.png",
                    help="with --accuracy: where to save the speed-error plot")
    ap.add_argument("--busy", type=int, default=0, metavar="K",
                    help="time one thread against the team of --threads while K CPU-bound "
                         "processes keep the machine busy (each run in a fresh process)")
    ap.add_argument("--team-gain", action="store_true",
                    help="the team of --threads (at least 2) against one thread, step by step, "
                         "in one process from one state: --repeats rounds of --steps steps at "
                         "--n (taichi_shear.team_bench)")
    ap.add_argument("--device-check", action="store_true",
                    help="the GPU path's check and scaling (taichi_shear.device_bench); "
                         "implied by --arch other than cpu")
    ap.add_argument("--scaling", action="store_true",
                    help="steps/s and memory against N (--sizes) for taichi-shear's CPU "
                         "configurations and LAMMPS, side by side (taichi_shear.scaling)")
    ap.add_argument("--scaling-plot", default="docs/scaling.png",
                    help="with --scaling: where to save the plot ('' for none)")
    ap.add_argument("--sizes", default="3132,25000,200000,1000000",
                    help="with --device-check or --scaling: the N of the scaling table "
                         "(comma-separated)")
    ap.add_argument("--check-steps", type=int, default=10000,
                    help="with --device-check: steps of the CPU/device agreement check")
    ap.add_argument("--check-n", type=int, default=PAPER_N,
                    help="with --device-check: flowing spheres of the agreement check's cell")
    ap.add_argument("--no-free-flight", action="store_true",
                    help="time the step-by-step engine (run.free_flight = false) as the main run")
    ap.add_argument("--no-stepping", action="store_true",
                    help="skip the step-by-step engine (run.free_flight = false) timed from the "
                         "same state between the repeats")
    ap.add_argument("--shuffle", action="store_true",
                    help="give the flowing spheres a random order first (as a long sheared run "
                         "mixes them): with --sort-every 0 the cost of an unsorted memory")
    ap.add_argument("--jit-probe", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    try:
        check_args(args)
    except ValueError as exc:
        print(f"taichi-shear bench: error: {exc}", file=sys.stderr)
        return 2
    if args.jit_probe:
        return jit_probe(args)
    if args.accuracy:
        from .accuracy import run_table
        from .io import machine_info

        mi = machine_info()
        print(f"# taichi-shear bench --accuracy\nmachine: {mi['processor']}, {mi['cores']} cores, "
              f"{time.strftime('%Y-%m-%d %H:%M')}")
        run_table(plot=args.plot)
        return 0

    from .io import machine_info
    from .params import RunParams
    from .simulation import Simulation

    print("# taichi-shear bench")
    print(f"command: taichi-shear bench {' '.join(argv if argv is not None else sys.argv[1:])}")
    mi = machine_info()
    print(f"machine: {mi['processor']}, {mi['cores']} cores, Python {mi['python']}, "
          f"{time.strftime('%Y-%m-%d %H:%M')}")
    if args.busy:
        res = busy_comparison(args)
        print(f"\n## one thread against a team of {args.threads}, {args.busy} CPU-bound "
              f"process(es) running, {args.steps} steps a run after {args.equil}, "
              f"{args.repeats} alternated runs each")
        print("| threads | steps/s (median) | runs | went on with one thread |")
        print("|---|---|---|---|")
        for t, r in res.items():
            print(f"| {t} | {statistics.median(r['rates']):,.0f} | "
                  f"{', '.join(f'{x:,.0f}' for x in r['rates'])} | {r['fell_back']} |")
        one, team = (statistics.median(res[t]["rates"]) for t in (1, args.threads))
        print(f"ratio team / one thread = {team / one:.2f} (target >= 0.9)")
        return 0
    if args.team_gain:
        from .team_bench import report as team_report

        return team_report(args.n, args.threads, args.skin, args.steps, args.repeats)
    if args.scaling:
        from .scaling import report as scaling_report

        sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
        return scaling_report(sizes, args.repeats, not args.no_lammps, args.skin,
                              args.scaling_plot or None)
    if args.device_check or args.arch != "cpu":
        from .device_bench import report

        sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
        return report(args.arch, args.check_steps, sizes, args.steps, args.repeats,
                      args.threads, args.check_n)
    rss0, t_setup = rss_bytes(), time.perf_counter()
    sim = Simulation(make_params(args.arch, args.threads, args.mode, args.precision, args.skin,
                                 args.n, args.sort_every, not args.no_free_flight))
    t_setup = time.perf_counter() - t_setup
    args.no_stepping = args.no_stepping or args.no_free_flight
    if args.shuffle:
        shuffle(sim)
    per_sphere = (rss_bytes() - rss0) / len(sim.scene.x)
    lx, lz = cell_size(args.n)
    print(f"cell: N = {sim.scene.n_flow} flowing + {sim.scene.n_wall} wall spheres, "
          f"{lx:.1f} x 18 x {lz:.1f} d; set-up {t_setup:.1f} s; memory {per_sphere:,.0f} bytes "
          f"a sphere (resident, after set-up and JIT)")
    print(f"taichi: arch {sim.backend['backend']}, mode {sim.mode}, threads {args.threads}, "
          f"free flight {'on' if sim.engine.lazy else 'off'}, "
          f"{'no measurements (--bare)' if args.bare else 'the default measurements on'}, "
          f"{args.precision}, skin {sim.engine.skin:g}{' (auto)' if args.skin == 0 else ''}, "
          f"dt = t_c/{sim.contact['t_c_over_dt']:.0f} = "
          f"{sim.dt:.4g}")
    if args.n != PAPER_N and not args.no_lammps and args.lammps_bench:
        print("LAMMPS peer not run: its bench.sh times the paper's cell only")
        args.no_lammps = True
    if not args.bare:
        default_measurements(sim)  # timed as a user's run goes: with its measurements
    sim.run(args.equil)
    try:
        script = None if args.no_lammps else find_lammps_bench(args.lammps_bench)
    except FileNotFoundError as exc:
        print(f"taichi-shear bench: error: {exc}", file=sys.stderr)
        return 2
    if not args.no_lammps and script is None:
        print("LAMMPS peer not run: give its script with --lammps-bench PATH (e.g. "
              "../shared/peers/lammps/bench.sh)")
    stepping = None if args.no_stepping else stepping_twin(sim, args)
    rates, lmp, step_rates = [], {1: [], 2: []}, []
    for rep in range(args.repeats):
        t0 = time.perf_counter()
        sim.run(args.steps)
        rates.append(args.steps / (time.perf_counter() - t0))
        line = f"repeat {rep + 1}: taichi {rates[-1]:,.0f} steps/s"
        if stepping is not None:
            t0 = time.perf_counter()
            stepping.run(args.steps)
            step_rates.append(args.steps / (time.perf_counter() - t0))
            line += f" | step by step {step_rates[-1]:,.0f}"
        if script:
            got = run_lammps(script, args.steps)
            for k, v in got.items():
                lmp.setdefault(k, []).append(v)
            line += "".join(f" | LAMMPS {k} rank(s) {v:,.0f}" for k, v in sorted(got.items()))
        print(line, flush=True)
    n = sim.scene.n_flow
    med = statistics.median(rates)
    print()
    print("| code | steps/s (median) | particle-steps/s | runs |")
    print("|---|---|---|---|")
    print(f"| taichi-shear ({sim.mode}, {args.threads} thread(s), {args.precision}) | {med:,.0f} | "
          f"{med * n:,.3g} | {', '.join(f'{r:,.0f}' for r in rates)} |")
    if step_rates:
        ms = statistics.median(step_rates)
        print(f"| taichi-shear, step by step (run.free_flight = false) | {ms:,.0f} | "
              f"{ms * n:,.3g} | {', '.join(f'{r:,.0f}' for r in step_rates)} |")
    best = None
    for k in sorted(lmp):
        if lmp[k]:
            m = statistics.median(lmp[k])
            best = m if best is None else max(best, m)
            print(f"| LAMMPS {k} rank(s) | {m:,.0f} | {m * n:,.3g} | "
                  f"{', '.join(f'{r:,.0f}' for r in lmp[k])} |")
    if step_rates:
        print(f"\nratio free flight / step by step = {med / statistics.median(step_rates):.2f}")
    if best:
        print(f"ratio taichi / best LAMMPS = {med / best:.2f} (target >= 4)")
    if sim.engine.lazy:
        st = sim.engine.free_flight_stats()
        print(f"free flight: {st['drifts_per_step']:.1f} of {n} flowing spheres drifted and "
              f"{st['pairs_checked_per_step']:.1f} of {int(sim.engine.nl.n_pairs[None]):,} listed "
              f"pairs checked a step (means over {st['steps']:,} steps; list builds' and launches' "
              f"full passes included), {st['events']:,} events")
    if args.simple_shear:
        rows = simple_shear_comparison(sim, args)
        print("\n| scene | shear rate (V/d) | steps/s (median) | steps per list build | T (V^2) |")
        print("|---|---|---|---|---|")
        for label, rate, med_s, per_build, temp in rows:
            print(f"| {label} | {rate:.4g} | {med_s:,.0f} | {per_build:,.0f} | {temp:.3g} |")
        ratio = rows[1][2] / rows[0][2]
        if sim.engine.lazy:  # a sliding box is stepped step by step: not the like-for-like ratio
            print(f"ratio simple-shear box (T of the cell) / cell in free flight = {ratio:.2f} "
                  f"(a sliding box has no free flight; --no-free-flight gives the ratio of like "
                  f"engines, target >= 0.85)")
        else:
            print(f"ratio simple-shear box (T of the cell) / cell = {ratio:.2f} (target >= 0.85)")
    if not args.no_jit:
        jit = measure_jit(args)
        print(f"JIT (compile) time: cold {jit['cold']:.2f} s, warm (offline cache) "
              f"{jit['warm']:.2f} s")
    if not args.no_measure:
        mc = measurement_cost(sim, MEASURE_STEPS, MEASURE_PAIRS)
        d = RunParams()
        oh = {k: ", ".join(f"{100 * x:.1f}" for x in v) for k, v in mc["overhead"].items()}
        tot = mc["total_overhead"]
        print(f"measurements at the default intervals (series every {d.series_every}, profiles "
              f"every {d.profile_every} steps, history rows of {d.history_window}), "
              f"{args.threads} thread(s), {MEASURE_PAIRS} rounds of {MEASURE_STEPS:,} steps, "
              f"two copies of the run in lockstep (one measured, one not, alternated): "
              f"without {mc['without']:,.0f} steps/s; on the device {mc['device']:,.0f}, "
              f"overhead {oh['device']} % (summed times {100 * tot['device']:.1f} %); through "
              f"NumPy snapshots {mc['numpy']:,.0f}, overhead {oh['numpy']} % (summed "
              f"{100 * tot['numpy']:.1f} %) (medians; overheads: median, quartiles of the "
              f"paired ratios); the two copies ended "
              f"{'bit-identical' if mc['identical'] else 'DIFFERENT (the measurements wrote the state?)'}")
        if len(set(mc["teams"])) > 1:
            print(f"NOTE: the copies did not keep one thread count (threads at the start "
                  f"{mc['teams'][0]} and {mc['teams'][1]}, at the end {mc['teams'][2]} and "
                  f"{mc['teams'][3]}: a copy went on with one thread before or during the pairs): the pairs "
                  f"compared unlike runs, so these overheads do not measure the measurements")
        per_interval = d.profile_every / mc["without"]
        sh = mc["observers_share"]
        print(f"time in the observers during those runs: on the device {100 * sh['device']:.1f} %, "
              f"through NumPy {100 * sh['numpy']:.1f} % of the wall time")
        print(f"the device sampler's own launches alone (the team's and the parallel mode's "
              f"way; the free flight fills its rows in its own launch): "
              f"{1e3 * mc['sample_s']:.3f} ms per profile interval "
              f"of {d.profile_every} steps ({1e3 * per_interval:.1f} ms of stepping without "
              f"measurements): {100 * mc['sample_s'] / per_interval:.1f} % of the run")
    if not args.no_render:
        rc = render_costs(sim, args.steps, args.repeats, tempfile.mkdtemp(prefix="bench-live-"))
        print(f"render: 1280x720 frame of the cell, side view {rc['side']:.3f} s, oblique "
              f"{rc['oblique']:.3f} s; live frames every {rc['every']} steps: "
              f"{rc['with']:,.0f} against {rc['without']:,.0f} steps/s without, overhead "
              f"{100 * (rc['without'] / rc['with'] - 1):.1f} %")
    if not args.no_launch:
        lc = measure_launch_costs()
        print(f"kernel launch cost ({args.threads} thread(s)), us per launch: " +
              ", ".join(f"{k} {v:.1f}" for k, v in lc.items()))
    builds = sim.engine.list_builds()
    print(f"neighbour-list builds: {builds} in {sim.step} steps "
          f"({sim.step / max(builds, 1):.0f} steps per build)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
