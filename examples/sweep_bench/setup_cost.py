"""What a run's set-up costs when one process runs several runs of one cell in turn (a sweep's
worker, a script, the test suite): the first compiles the engine, the later ones reuse it
(taichi_shear.reuse) unless --no-reuse.

    python examples/sweep_bench/setup_cost.py                  # 3 jobs, e = 0.5, 0.6, 0.7
    TI_OFFLINE_CACHE_FILE_PATH=$(mktemp -d) python examples/sweep_bench/setup_cost.py
                                                               # as on a clean machine
    python examples/sweep_bench/setup_cost.py --no-reuse       # every job builds its engine

Prints the machine, then per job its set-up (Job(params): scene, engine, compile) and its run
(4000 steps of the 412-sphere cell of examples/paper/sweep_quick.toml, measurements on, no
figures) in seconds.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--e", default="0.5,0.6,0.7", help="restitutions, one job each")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--no-reuse", action="store_true", help="never take a kept engine")
    args = ap.parse_args(argv)
    from taichi_shear import reuse
    from taichi_shear.params import Params
    from taichi_shear.runner import Job

    if args.no_reuse:
        reuse.MAX_KEPT = 0  # nothing is kept, so nothing is taken
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"offline cache: {os.environ.get('TI_OFFLINE_CACHE_FILE_PATH', '~/.cache/taichi')}")
    with tempfile.TemporaryDirectory() as tmp:
        for k, e in enumerate(float(x) for x in args.e.split(",")):
            p = Params.from_dict({
                "scene": {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "psi": "pi/5",
                          "placement": "lattice", "init": "linear", "init_fluct": 0.1},
                "contact": {"e": e},
                "run": {"steps": args.steps, "checkpoint_every": 0, "progress": False,
                        "figures": False, "out": os.path.join(tmp, f"job{k}")}})
            t0 = time.perf_counter()
            job = Job(p)
            t1 = time.perf_counter()
            job.run()
            t2 = time.perf_counter()
            print(f"job {k + 1} (e = {e}): set-up {t1 - t0:.2f} s, run {t2 - t1:.2f} s, "
                  f"engine {'reused' if job.sim.timing_summary()['jit_s'] < 0.05 else 'compiled'}")
            del job
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
