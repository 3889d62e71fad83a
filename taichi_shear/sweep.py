"""``taichi-shear sweep SWEEP.toml``: a map of runs as Dask tasks, on one machine or a cluster.

A sweep file has a ``[base]`` table of parameters (the sections of a scene file, as dotted keys
or nested tables), a list of ``[[case]]`` tables, each with a ``name`` and the parameters it
changes, and an optional ``[cluster]`` table saying where the runs go::

    results = "results/fig19"      # where the runs and the index go
    [base]
    scene = { psi = "pi/5", init = "linear", init_fluct = 0.1 }
    run = { steps = 2000000 }
    [[case]]
    name = "psi5_e0.7"
    contact = { e = 0.7 }
    [cluster]                      # optional; default: kind = "local"
    kind = "slurm"                 # "local", "scheduler", "slurm" or "pbs"
    cores = 16                     # cores of one batch job
    memory = "32GB"
    walltime = "24:00:00"
    jobs = 4                       # batch jobs to start

Each case is one Dask task: one simulation in a worker process (Taichi is initialised once per
process and reused by the cases that process runs), in ``<results>/<name>``.  Every worker runs
one task at a time: it offers the resources ``process = 1`` and ``cores = <its share>``, and a
case asks for ``process = 1`` and ``cores = run.threads``.  By default a LocalCluster starts one
single-threaded worker process per core (per ``max(run.threads)`` cores when a case runs a
team).  ``--scheduler ADDRESS`` (or ``kind = "scheduler"``, ``address = ...``) submits to a
running cluster instead, whose workers must offer those resources (``dask worker ADDRESS
--nthreads 1 --resources "process=1,cores=1"``); ``kind = "slurm"`` or ``"pbs"`` starts a
dask-jobqueue cluster (``--show-job-script`` prints its batch script and exits).  On a cluster,
``--results`` must be on a file system every worker sees.

Fault tolerance: a finished case (summary.json with the same parameters) is skipped; a case with
a checkpoint resumes from it; a case whose folder holds a run with other parameters is refused
(``--restart-changed`` moves that folder aside and starts again), so a result is never relabelled.
A case whose worker dies (killed, node lost) is started again from its last checkpoint on
another worker, at most ``--retries`` times, then marked failed; a case that fails by itself (a
guard stopped the run, a bad value) is marked failed with the reason and does not stop the
others.  Ctrl-C (or SIGTERM) stops every run with a checkpoint at its next launch; run the same
command again to go on.  ``<results>/index.json`` and ``index.csv`` list every case with its
state, attempts, parameters hash and main measurements, rewritten as each case ends.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import os
import re
import shutil
import signal
import sys
import time
import uuid

from . import io
from .params import (
    SECTIONS,
    ParameterError,
    Params,
    read_toml,
    to_toml,
    trajectory_diff,
    trajectory_hash,
)

INDEX_FIELDS = ("name", "state", "attempts", "step", "steady_step", "e", "psi", "n",
                "nu_mean_profile", "T", "p_bottom", "s_bottom", "slip_bottom", "trapped_bottom",
                "wall_s", "params_hash", "reason", "path")
CASE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+=-]{0,127}")
"""A case name is a folder name: letters, digits and _ . + = -, not starting with a dot."""
CLUSTER_KINDS = ("local", "scheduler", "slurm", "pbs")
JOBQUEUE_KEYS = ("cores", "processes", "memory", "walltime", "queue", "account",
                 "job_extra_directives", "job_script_prologue", "local_directory", "log_directory",
                 "interface", "python")
PROGRESS_TOPIC = "taichi-shear-progress"
REPORT_EVERY_S = 1.0
"""Seconds between a running case's progress reports (and its look at the stop request)."""
WORKER_FILE = "worker.json"
CASE_FILE = "case.toml"
"""Each case's parameters as a scene file, written into its folder when it starts."""
SWEEP_LOCK = "sweep.lock"
QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "2s",
}
"""Dask settings of the local workers: a simulation shares its core with its worker's event
loop, and Dask's statistical profiler (a stack sample every 10 ms) and 20 ms loop ticks cost a
run ~5 % of its speed on a 2-core machine (docs/benchmarks.md).  On a cluster, put the same keys
in the workers' Dask configuration."""


