"""Measurements attached to a run (read-only observers, docs/physics.md, "Measured fields").

:class:`Measurements` is called every ``series_every`` steps.  Each call appends to the time series
(space-averaged temperature, the wall stresses averaged over the interval, the trapped-sphere
counts); every ``profile_every`` steps from ``average_from`` on it also samples the slice fields.
:meth:`Measurements.results` turns them into time averages with block-averaged error bars.
With ``history_every`` > 0 the profile samples are also taken from the start of the run, and
every ``history_every`` steps their mean over the window just ended becomes one row of the
profile history (:meth:`history_arrays`: a kymograph of nu, u, T and the stresses; the slip and
the core volume fraction of each window), which the steady criterion reads (:meth:`steady_step`).
Its whole state round-trips through :meth:`state` / :meth:`load_state` (checkpoints).

On a live run the samples are taken on the device (:class:`taichi_shear.device_measure.
DeviceSampler`: one launch per sample into a buffer there, or with the free flight the row
filled at the end of the engine's own launch: :meth:`launch_sampler`) and copied out only
when something reads them (:meth:`sync`: the results, a checkpoint, the live status); the
steady test reads the waiting rows' temperatures alone.  The NumPy estimators of
:mod:`taichi_shear.measure` measure snapshots handed to :meth:`sample` (a
saved run's, or a live one's with ``device=False``), and the two agree to rounding.
"""

from __future__ import annotations

import numpy as np

from . import measure as M
from .measure import PROFILE_FIELDS  # noqa: F401  (re-exported: tests and examples read it here)
from .snapshot import Snapshot
from .units import SPHERE_VOLUME

SERIES = ("step", "time", "T", "p_bottom", "p_top", "s_bottom", "s_top", "trapped_bottom",
          "trapped_top")
HISTORY_SCALARS = ("step", "time", "samples", "slip_bottom", "slip_top", "nu_core")
"""Per history row: the window's end (step, time), its profile samples, the slips of its mean u
profile and its core volume fraction (:func:`core_volume_fraction`)."""

_NU, _T = PROFILE_FIELDS.index("nu"), PROFILE_FIELDS.index("T")
"""Rows of a profile sample's (fields, nslices) array: the volume fraction and temperature."""

CORE_SHARE = 0.25
"""Share of the slices, the densest, whose mean volume fraction is the core's: a quarter of the
gap (4.5 d of H = 18) is about the paper's dense core at low e, and wherever the core sits (or
whether it is one or two layers) the measure follows it."""


MIN_HALF_ROWS = 3
"""Fewest history rows in each half of a window for the profile drift to be judged."""


def core_volume_fraction(nu: np.ndarray, share: float = CORE_SHARE) -> float:
    """Mean volume fraction of the densest ``share`` of the slices of one profile."""
    k = max(1, int(round(share * len(nu))))
    return float(np.mean(np.sort(np.asarray(nu))[-k:]))


