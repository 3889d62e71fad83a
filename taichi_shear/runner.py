"""``taichi-shear run``: one simulation with its standard outputs (see io.py for the formats)."""

from __future__ import annotations

import os

from . import io
from .measure import ProfileAverager
from .params import Params
from .simulation import Simulation


def run_job(p: Params) -> dict:
    """Run the validated parameters ``p`` and write summary.json, final_state.{npz,xyz} and, for
    the shear cell, the time-averaged profile (profile.csv/.npz) and its picture (profile.png).
    Returns the summary dict."""
    out = p.run.out
    os.makedirs(out, exist_ok=True)
    sim = Simulation(p, out=out)
    sc = sim.scene
    averager = None
    if sc.name == "shear":
        averager = ProfileAverager(sc.info["H"], sc.box[0], sc.box[2], p.run.slices)
        first = int(p.run.steps * p.run.sample_from)

        def sample(s: Simulation) -> None:
            if s.step >= first:
                averager.sample(*s.flowing())

        sim.attach(p.run.sample_every, sample)
    sim.run()
    snap = sim.snapshot()
    meta = sim.meta()
    io.write_state(os.path.join(out, "final_state.npz"), sim.state_arrays(snap), meta)
    io.write_xyz(os.path.join(out, "final_state.xyz"), snap["x"], snap["v"], sc.n_flow,
                 sc.wall_id, sc.box, sc.y_lo, snap["step"], snap["time"])
    if averager is not None and averager.samples:
        prof = averager.result()
        meta["profile"] = {"samples": averager.samples, "slices": p.run.slices,
                           "from_step": int(p.run.steps * p.run.sample_from),
                           "every": p.run.sample_every}
        io.write_profile(os.path.join(out, "profile"),
                         {"y": prof.y, "count": prof.count, "u": prof.u, "T": prof.T,
                          "nu_centres": prof.nu_centres}, meta)
        from render.plots import plot_run

        x, v = sim.flowing()
        plot_run(os.path.join(out, "profile.png"), prof, x, v, sc)
    io.write_json(os.path.join(out, "summary.json"), meta)
    return meta