# ---------------------------------------------------------------------- the sweep file
def load_sweep(path: str, results: str | None = None
               ) -> tuple[str, list[tuple[str, Params]], dict]:
    """(results folder, [(case name, validated Params with run.out set)], cluster table);
    ``results`` replaces the file's results folder."""
    data = read_toml(path, "sweep file")
    unknown = set(data) - {"results", "base", "case", "cluster"}
    if unknown:
        raise ParameterError(f"{path}: unknown keys {sorted(unknown)}; allowed: results, base, "
                             f"case, cluster")
    results = results or data.get("results", "results/sweep")
    if not isinstance(results, str) or not results or "\0" in results:
        raise ParameterError(f"{path}: results = {results!r} must be a folder path")
    base = _table(data.get("base", {}), f"{path}: [base]")
    typo = set(base) - set(SECTIONS)
    if typo:  # never silently ignored: the cases would run without it
        raise ParameterError(f"{path}: [base] has unknown keys {sorted(typo)}; allowed: "
                             f"{', '.join(SECTIONS)}")
    cases, names = [], set()
    for i, case in enumerate(data.get("case", [])):
        case = _table(case, f"{path}: [[case]] number {i + 1}")
        name = case.get("name", f"case{i}")
        _check_name(name, path, names)
        names.add(name)
        extra = set(case) - set(SECTIONS) - {"name"}
        if extra:
            raise ParameterError(f"{path}: case {name!r} has unknown keys {sorted(extra)}; "
                                 f"allowed: name, {', '.join(SECTIONS)}")
        merged = {}
        for sec in SECTIONS:
            merged[sec] = dict(_table(base.get(sec, {}), f"{path}: [base.{sec}]"))
            merged[sec].update(_table(case.get(sec, {}), f"{path}: case {name!r}: {sec}"))
        merged["run"]["out"] = os.path.join(results, name)
        merged["run"]["progress"] = False
        try:
            cases.append((name, Params.from_dict(merged).validate()))
        except ParameterError as exc:
            raise ParameterError(f"{path}: case {name!r}: {exc}") from exc
    if not cases:
        raise ParameterError(f"{path}: no [[case]] tables")
    cluster = _table(data.get("cluster", {}), f"{path}: [cluster]")
    check_cluster(cluster, path)
    return results, cases, cluster


def _table(value, where: str) -> dict:
    if not isinstance(value, dict):
        raise ParameterError(f"{where} must be a table of key = value pairs, not {value!r}")
    return value


def _check_name(name, path: str, seen: set) -> None:
    if not isinstance(name, str) or not CASE_NAME.fullmatch(name):
        raise ParameterError(
            f"{path}: case name {name!r} is not allowed: a plain string of letters, digits and "
            f"_ . + = - (at most 128, not starting with a dot; no path separators, '.', '..' "
            f"or NUL)")
    if name in seen:
        raise ParameterError(f"{path}: case name {name!r} must be unique")


