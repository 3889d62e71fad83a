"""``taichi-shear sweep SWEEP.toml``: many runs, one per core, resumable, with an index.

A sweep file has a ``[base]`` table of parameters (the sections of a scene file, as dotted keys
or nested tables) and a list of ``[[case]]`` tables, each with a ``name`` and the parameters it
changes::

    results = "results/fig19"      # where the runs and the index go
    [base]
    scene = { psi = "pi/5", init = "linear", init_fluct = 0.1 }
    run = { steps = 2000000 }
    [[case]]
    name = "psi5_e0.7"
    contact = { e = 0.7 }

Each case runs as its own ``taichi-shear run`` process in ``results/<name>``.  A case whose
summary.json shows it finished is skipped; one with a checkpoint is resumed from it; so the sweep
can be stopped (Ctrl-C stops every run at its next launch with a checkpoint) and started again.
``results/index.json`` and ``index.csv`` list every case with its state and main measurements.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import time
import tomllib

from .params import SECTIONS, ParameterError, Params

INDEX_FIELDS = ("name", "state", "step", "steady_step", "e", "psi", "n", "nu_mean_profile", "T",
                "p_bottom", "s_bottom", "slip_bottom", "trapped_bottom", "wall_s", "path")


def load_sweep(path: str, results: str | None = None) -> tuple[str, list[tuple[str, Params]]]:
    """(results folder, [(case name, validated Params with run.out set)]); ``results``
    replaces the file's results folder."""
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    unknown = set(data) - {"results", "base", "case"}
    if unknown:
        raise ParameterError(f"{path}: unknown keys {sorted(unknown)}; allowed: results, base, "
                             f"case")
    results = results or data.get("results", "results/sweep")
    base = data.get("base", {})
    cases = []
    names = set()
    for i, case in enumerate(data.get("case", [])):
        name = str(case.get("name", f"case{i}"))
        if name in names or not name or "/" in name:
            raise ParameterError(f"{path}: case name {name!r} must be unique, non-empty, no '/'")
        names.add(name)
        merged = {sec: dict(base.get(sec, {})) for sec in SECTIONS}
        for sec in SECTIONS:
            merged[sec].update(case.get(sec, {}))
        extra = set(case) - set(SECTIONS) - {"name"}
        if extra:
            raise ParameterError(f"{path}: case {name!r} has unknown keys {sorted(extra)}")
        merged["run"]["out"] = os.path.join(results, name)
        merged["run"]["progress"] = False
        cases.append((name, Params.from_dict(merged).validate()))
    if not cases:
        raise ParameterError(f"{path}: no [[case]] tables")
    return results, cases


def case_state(p: Params) -> str:
    """"done", "resumable" (a checkpoint is there) or "new"."""
    out = p.run.out
    summary = os.path.join(out, "summary.json")
    if os.path.exists(summary):
        with open(summary) as fh:
            s = json.load(fh)
        # summary.json is written only when a run ends; a run until steady ends before run.steps
        finished = p.run.until_steady or s.get("step", -1) >= p.run.steps
        if finished and s.get("params") == p.to_dict():
            return "done"
    if os.path.exists(os.path.join(out, "checkpoint.npz")):
        return "resumable"
    return "new"


def command(p: Params, state: str) -> list[str]:
    """The ``taichi-shear run`` command line of one case."""
    base = [sys.executable, "-m", "taichi_shear.cli", "run"]
    flags = []
    for sec, values in p.to_dict().items():
        for key, value in values.items():
            if value is None:
                continue
            text = ("true" if value else "false") if isinstance(value, bool) else repr(value) \
                if isinstance(value, float) else str(value)
            flags += [f"--{sec}.{key}", text]
    if state == "resumable":
        return base + ["--resume", p.run.out] + flags
    return base + flags


