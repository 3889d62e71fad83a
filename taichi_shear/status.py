"""``live.json``: what a run is doing now, for the viewer (``taichi-shear view``) and scripts.

A run rewrites ``<out>/live.json`` atomically about every :data:`LIVE_EVERY_S` seconds of
wall-clock (at step boundaries, as a read-only observer) and once when it ends.  It holds:

* ``state``: "running", "done", "stopped" (SIGINT/SIGTERM, with a checkpoint) or "failed";
* ``step``, ``target`` (the step the run goes to), ``time`` (d/V), ``steps_per_s`` (since the
  last write), ``eta_s``, ``T`` (mean granular temperature, V^2), ``updated`` (Unix time);
* ``params``: e, psi (rad), H (d), n, and ``contact``'s wall restitution;
* for the shear cell, ``series`` (time, T, p and s on each wall, trapped counts; at most
  :data:`SERIES_POINTS` points, evenly decimated) and ``profile`` (y, nu, u, T, du = u' and
  their standard errors; null before averaging has begun), as in timeseries.npz and profile.npz.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from . import io

LIVE = "live.json"
LIVE_EVERY_S = 3.0
"""Wall-clock seconds between two writes of live.json."""
SERIES_POINTS = 2000
"""Most time-series points live.json carries (the full series is in timeseries.npz)."""
PROFILE_KEYS = ("y", "nu", "u", "T", "du", "s", "sigma_yy")


class LiveStatus:
    """The observer that writes live.json (it only reads the simulation and measurements)."""

    def __init__(self, job):
        self.job, self.path = job, os.path.join(job.out, LIVE)
        self.last_t = 0.0
        self.last_step, self.last_clock = None, time.perf_counter()
        self.rate = 0.0

    def __call__(self, sim) -> None:
        now = time.perf_counter()
        if now - self.last_t >= LIVE_EVERY_S:
            self.write("running")

    def write(self, state: str) -> None:
        """Write live.json now with ``state``."""
        sim, job = self.job.sim, self.job
        now, step = time.perf_counter(), sim.step
        if self.last_step is not None and now > self.last_clock and step > self.last_step:
            self.rate = (step - self.last_step) / (now - self.last_clock)
        self.last_step, self.last_clock, self.last_t = step, now, now
        target = job.target_step()
        left = max(0, target - step)
        doc = {"state": state, "step": step, "target": target, "time": step * sim.dt,
               "steps_per_s": self.rate,
               "eta_s": left / self.rate if self.rate > 0 and state == "running" else None,
               "T": _finite(sim.mean_temperature()), "updated": time.time(),
               "params": _params(sim)}
        if job.meas is not None:
            res = job.meas.results()
            doc["series"] = decimated_series(res["series"])
            doc["samples"] = res["samples"]
            doc["profile"] = profile_lists(res["profile"]) if res["samples"] else None
        io.write_json(self.path, doc)


def _params(sim) -> dict:
    sc, p = sim.scene, sim.params
    return {"kind": sc.name, "e": p.contact.e, "e_wall": sim.contact["e_wall"],
            "psi": sc.info.get("psi"), "H": sc.info.get("H"), "n": sc.n_flow,
            "nu": sc.info.get("phi"),
            "out": sim.out}


def profile_lists(prof: dict) -> dict:
    """The PROFILE_KEYS columns of a profile (and their errors) as JSON lists."""
    return {k: json_list(v) for k, v in prof.items() if k.split("_err")[0] in PROFILE_KEYS}


def decimated_series(series: dict) -> dict:
    """A time series with at most SERIES_POINTS evenly spaced samples, as JSON lists."""
    n = len(series["step"])
    idx = np.unique(np.linspace(0, n - 1, min(n, SERIES_POINTS)).astype(int)) if n else []
    return {k: json_list(np.asarray(v)[idx]) for k, v in series.items()}


def json_list(a) -> list:
    """An array as a list of floats, NaN and inf as None (JSON has neither)."""
    return [_finite(float(x)) for x in np.asarray(a, float).ravel()]


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None