def check_cluster(cluster: dict, path: str = "[cluster]") -> None:
    """Reject an unknown kind or key of the ``[cluster]`` table, before any work."""
    kind = cluster.get("kind", "local")
    if kind not in CLUSTER_KINDS:
        raise ParameterError(f"{path}: cluster.kind = {kind!r} is not one of {CLUSTER_KINDS}")
    allowed = {"local": ("kind", "workers", "dashboard"),
               "scheduler": ("kind", "address"),
               "slurm": ("kind", "jobs") + JOBQUEUE_KEYS,
               "pbs": ("kind", "jobs") + JOBQUEUE_KEYS}[kind]
    extra = set(cluster) - set(allowed)
    if extra:
        raise ParameterError(f"{path}: cluster.{sorted(extra)[0]} is not a key of a {kind!r} "
                             f"cluster; allowed: {', '.join(allowed)}")
    if kind == "scheduler" and not isinstance(cluster.get("address"), str):
        raise ParameterError(f"{path}: cluster.address (e.g. 'tcp://host:8786') is required "
                             f"with kind = 'scheduler'")
    for key in ("workers", "jobs", "cores", "processes"):
        if key in cluster and (not isinstance(cluster[key], int) or isinstance(cluster[key], bool)
                               or cluster[key] < 1):
            raise ParameterError(f"{path}: cluster.{key} = {cluster[key]!r} must be an integer "
                                 f">= 1")


# ---------------------------------------------------------------------- a case's folder
def case_status(p: Params) -> tuple[str, str]:
    """(state, reason): "done", "resumable" (a checkpoint of these parameters is there),
    "changed" (the folder holds a run with other parameters: reason names them) or "new"."""
    out = p.run.out
    summary = os.path.join(out, "summary.json")
    ckpt = os.path.join(out, "checkpoint.npz")
    saved, s = None, None
    if os.path.exists(summary):
        try:
            with open(summary) as fh:
                s = json.load(fh)
            saved = s.get("params")
        except (OSError, ValueError) as exc:
            return "changed", f"{summary} cannot be read ({exc})"
    if saved is None and os.path.exists(ckpt):
        try:
            saved = io.read_state(ckpt, meta_only=True)[1].get("params")
        except io.StateFileError as exc:
            return "changed", str(exc)
    if saved is None:
        return "new", ""
    try:
        diff = trajectory_diff(saved, p)
    except ParameterError as exc:
        return "changed", f"the saved parameters are not valid here ({exc})"
    if diff:
        return "changed", "; ".join(f"{n}: folder {a!r}, case {b!r}" for n, a, b in diff)
    if s is not None:
        # summary.json is written when a run ends; a run until steady ends before run.steps
        if p.run.until_steady or s.get("step", -1) >= p.run.steps:
            return "done", ""
    if os.path.exists(ckpt):
        return "resumable", ""
    return "new", ""


def case_state(p: Params) -> str:
    """The state alone of :func:`case_status`."""
    return case_status(p)[0]


def move_aside(out: str) -> str:
    """Rename a case folder to ``<out>.old-<n>`` (``--restart-changed``); returns the new path."""
    n = 1
    while os.path.exists(f"{out}.old-{n}"):
        n += 1
    shutil.move(out, f"{out}.old-{n}")
    return f"{out}.old-{n}"