def write_index(results: str, cases: list[tuple[str, Params]], states: dict) -> list[dict]:
    rows = []
    for name, p in cases:
        row = {"name": name, "state": states.get(name, case_state(p)), "path": p.run.out,
               "e": p.contact.e, "psi": p.scene.psi, "n": p.scene.n}
        summary = os.path.join(p.run.out, "summary.json")
        if os.path.exists(summary):
            with open(summary) as fh:
                s = json.load(fh)
            row["step"] = s.get("step")
            m = s.get("measurements", {})
            for k in ("steady_step", "nu_mean_profile", "T", "p_bottom", "s_bottom",
                      "slip_bottom", "trapped_bottom"):
                row[k] = m.get(k)
            if m.get("p_bottom"):
                row["wall_s"] = m.get("s_bottom", 0.0) / m["p_bottom"]
        rows.append(row)
    os.makedirs(results, exist_ok=True)
    tmp = os.path.join(results, ".index.json.tmp")
    with open(tmp, "w") as fh:
        json.dump(rows, fh, indent=2)
    os.replace(tmp, os.path.join(results, "index.json"))
    tmp = os.path.join(results, ".index.csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=INDEX_FIELDS, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow(row)
    os.replace(tmp, os.path.join(results, "index.csv"))
    return rows


def run_sweep(path: str, jobs: int | None = None, log=print,
              only: list[str] | None = None, results: str | None = None) -> list[dict]:
    """Run every unfinished case (of those named in ``only``, if given), ``jobs`` at a time
    (default: one per core), into ``results`` (default: the file's results folder)."""
    if jobs is not None and jobs < 1:
        raise ParameterError(f"--jobs = {jobs} is outside the allowed range: at least 1")
    results, cases = load_sweep(path, results)
    all_cases = cases
    if only is not None:
        known = {n for n, _ in cases}
        missing = [n for n in only if n not in known]
        if missing:
            raise ParameterError(f"{path}: no case named {missing}; cases: {sorted(known)}")
        cases = [(n, p) for n, p in cases if n in set(only)]
    jobs = jobs or os.cpu_count() or 1
    todo = [(n, p, case_state(p)) for n, p in cases]
    states = {n: s for n, _, s in todo}
    queue = [(n, p, s) for n, p, s in todo if s != "done"]
    log(f"{len(cases)} cases: {sum(s == 'done' for s in states.values())} done, "
        f"{sum(s == 'resumable' for s in states.values())} to resume, "
        f"{sum(s == 'new' for s in states.values())} new; {jobs} at a time")
    running: dict[str, subprocess.Popen] = {}
    t0 = time.time()
    stopping = False

    def stop(signum, frame):
        nonlocal stopping
        stopping = True
        for proc in running.values():
            proc.send_signal(signal.SIGTERM)  # each run checkpoints at its next launch

    previous = signal.signal(signal.SIGINT, stop), signal.signal(signal.SIGTERM, stop)
    try:
        while queue or running:
            while queue and len(running) < jobs and not stopping:
                name, p, state = queue.pop(0)
                os.makedirs(p.run.out, exist_ok=True)
                logf = open(os.path.join(p.run.out, "run.log"), "a")
                running[name] = subprocess.Popen(command(p, state), stdout=logf,
                                                 stderr=subprocess.STDOUT)
                log(f"started {name} ({state})")
            time.sleep(0.2)
            for name in list(running):
                rc = running[name].poll()
                if rc is not None:
                    del running[name]
                    states[name] = "done" if rc == 0 else ("stopped" if rc in (130, 143)
                                                           else f"failed (exit {rc})")
                    log(f"{name}: {states[name]} after {time.time() - t0:.0f} s")
            if stopping and not running:
                break
    finally:
        signal.signal(signal.SIGINT, previous[0])
        signal.signal(signal.SIGTERM, previous[1])
    rows = write_index(results, all_cases, states)
    log(f"index written to {os.path.join(results, 'index.csv')} "
        f"({time.time() - t0:.0f} s)")
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="taichi-shear sweep", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweep_file")
    ap.add_argument("--jobs", type=int, default=None, help="runs at a time (default: cores)")
    ap.add_argument("--only", default=None, metavar="NAME,NAME",
                    help="run only these cases (comma-separated names)")
    ap.add_argument("--results", default=None, metavar="DIR",
                    help="results folder (default: the sweep file's `results`)")
    args = ap.parse_args(argv)
    only = [n.strip() for n in args.only.split(",") if n.strip()] if args.only else None
    try:
        rows = run_sweep(args.sweep_file, args.jobs, only=only, results=args.results)
    except (ParameterError, OSError) as exc:
        print(f"taichi-shear sweep: error: {exc}", file=sys.stderr)
        return 2
    ran = set(only) if only else {r["name"] for r in rows}
    return 0 if all(r["state"] == "done" for r in rows if r["name"] in ran) else 1