class Measurements:
    """Time series and slice profiles of a shear-cell run (see module doc).

    sim: the Simulation it observes (attached every ``series_every`` steps), or None to measure
    snapshots handed to :meth:`sample` (a saved run's; then give ``scene`` and ``contact``, a
    ContactParams).  nslices: slices across 0 <= y <= H; trap_depth: a sphere whose centre is
    below y = trap_depth (above H - trap_depth) counts as trapped at the bottom (top) wall;
    blocks: number of blocks of the block averages; history_every: steps between rows of the
    profile history (0: none; a multiple of profile_every); device: sample a live run on the
    device (default) or through NumPy snapshots (False).  Prepare (here) / per sample
    (:meth:`sample`) / conclude (:meth:`results`); it only reads what it is given.
    """

    def __init__(self, sim, nslices: int = 20, series_every: int = 500,
                 profile_every: int = 2000, average_from: int = 0, trap_depth: float = 0.0,
                 blocks: int = 10, *, history_every: int = 0, scene=None, contact=None,
                 device: bool = True):
        if profile_every % series_every:
            raise ValueError(f"profile_every = {profile_every} must be a multiple of "
                             f"series_every = {series_every}")
        if history_every % profile_every:
            raise ValueError(f"history_every = {history_every} must be 0 or a multiple of "
                             f"profile_every = {profile_every}")
        sc = sim.scene if sim is not None else scene
        contact = sim.params.contact if sim is not None else contact
        self.h, self.lx, self.lz = sc.gap, sc.box[0], sc.box[2]
        self.box = sc.box
        self.area = self.lx * self.lz
        self.n_flow = sc.n_flow
        self.nslices, self.series_every, self.profile_every = nslices, series_every, profile_every
        self.average_from, self.trap_depth, self.blocks = average_from, trap_depth, blocks
        self.kn = contact.kn
        self.gamma_pp, self.gamma_wall = contact.damping()
        self.wall_speed = sc.wall_speed
        # Eq. (27)'s reference: the mean of the 0 <= y <= H profile if no sphere sank below
        # y = 0 or rose above H (every sphere's whole volume inside the slices), N pi/6 / (H A)
        self.nu_untrapped = self.n_flow * SPHERE_VOLUME / (self.h * self.area)
        self._series = {k: [] for k in SERIES}
        self._profiles = {k: [] for k in PROFILE_FIELDS}
        self._profile_steps: list[int] = []
        self.history_every = history_every
        self._history = {k: [] for k in HISTORY_SCALARS + PROFILE_FIELDS}
        self.window_sum = np.zeros((len(PROFILE_FIELDS), nslices))  # this history window's
        self.window_count = 0                                        # profile samples
        self.trap_since = np.full(self.n_flow, -1, dtype=np.int64)  # step a sphere got trapped
        self.trap_wall = np.zeros(self.n_flow, dtype=np.int64)
        self.residence_count = 0  # finished trappings: how many, and their summed steps
        self.residence_steps = 0
        self.wall_prev, self.wall_prev_steps = np.zeros((2, 3)), 0
        self.dev = None  # the DeviceSampler of a live run
        self._filled_at: int | None = None  # the step whose row a launch filled
        self.launch_rows = 0  # rows the engine's launches filled (the rest: the sampler's own)
        self._pending_T: list[float] = []  # T of the first waiting rows, read for the steady test
        self._steady_cache: dict | None = None  # the recorded (step, T) as arrays (_steady_arrays)
        self.pending: list[tuple] = []  # its rows not copied out yet: (step, time, profile,
        #                                 history, the engine's wall_steps0)
        if sim is not None:
            if device:
                self.dev = self._sampler(sim.engine)
            sim.attach(series_every, self)
            self.wall_prev, self.wall_prev_steps = sim.wall_impulse()  # the interval starts here

    def _sampler(self, engine):
        from . import reuse
        from .device_measure import DeviceSampler

        # the same engine object (a kept sampler holds it), the same slices and contact law
        key = (id(engine), self.h, self.lx, self.lz, self.nslices, self.trap_depth, self.kn)
        return reuse.make(DeviceSampler, key, engine, self.h, self.lx, self.lz, self.nslices,
                          self.trap_depth, self.kn, self.gamma_pp, self.gamma_wall)

    # ------------------------------------------------------------------ what was measured
    # (read through these, which copy out the device's rows first)
    @property
    def series(self) -> dict:
        self.sync()
        return self._series

    @property
    def profiles(self) -> dict:
        self.sync()
        return self._profiles

    @property
    def profile_steps(self) -> list:
        self.sync()
        return self._profile_steps

    @property
    def history(self) -> dict:
        self.sync()
        return self._history

    # ------------------------------------------------------------------ sampling
    def profile_due(self, step: int) -> bool:
        """Whether ``step`` takes a profile sample (every profile_every from average_from on)."""
        return step % self.profile_every == 0 and step >= self.average_from

    def slices_due(self, step: int) -> bool:
        """Whether ``step`` computes the slice fields: for the average or for the history."""
        return self.profile_due(step) or (self.history_every > 0
                                           and step % self.profile_every == 0)

    def __call__(self, sim) -> None:
        if self.dev is None:
            self.sample(sim.snapshot(pairs=self.slices_due(sim.step), acc=False))
            return
        if self.dev.eng is not sim.engine:  # the run moved to a new engine (a regrown list)
            self._rebind(sim.engine)
        step = sim.step
        slices = self.slices_due(step)
        if self._filled_at == step:  # the launch that ended here filled the row
            self._filled_at = None
        else:
            self.dev.sample(slices)
        self.pending.append((step, step * sim.dt, self.profile_due(step),
                             slices and self.history_every > 0, sim.engine.wall_steps0))
        if len(self.pending) == self.dev.capacity:
            self.sync()

    # ------------------------------------------------------------------ in the launch
    # (Simulation.run: the free flight's launch fills the row of the step it ends at)
    def launch_sampler(self, sim):
        """The DeviceSampler the run's launches may fill rows of: this observer's, for the
        current engine, where that engine steps by the free flight's lazy launch; else None."""
        if self.dev is None or not sim.engine.lazy:
            return None
        if self.dev.eng is not sim.engine:
            self._rebind(sim.engine)
        return self.dev

    def launch_sample(self, end_step: int) -> int:
        """What the launch ending at ``end_step`` should sample (engine.SAMPLE_*): a row there
        if this observer is due, its profile row too if the slices are."""
        from .engine import SAMPLE_NONE, SAMPLE_PROFILE, SAMPLE_SERIES

        if end_step % self.series_every:
            return SAMPLE_NONE
        self.dev.prepare_row()
        return SAMPLE_PROFILE if self.slices_due(end_step) else SAMPLE_SERIES

    def filled(self, step: int) -> None:
        """The launch ending at ``step`` filled the row (it completed its steps, no guard
        fired): the observer's call at ``step`` only records it."""
        self.dev.row_filled()
        self._filled_at = step
        self.launch_rows += 1

    def _rebind(self, engine) -> None:
        """Copy out the old engine's rows and carry the trapping state to a new sampler."""
        self.sync()
        old = self.dev.trapping()
        self.dev = self._sampler(engine)
        self.dev.load_trapping(old["trap_since"], old["trap_wall"], old["residence_count"],
                               old["residence_steps"])

    def sync(self) -> None:
        """Copy the device's pending rows out and record them, in order (a no-op without):
        the series rows at once (arrays), the slice rows one by one."""
        if self.dev is None or not self.pending:
            return
        from .device_measure import ROW_STEPS, ROW_T, ROW_TRAP_BOTTOM, ROW_TRAP_TOP, ROW_WALL

        rows, self.pending = self.pending, []
        self._pending_T = []
        series, profiles = self.dev.take()
        step, time, profile, history, steps0 = (list(c) for c in zip(*rows))
        self._record_series(step, time, series[:, ROW_T],
                            series[:, ROW_WALL: ROW_WALL + 6].reshape(-1, 2, 3),
                            series[:, ROW_STEPS].astype(np.int64) - np.asarray(steps0),
                            series[:, ROW_TRAP_BOTTOM].astype(np.int64),
                            series[:, ROW_TRAP_TOP].astype(np.int64))
        rows = np.flatnonzero(np.logical_or(profile, history))
        vals = profiles[rows]  # (rows, fields, nslices)
        vals[:, _T] = np.where(vals[:, _NU] > 0, vals[:, _T], np.nan)
        for r, row in zip(rows, vals):
            self._record_slice_array(step[r], time[r], row, profile[r], history[r])

    def sample(self, snap: Snapshot) -> None:
        """Take one sample from a snapshot (of a live run or a saved one): the time series
        (the wall stresses from the change of the wall sums since the last sample; NaN where the
        snapshot has none) and, at profile steps from average_from on, the slice profiles."""
        x, v = snap.x[: self.n_flow], snap.v[: self.n_flow]
        step = snap.step
        status = M.trapped_mask(x[:, 1], self.h, self.trap_depth)
        self._track_trapping(status, step)
        sums = None if snap.wall_sums is None else np.asarray(snap.wall_sums)[None]
        self._record_series([step], [snap.time], [M.mean_temperature(x, v, self.h)], sums,
                            [snap.wall_steps], [int(np.sum(status == 1))],
                            [int(np.sum(status == 2))])
        if self.slices_due(step):
            self._record_slices(step, snap.time, self._slice_values(snap),
                                self.profile_due(step), self.history_every > 0)

    def _record_series(self, step, time, T, wall_sums, wall_steps, trapped_bottom,
                       trapped_top) -> None:
        """Append series rows (sequences, one entry a sample, in order): the wall stresses from
        the change of the wall sums (rows, 2, 3) since the sample before (NaN without sums:
        ``wall_sums`` None)."""
        n = len(step)
        if wall_sums is not None:
            sums = np.concatenate([self.wall_prev[None], np.asarray(wall_sums, dtype=float)])
            nsteps = np.diff(np.concatenate([[self.wall_prev_steps], wall_steps]))
            self.wall_prev, self.wall_prev_steps = sums[-1], int(wall_steps[-1])
            # the mean force per area on each wall over each interval
            f = np.diff(sums, axis=0) / np.maximum(nsteps, 1)[:, None, None] / self.area
        else:
            f = np.full((n, 2, 3), np.nan)
        # the flowing spheres push the bottom wall down and drag it along +x; the top oppositely
        cols = {"step": step, "time": time, "T": T, "p_bottom": -f[:, 0, 1], "p_top": f[:, 1, 1],
                "s_bottom": f[:, 0, 0], "s_top": -f[:, 1, 0], "trapped_bottom": trapped_bottom,
                "trapped_top": trapped_top}
        for k in SERIES:
            self._series[k].extend(np.asarray(cols[k]).tolist())

    def _record_slices(self, step: int, time: float, vals: dict, profile: bool,
                       history: bool) -> None:
        """Append one sample's slice fields ``vals`` (by PROFILE_FIELDS name) to the profile
        samples (``profile``) and the history window (``history``)."""
        self._record_slice_array(step, time, np.array([vals[k] for k in PROFILE_FIELDS]),
                                 profile, history)

    def _record_slice_array(self, step: int, time: float, vals: np.ndarray, profile: bool,
                            history: bool) -> None:
        """:meth:`_record_slices` of the fields as one (fields, nslices) array, in
        PROFILE_FIELDS order (the device's rows come so)."""
        if profile:
            for k, row in zip(PROFILE_FIELDS, vals):
                self._profiles[k].append(row)
            self._profile_steps.append(step)
        if history:
            self._add_to_history(vals, step, time)

    def _track_trapping(self, status: np.ndarray, step: int) -> None:
        was = self.trap_since >= 0
        now = status > 0
        left = was & (~now | (status != self.trap_wall))
        self.residence_count += int(np.sum(left))
        self.residence_steps += int(np.sum(step - self.trap_since[left]))
        self.trap_since[left] = -1
        entered = now & (self.trap_since < 0)
        self.trap_since[entered] = step
        self.trap_wall[entered] = status[entered]

    def _slice_values(self, snap: Snapshot) -> dict:
        """One snapshot's slice fields, by PROFILE_FIELDS name ((nslices,) each)."""
        x_all, v_all = snap.x, snap.v
        x, v = x_all[: self.n_flow], v_all[: self.n_flow]
        contacts = M.contact_list(x_all, v_all, self.n_flow, self.box, False, self.kn,
                                  self.gamma_pp, self.gamma_wall, pairs=snap.pairs)
        sf = M.slice_fields(x, v, self.h, self.lx, self.lz, self.nslices, contacts)
        vals = {"nu": sf.nu, "u": sf.u[:, 0], "T": sf.T, "sigma_yy": sf.normal_stress,
                "s": sf.shear_stress, "sigma_yy_kinetic": sf.stress_kinetic[:, 1, 1],
                "sigma_yy_contact": sf.stress_contact[:, 1, 1],
                "s_kinetic": -sf.stress_kinetic[:, 0, 1], "s_contact": -sf.stress_contact[:, 0, 1]}
        return vals

    def _add_to_history(self, vals: np.ndarray, step: int, time: float) -> None:
        """Add a sample's fields (fields, nslices) to this window's sums; at a window's end,
        append the window's mean."""
        self.window_sum += vals
        self.window_count += 1
        if step % self.history_every:
            return
        mean = self.window_sum / self.window_count
        row = dict(zip(PROFILE_FIELDS, mean))
        edges = M.slice_edges(self.h, self.nslices)
        y = 0.5 * (edges[1:] + edges[:-1])
        if self.nslices >= 2:
            row["slip_bottom"], row["slip_top"] = M.slip_velocities(y, row["u"], self.h,
                                                                    self.wall_speed)
        else:
            row["slip_bottom"] = row["slip_top"] = float("nan")
        row.update(step=step, time=time, samples=self.window_count,
                   nu_core=core_volume_fraction(row["nu"]))
        for k in self._history:
            self._history[k].append(row[k])
        self.window_sum[:] = 0.0
        self.window_count = 0

    # ------------------------------------------------------------------ results
    def series_arrays(self) -> dict:
        return {k: np.asarray(v) for k, v in self.series.items()}

    def history_arrays(self) -> dict:
        """The profile history: per row the HISTORY_SCALARS and the (rows, nslices) window means
        of the PROFILE_FIELDS, with ``y`` the slice centres (d)."""
        out = {k: np.asarray(self.history[k]) for k in HISTORY_SCALARS}
        for k in PROFILE_FIELDS:
            out[k] = np.asarray(self.history[k], dtype=float).reshape(-1, self.nslices)
        edges = M.slice_edges(self.h, self.nslices)
        out["y"] = 0.5 * (edges[1:] + edges[:-1])
        return out

    def steady_step(self, window_steps: int, tol: float = 0.1, drift: float | None = None,
                    after_step: int = -1, fraction: float = 0.0, slip_drift: float | None = None,
                    nu_drift: float | None = None) -> int | None:
        """First step at which the temperature series meets the 10 % criterion (and the drift
        bound, if given) over a window of ``window_steps`` steps (M.steady_index), or None.
        Windows ending at or before ``after_step`` are skipped (already checked); ``fraction``:
        the window's least share of the series so far (M.steady_index).  With ``slip_drift``
        (V) or ``nu_drift``, the profile history must also hold still over the same window
        (:meth:`profile_drifts`): each wall's slip and the core volume fraction may change by at
        most that much between the window's two halves."""
        w = max(2, window_steps // self.series_every)
        if len(self._series["T"]) + len(self.pending) < w:  # too short to pass
            return None
        s = dict(zip(("step", "T"), self._steady_arrays()))  # what the test reads
        first = int(np.searchsorted(s["step"], after_step, side="right"))
        accept = None
        if slip_drift is not None or nu_drift is not None:
            def accept(i0: int, i1: int) -> bool:
                d = self.profile_drifts(int(s["step"][i0]), int(s["step"][i1]))
                return d is not None and all(
                    bound is None or abs(d[key]) <= bound
                    for key, bound in (("slip_bottom", slip_drift), ("slip_top", slip_drift),
                                       ("nu_core", nu_drift)))
        k = M.steady_index(s["T"], w, tol, drift, first, fraction, accept)
        return None if k is None else int(s["step"][k])

    def _steady_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(step, T) of every sample so far, for the steady test after each chunk of a run.
        The recorded samples are converted to arrays once, when they are new.
        The device's waiting rows are not copied out: their T is read from the device one
        field read a row, each row once.  (A copy-out after every chunk cost 13-16 % of a
        free-flight run, a conversion of the whole series each time O(n) a test.)"""
        steps, temps = self._series["step"], self._series["T"]
        c = self._steady_cache
        if c is None or c["src"] is not temps or len(c["T"]) > len(temps):  # the series replaced
            c = self._steady_cache = {"src": temps, "step": np.empty(0, np.int64),
                                      "T": np.empty(0)}
        n0 = len(c["T"])  # the samples recorded since the last call, converted once
        c["step"] = np.concatenate([c["step"], np.asarray(steps[n0:], dtype=np.int64)])
        c["T"] = np.concatenate([c["T"], np.asarray(temps[n0:], dtype=float)])
        while len(self._pending_T) < len(self.pending):
            self._pending_T.append(self.dev.row_temperature(len(self._pending_T)))
        return (np.concatenate([c["step"], np.array([r[0] for r in self.pending], np.int64)]),
                np.concatenate([c["T"], self._pending_T]))

    def profile_drifts(self, step0: int, step1: int) -> dict | None:
        """Change (second half's mean minus first half's) of each wall's slip (V), the core
        volume fraction and the mean temperature (relative) over the history rows whose windows
        lie in (step0, step1]; None where a half has fewer than MIN_HALF_ROWS rows (too short a
        history to judge)."""
        h = self.history_arrays()
        steps = h["step"]
        if len(steps) == 0:
            return None
        rows = np.nonzero((steps - self.history_every >= step0) & (steps <= step1))[0]
        half = len(rows) // 2
        if half < MIN_HALF_ROWS:
            return None
        a, b = rows[:half], rows[len(rows) - half:]
        out = {k: float(np.mean(h[k][b]) - np.mean(h[k][a]))
               for k in ("slip_bottom", "slip_top", "nu_core")}
        t_mean = h["T"].mean(axis=1)  # slice-averaged; reported, the series tests T
        out["T_relative"] = float((t_mean[b].mean() - t_mean[a].mean()) / t_mean[rows].mean())
        out["window"] = [int(steps[rows[0]] - self.history_every), int(steps[rows[-1]])]
        return out

    def results(self) -> dict:
        """Time-averaged profiles (mean and block-averaged standard error) over the profile
        samples, the shear rate, wall stresses, slip, trapping and Eq. (27)."""
        out: dict = {"series": self.series_arrays(), "samples": len(self.profile_steps)}
        edges = M.slice_edges(self.h, self.nslices)
        y = 0.5 * (edges[1:] + edges[:-1])
        prof = {"y": y}
        if self.profile_steps:
            for k in PROFILE_FIELDS:
                mean, err = M.block_average(np.array(self.profiles[k]), self.blocks)
                prof[k], prof[k + "_err"] = mean, err
            du = np.array([np.gradient(u, y) for u in self.profiles["u"]])
            prof["du"], prof["du_err"] = M.block_average(du, self.blocks)
            out["slip_bottom"], out["slip_top"] = M.slip_velocities(y, prof["u"], self.h,
                                                                     self.wall_speed)
            nu_dem = float(np.mean(prof["nu"]))
            out["nu_mean_profile"] = nu_dem
            # Eq. (27) against the untrapped mean of the same slices (the paper's 0.44 is the
            # mean over its accessible volume, which a 0..H profile never reaches: 0.4555 here)
            out["trapped_thickness_eq27"] = M.trapped_thickness_eq27(self.n_flow, self.lx,
                                                                     self.lz, nu_dem,
                                                                     self.nu_untrapped)
        out["profile"] = prof
        s = out["series"]
        avg = s["step"] >= self.average_from if len(s["step"]) else np.zeros(0, bool)
        for k in ("p_bottom", "p_top", "s_bottom", "s_top", "T", "trapped_bottom",
                  "trapped_top"):
            if avg.sum() >= 2:
                mean, err = M.block_average(s[k][avg], self.blocks)
                out[k], out[k + "_err"] = float(mean), float(err)
        if "trapped_bottom" in out:
            out["trapped_thickness_count"] = 0.5 * (out["trapped_bottom"]
                                                    + out["trapped_top"]) / self.area
        trap = self._trapping()
        count = trap["residence_count"]
        out["residence_steps"] = {"finished": count,
                                  "mean": trap["residence_steps"] / count if count
                                  else float("nan"),
                                  "ongoing": int(np.sum(trap["trap_since"] >= 0))}
        return out

    def _trapping(self) -> dict:
        """trap_since, trap_wall (per flowing sphere), residence_count and residence_steps
        (the finished trappings), from the device on a live run."""
        if self.dev is not None:
            return self.dev.trapping()
        return {"trap_since": self.trap_since.copy(), "trap_wall": self.trap_wall.copy(),
                "residence_count": self.residence_count,
                "residence_steps": self.residence_steps}

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict:
        st = {f"series_{k}": np.asarray(v) for k, v in self.series.items()}
        for k, v in self.profiles.items():
            st[f"profile_{k}"] = np.asarray(v).reshape(-1, self.nslices)
        st["profile_steps"] = np.asarray(self.profile_steps, dtype=np.int64)
        trap = self._trapping()
        st["trap_since"], st["trap_wall"] = trap["trap_since"], trap["trap_wall"]
        st["residence_count"] = np.asarray(trap["residence_count"], dtype=np.int64)
        st["residence_steps"] = np.asarray(trap["residence_steps"], dtype=np.int64)
        st["wall_prev"] = np.asarray(self.wall_prev, dtype=np.float64)
        st["wall_prev_steps"] = np.asarray(self.wall_prev_steps, dtype=np.int64)
        for k in HISTORY_SCALARS:
            st[f"history_{k}"] = np.asarray(self.history[k], dtype=float)
        for k in PROFILE_FIELDS:
            st[f"history_{k}"] = np.asarray(self.history[k], dtype=float).reshape(-1, self.nslices)
        st["history_window_sum"] = self.window_sum.copy()
        st["history_window_count"] = np.asarray(self.window_count, dtype=np.int64)
        return st

    def load_state(self, st: dict) -> None:
        self.pending, self._pending_T = [], []
        self._series = {k: list(st[f"series_{k}"]) for k in SERIES}
        self._profiles = {k: list(st[f"profile_{k}"]) for k in PROFILE_FIELDS}
        self._profile_steps = [int(s) for s in st["profile_steps"]]
        self.trap_since, self.trap_wall = st["trap_since"].copy(), st["trap_wall"].copy()
        if "residence_count" in st:
            self.residence_count = int(st["residence_count"])
            self.residence_steps = int(st["residence_steps"])
        else:  # a checkpoint from before: the list of (wall, steps) of finished trappings
            res = np.asarray(st["residence"], dtype=np.int64).reshape(-1, 2)
            self.residence_count, self.residence_steps = len(res), int(res[:, 1].sum())
        if self.dev is not None:
            self.dev.load_trapping(self.trap_since, self.trap_wall, self.residence_count,
                                   self.residence_steps)
        if "wall_prev" in st:
            self.wall_prev = np.asarray(st["wall_prev"], dtype=np.float64)
            self.wall_prev_steps = int(st["wall_prev_steps"])
        if "history_window_sum" in st:
            self._history = {k: list(st[f"history_{k}"]) for k in self._history}
            for k in ("step", "samples"):
                self._history[k] = [int(a) for a in self._history[k]]
            self.window_sum = np.array(st["history_window_sum"], dtype=float)
            self.window_count = int(st["history_window_count"])