# ---------------------------------------------------------------------- the task
def run_case(name: str, pdict: dict, stop_name: str | None) -> dict:
    """One case, run inside a Dask worker process: resumes from its checkpoint if there is one,
    reports progress to the client (topic :data:`PROGRESS_TOPIC`) and stops with a checkpoint
    when the sweep's stop event is set.  Returns {"name", "state", "step", "reason"}; a run that
    fails is a result ("failed" and why), not an exception, so Dask does not retry it."""
    from .runner import Job
    from .simulation import RunInterrupted, SimulationError

    p = Params.from_saved(pdict).validate()  # to_dict holds every kind's scene keys
    out = p.run.out
    stop = _stop_event(stop_name)
    if stop is not None and stop.is_set():
        return {"name": name, "state": "stopped", "step": None, "reason": "stopped before start"}
    state, reason = case_status(p)
    if state == "done":
        return {"name": name, "state": "done", "step": None, "reason": ""}
    if state == "changed":
        return {"name": name, "state": "failed", "step": None, "reason": reason}
    try:
        if state == "resumable":
            _reach_checkpoint(p, out)
        # the job checks and locks the folder and clears stray temporaries; a "new" case may
        # hold what an earlier failed attempt left (last_good.npz): overwritten
        job = Job(p, resume=out if state == "resumable" else None, overwrite=state == "new")
        with io.atomic_open(os.path.join(out, CASE_FILE)) as fh:
            fh.write(f"# sweep case {name}: taichi-shear run {CASE_FILE} reruns it alone\n")
            fh.write(to_toml(p))
        attempt = _record_worker(out)
        _log(out, f"attempt {attempt} ({state}) on {os.uname().nodename} pid {os.getpid()}")
        job.sim.attach(p.run.steps_per_launch, _Reporter(name, p.run.steps, stop))
        summary = job.run()
    except RunInterrupted as exc:
        _log(out, f"stopped at step {exc.step} with a checkpoint")
        return {"name": name, "state": "stopped", "step": exc.step, "reason": ""}
    except (SimulationError, ParameterError, ValueError, OSError) as exc:  # FolderLocked too
        if os.path.isdir(out):
            _log(out, f"failed: {exc}")
        return {"name": name, "state": "failed", "step": None,
                "reason": f"{type(exc).__name__}: {exc}"}
    _log(out, f"done at step {summary['step']}")
    return {"name": name, "state": "done", "step": summary["step"], "reason": ""}


def _reach_checkpoint(p: Params, out: str) -> None:
    """A sweep file shortened below a stopped case's checkpoint ends that case where it
    stopped: run.steps becomes the checkpoint's step (the resumed run writes its outputs and
    its summary records the steps it ran; a resume from the command line refuses instead)."""
    from .runner import CHECKPOINT

    try:
        step = io.read_state(os.path.join(out, CHECKPOINT), meta_only=True)[1].get("step")
    except io.StateFileError:
        return  # the job's own check names what is wrong
    if isinstance(step, int) and step > p.run.steps:
        _log(out, f"run.steps = {p.run.steps} is below the checkpoint's step {step}: the case "
                  f"ends there")
        p.run.steps = step


class _Reporter:
    """Observer of a running case: about once a second, sends its step and speed to the client
    and looks at the sweep's stop event (it only reads the simulation, and sets
    ``stop_requested``, the driver's own stop flag)."""

    def __init__(self, name: str, target: int, stop):
        self.name, self.target, self.stop = name, target, stop
        self.last_t, self.last_step = time.perf_counter(), None

    def __call__(self, sim) -> None:
        now = time.perf_counter()
        if self.last_step is not None and now - self.last_t < REPORT_EVERY_S:
            return
        rate = 0.0 if self.last_step is None else (sim.step - self.last_step) / (now - self.last_t)
        self.last_t, self.last_step = now, sim.step
        try:
            from distributed import get_worker

            get_worker().log_event(PROGRESS_TOPIC, {"name": self.name, "step": sim.step,
                                                    "target": self.target, "rate": rate})
        except ValueError:  # not inside a Dask worker (a direct call): nobody to tell
            pass
        if self.stop is not None and self.stop.is_set():
            sim.stop_requested = "SIGINT"


def _stop_event(name: str | None):
    if name is None:
        return None
    from distributed import Event

    return Event(name)


def _record_worker(out: str) -> int:
    """Write <out>/worker.json (host, pid, attempt); returns this attempt's number."""
    path = os.path.join(out, WORKER_FILE)
    attempt = 1
    try:
        with open(path) as fh:
            attempt = int(json.load(fh).get("attempt", 0)) + 1
    except (OSError, ValueError, AttributeError):
        pass
    io.write_json(path, {"host": os.uname().nodename, "pid": os.getpid(), "attempt": attempt,
                         "started": time.time()})
    return attempt


def _log(out: str, line: str) -> None:
    with open(os.path.join(out, "run.log"), "a") as fh:
        fh.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {line}\n")


# ---------------------------------------------------------------------- the cluster
def cluster_share(cases: list[tuple[str, Params]]) -> int:
    """Cores one worker offers: the largest run.threads of the cases."""
    return max(p.run.threads for _, p in cases)


def show_job_script(cluster: dict, share: dict) -> str:
    """The batch script the ``[cluster]`` table's jobs would run, with nothing written: the
    cluster is built in an empty temporary folder (dask-jobqueue creates its log_directory
    when a cluster is made; a relative one lands there, and the script's text is the same)."""
    import tempfile

    here = os.getcwd()
    with tempfile.TemporaryDirectory() as scratch:
        os.chdir(scratch)
        try:
            jq = make_jobqueue_cluster(cluster, share)
            try:
                return jq.job_script()
            finally:
                jq.close()
        finally:
            os.chdir(here)


def make_jobqueue_cluster(cluster: dict, share: int):
    """A dask-jobqueue SLURMCluster or PBSCluster from the ``[cluster]`` table, its workers
    single-threaded with the resources of :func:`run_case`'s tasks (not yet scaled)."""
    try:
        import dask_jobqueue
    except ImportError as exc:
        raise ParameterError(f"cluster.kind = {cluster['kind']!r} needs dask-jobqueue: pip "
                             f"install 'taichi-shear[cluster]'") from exc
    cores = int(cluster.get("cores", share))
    if cores < share:
        raise ParameterError(f"cluster.cores = {cores} is below the largest run.threads = "
                             f"{share} of the cases")
    processes = int(cluster.get("processes", cores // share))
    kwargs = {k: cluster[k] for k in JOBQUEUE_KEYS if k in cluster}
    kwargs.update(cores=cores, processes=processes, memory=cluster.get("memory", "4GB"),
                  worker_extra_args=["--resources", f"process=1,cores={cores // processes}"])
    kwargs["job_cpu"] = cores
    cls = {"slurm": dask_jobqueue.SLURMCluster, "pbs": dask_jobqueue.PBSCluster}[cluster["kind"]]
    if cluster["kind"] == "pbs":
        kwargs.pop("job_cpu")
        kwargs["resource_spec"] = f"select=1:ncpus={cores}:mem={kwargs['memory']}"
    return cls(**kwargs)


def start_cluster(cluster: dict, share: int, jobs: int | None, scheduler: str | None, log):
    """(client, cluster or None) for the table, the ``--jobs`` count and ``--scheduler``."""
    import dask
    from distributed import Client, LocalCluster

    kind = "scheduler" if scheduler else cluster.get("kind", "local")
    if kind == "scheduler":
        client = Client(scheduler or cluster["address"], timeout="30s")
        _check_workers(client, share)
        return client, None
    if kind == "local":
        n = jobs or cluster.get("workers") or max(1, (os.cpu_count() or 1) // share)
        # Ctrl-C in a terminal reaches the whole process group: the worker processes ignore
        # SIGINT (inherited from here while they start, and set by sweep_worker in each one,
        # a restarted worker included), so only this process acts on it and every run stops
        # with a checkpoint instead of dying with its worker
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            with dask.config.set(QUIET_WORKERS):
                lc = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                  preload=["taichi_shear.sweep_worker"],
                                  resources={"process": 1, "cores": share},
                                  dashboard_address=cluster.get("dashboard", ":8787"),
                                  silence_logs=logging.ERROR)
        finally:
            signal.signal(signal.SIGINT, old)
        return Client(lc), lc
    jq = make_jobqueue_cluster(cluster, share)
    jq.scale(jobs=int(cluster.get("jobs", 1)))
    log(f"submitted {cluster.get('jobs', 1)} {kind} job(s); the cases start as workers join")
    return Client(jq), jq


def _check_workers(client, share: int) -> None:
    """A running cluster's workers must offer process = 1 and cores >= share."""
    workers = client.scheduler_info().get("workers", {})
    if not workers:
        return  # workers may join later; the tasks wait for them
    ok = [w for w in workers.values() if w.get("resources", {}).get("process", 0) >= 1
          and w.get("resources", {}).get("cores", 0) >= share]
    if not ok:
        raise ParameterError(
            f"no worker of the scheduler offers the resources a case needs (process = 1, "
            f"cores >= {share}); start workers with: dask worker ADDRESS --nthreads 1 "
            f"--resources \"process=1,cores={share}\"")


# ---------------------------------------------------------------------- the index
def write_index(results: str, cases: list[tuple[str, Params]], records: dict) -> list[dict]:
    """Rewrite <results>/index.json and index.csv (atomically) from the case folders and the
    sweep's records ({name: {"state", "attempts", "reason"}})."""
    rows = []
    for name, p in cases:
        rec = records.get(name) or {}
        state, reason = case_status(p)
        row = {"name": name, "state": rec.get("state", state), "path": p.run.out,
               "attempts": rec.get("attempts", _attempts(p.run.out)),
               "reason": rec.get("reason", reason), "params_hash": trajectory_hash(p),
               "e": p.contact.e, "psi": p.scene.psi, "n": p.scene.n}
        summary = os.path.join(p.run.out, "summary.json")
        if os.path.exists(summary) and state == "done":
            with open(summary) as fh:
                s = json.load(fh)
            row["step"] = s.get("step")
            m = s.get("measurements", {})
            for k in ("steady_step", "nu_mean_profile", "T", "p_bottom", "s_bottom",
                      "slip_bottom", "trapped_bottom"):
                row[k] = m.get(k)
            if m.get("p_bottom") and m.get("s_bottom") is not None:
                row["wall_s"] = m["s_bottom"] / m["p_bottom"]
        rows.append(row)
    io.write_json(os.path.join(results, "index.json"), rows)
    with io.atomic_open(os.path.join(results, "index.csv"), newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=INDEX_FIELDS, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow(row)
    return rows


def _attempts(out: str) -> int:
    try:
        with open(os.path.join(out, WORKER_FILE)) as fh:
            return int(json.load(fh).get("attempt", 0))
    except (OSError, ValueError, AttributeError):
        return 0


# ---------------------------------------------------------------------- the driver
class _Board:
    """What the client knows of the sweep: each case's state and its last progress report."""

    def __init__(self, cases, todo):
        self.target = {n: p.run.steps for n, p in cases}
        self.todo = set(todo)
        self.state = {n: "queued" for n in todo}
        self.report: dict[str, dict] = {}
        self.t0 = time.time()
        self.last_line = 0.0

    def on_event(self, event) -> None:
        _, msg = event
        self.report[msg["name"]] = msg
        if self.state.get(msg["name"]) == "queued":
            self.state[msg["name"]] = "running"

    def line(self) -> str:
        count = {s: sum(v == s for v in self.state.values())
                 for s in ("done", "running", "failed", "stopped")}
        running = [n for n, s in self.state.items() if s == "running"]
        rate = sum(self.report[n]["rate"] for n in running if n in self.report)
        left = sum(self.target[n] - self.report.get(n, {}).get("step", 0)
                   for n, s in self.state.items() if s in ("queued", "running"))
        eta = left / rate if rate > 0 else math.inf
        eta_text = f"{eta:,.0f} s" if math.isfinite(eta) else "?"
        return (f"sweep: {count['done']}/{len(self.todo)} done, {count['running']} running, "
                f"{count['failed']} failed | {rate:,.0f} steps/s | ETA {eta_text} | "
                f"{time.time() - self.t0:.0f} s")


def run_sweep(path: str, jobs: int | None = None, log=print, only: list[str] | None = None,
              results: str | None = None, scheduler: str | None = None, retries: int = 2,
              restart_changed: bool = False) -> list[dict]:
    """Run every unfinished case (of those named in ``only``, if given) as Dask tasks into
    ``results`` (default: the file's results folder).  ``jobs``: worker processes of the
    LocalCluster (default: one per core); ``scheduler``: the address of a running cluster;
    ``retries``: how many times a case whose worker died is started again."""
    if jobs is not None and jobs < 1:
        raise ParameterError(f"--jobs = {jobs} is outside the allowed range: at least 1")
    if retries < 0:
        raise ParameterError(f"--retries = {retries} is outside the allowed range: at least 0")
    results, all_cases, cluster = load_sweep(path, results)
    cases = all_cases
    if only is not None:
        known = {n for n, _ in all_cases}
        missing = [n for n in only if n not in known]
        if missing:
            raise ParameterError(f"{path}: no case named {missing}; cases: {sorted(known)}")
        cases = [(n, p) for n, p in all_cases if n in set(only)]
    io.check_writable_folder(results, "--results")
    lock = io.FolderLock(os.path.join(results, SWEEP_LOCK), "the sweep's results folder")
    if lock.previous:
        log(f"warning: the previous sweep in {results} ({lock.previous}) was killed without "
            f"stopping its runs; its cases go on from their last checkpoints")
    try:
        return _sweep_locked(results, all_cases, cases, cluster, jobs, scheduler, retries,
                             restart_changed, log)
    finally:
        lock.release()


def _sweep_locked(results, all_cases, cases, cluster, jobs, scheduler, retries,
                  restart_changed, log) -> list[dict]:
    status = {n: case_status(p) for n, p in cases}
    changed = {n: r for n, (s, r) in status.items() if s == "changed"}
    if changed and not restart_changed:
        raise ParameterError(
            "these cases' folders hold runs with other parameters (rerun with "
            "--restart-changed to move them aside and start again): "
            + " | ".join(f"{n}: {r}" for n, r in changed.items()))
    for n in changed:
        log(f"{n}: parameters changed ({changed[n]}); old folder moved to "
            f"{move_aside(dict(cases)[n].run.out)}")
        status[n] = ("new", "")
    todo = [n for n, _ in cases if status[n][0] != "done"]
    log(f"{len(cases)} cases: {len(cases) - len(todo)} done, "
        f"{sum(status[n][0] == 'resumable' for n in todo)} to resume, "
        f"{sum(status[n][0] == 'new' for n in todo)} new")
    records: dict[str, dict] = {}
    if todo:
        records = _run_tasks(results, cases, todo, cluster, jobs, scheduler, retries, log)
    rows = write_index(results, all_cases, records)
    log(f"index written to {os.path.join(results, 'index.csv')}")
    return rows


def _run_tasks(results, cases, todo, cluster, jobs, scheduler, retries, log) -> dict:
    import dask
    from distributed import Event, wait

    share = cluster_share(cases)
    params = dict(cases)
    board = _Board(cases, todo)
    stop_name = f"taichi-shear-stop-{uuid.uuid4().hex}"
    stopping = {"n": 0}

    def on_signal(signum, frame):
        stopping["n"] += 1
        if stopping["n"] > 1:
            raise KeyboardInterrupt  # a second Ctrl-C: leave now (the checkpoints stay)

    with dask.config.set({"distributed.scheduler.allowed-failures": retries}):
        client, lc = start_cluster(cluster, share, jobs, scheduler, log)
    previous = signal.signal(signal.SIGINT, on_signal), signal.signal(signal.SIGTERM, on_signal)
    records: dict[str, dict] = {}
    try:
        if client.dashboard_link and lc is not None:
            log(f"Dask dashboard: {client.dashboard_link}")
        client.subscribe_topic(PROGRESS_TOPIC, board.on_event)
        stop = Event(stop_name, client=client)
        futures = {}
        for n in todo:
            p = params[n]
            futures[client.submit(run_case, n, p.to_dict(), stop_name, key=f"case-{n}-"
                                  f"{uuid.uuid4().hex[:8]}", pure=False, retries=0,
                                  resources={"process": 1, "cores": p.run.threads})] = n
        log(f"submitted {len(futures)} cases to {client.scheduler.address}")
        pending = set(futures)
        stop_sent = False
        tty = sys.stdout.isatty()
        while pending:
            try:
                done, pending = wait(pending, timeout=0.5, return_when="FIRST_COMPLETED")
            except TimeoutError:  # nothing finished in the last half second
                done = set()
            for fut in done:
                n = futures[fut]
                records[n] = _record(fut, n, params[n].run.out)
                board.state[n] = records[n]["state"]
                log(f"{n}: {records[n]['state']}"
                    + (f" ({records[n]['reason']})" if records[n]["reason"] else ""))
                write_index(results, cases, records)
            if stopping["n"] and not stop_sent:
                stop.set()
                stop_sent = True
                log("stopping: every run writes a checkpoint at its next launch")
            now = time.time()
            if now - board.last_line >= (1.0 if tty else 10.0) and pending:
                board.last_line = now
                line = board.line()
                sys.stdout.write(("\r" + line) if tty else (line + "\n"))
                sys.stdout.flush()
        if tty:
            sys.stdout.write("\n")
    finally:
        signal.signal(signal.SIGINT, previous[0])
        signal.signal(signal.SIGTERM, previous[1])
        client.close()
        if lc is not None:
            lc.close()
    return records


def _record(fut, name: str, out: str) -> dict:
    """The index record of a finished future: its result, or why its workers died."""
    try:
        res = fut.result()
        return {"state": res["state"], "reason": res["reason"], "attempts": _attempts(out)}
    except Exception as exc:  # KilledWorker (the worker died too often) or a lost task
        return {"state": "failed", "attempts": _attempts(out),
                "reason": f"{type(exc).__name__}: {exc}".splitlines()[0][:300]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="taichi-shear sweep", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweep_file")
    ap.add_argument("--jobs", type=int, default=None,
                    help="worker processes of the local cluster (default: one per core)")
    ap.add_argument("--only", default=None, metavar="NAME,NAME",
                    help="run only these cases (comma-separated names)")
    ap.add_argument("--results", default=None, metavar="DIR",
                    help="results folder (default: the sweep file's `results`; on a cluster, a "
                         "shared file system)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="submit to the running Dask scheduler at ADDRESS (tcp://host:8786)")
    ap.add_argument("--retries", type=int, default=2,
                    help="times a case whose worker died is started again (default 2)")
    ap.add_argument("--restart-changed", action="store_true",
                    help="move aside the folders of cases whose parameters changed, and rerun")
    ap.add_argument("--show-job-script", action="store_true",
                    help="print the batch script of the [cluster] table's jobs and exit")
    args = ap.parse_args(argv)
    only = [n.strip() for n in args.only.split(",") if n.strip()] if args.only else None
    try:
        if args.show_job_script:
            _, cases, cluster = load_sweep(args.sweep_file, args.results)
            if cluster.get("kind") not in ("slurm", "pbs"):
                raise ParameterError("--show-job-script needs a [cluster] table with kind = "
                                     "'slurm' or 'pbs'")
            print(show_job_script(cluster, cluster_share(cases)))
            return 0
        rows = run_sweep(args.sweep_file, args.jobs, only=only, results=args.results,
                         scheduler=args.scheduler, retries=args.retries,
                         restart_changed=args.restart_changed)
    except (ParameterError, io.OutputFolderError, io.StateFileError, OSError) as exc:
        print(f"taichi-shear sweep: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("taichi-shear sweep: interrupted; the runs keep their last checkpoints",
              file=sys.stderr)
        return 130
    ran = set(only) if only else {r["name"] for r in rows}
    states = [r["state"] for r in rows if r["name"] in ran]
    if all(s == "done" for s in states):
        return 0
    return 130 if "stopped" in states and "failed" not in states else 1
