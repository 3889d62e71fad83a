"""``taichi-shear run``: one simulation with its measurements, checkpoints and output files.

Schedule: the run goes to ``run.steps`` steps (or, with ``run.until_steady``, until the 10 %
criterion and the drift bound hold and then ``run.average_steps`` more; a run never steady by
``run.steps - run.average_steps`` averages its last ``run.average_steps`` steps, and its summary's
``steady_step`` is null).  Observers: the measurements every
``run.series_every`` steps, a checkpoint every ``run.checkpoint_every`` steps, an extended-XYZ
snapshot every ``run.snapshot_every`` steps.  SIGINT and SIGTERM stop the run at the end of the
current launch with a checkpoint; ``taichi-shear run --resume DIR`` continues it, bit for bit as
if it had never stopped.  Every file is written atomically (io.atomic_open), so a run killed even
by SIGKILL keeps its last complete checkpoint and never leaves a half-written file.
"""

from __future__ import annotations

import os
import shutil
import signal
import threading

import numpy as np

from . import io
from .homogeneous import ShearBoxMeasurements
from .observers import Measurements
from .params import ParameterError, Params
from .simulation import RunInterrupted, Simulation, build_scene, check_memory
from .status import LiveStatus
from .writers import CheckpointWriter, SnapshotWriter

CHECKPOINT = "checkpoint.npz"
LOCK = "run.lock"
RUN_FILES = ("summary.json", CHECKPOINT, "live.json", "last_good.npz", "final_state.npz", "final_state.xyz",
             "final_state.vtk", "profile.csv", "profile.npz", "profile.png", "timeseries.csv",
             "timeseries.npz", "temperature.png", "latest.png", "profiles_ekt.png", "history.csv",
             "history.npz", "history.png")
"""The files a run writes into its folder (besides movie_<view>.mp4, snapshots/ and the
movies made from them, snapshots_<view>.mp4; a sweep's
run.log and worker.json are the sweep's, and stay)."""


def run_files(out: str) -> list[str]:
    """The names of a run's own files present in ``out``."""
    if not os.path.isdir(out):
        return []
    names = sorted(os.listdir(out))
    return [n for n in names if n in RUN_FILES
            or (n.startswith(("movie_", "snapshots_")) and n.endswith(".mp4"))
            or (n == "snapshots" and os.path.isdir(os.path.join(out, n)))]


def prepare_folder(out: str, resume: bool, overwrite: bool) -> io.FolderLock:
    """Check ``out`` before any work: writable, not in use by another run (its lock is taken
    and returned), no stray temporary files; an earlier run's files are refused unless the run
    resumes it or ``overwrite`` asks to remove them (only a run's own files: :data:`RUN_FILES`,
    movies, snapshots/)."""
    io.check_writable_folder(out, "run.out")
    lock = io.FolderLock(os.path.join(out, LOCK), "run.out")
    if lock.previous:
        import warnings

        warnings.warn(f"the previous run in {out} ({lock.previous}) was killed; "
                      + ("continuing from its last checkpoint" if resume else
                         "its files are replaced" if overwrite else "its files are there"),
                      RuntimeWarning, stacklevel=3)
    io.remove_stale_temporaries(out)
    ours = run_files(out)
    if ours and not resume:
        if not overwrite:
            lock.release()
            key = sorted(ours, key=lambda n: n not in ("summary.json", CHECKPOINT))
            shown = ", ".join(key[:5]) + (", ..." if len(key) > 5 else "")
            raise ParameterError(
                f"run.out = {out!r} holds the files of an earlier run ({shown}); pass "
                f"--overwrite to replace them (only taichi-shear's own files are removed) or "
                f"--resume {out} to continue that run")
        for name in ours:
            path = os.path.join(out, name)
            shutil.rmtree(path) if os.path.isdir(path) else os.unlink(path)
    return lock


def same_folder(a: str, b: str) -> bool:
    """Whether paths ``a`` and ``b`` name one folder (links and relative forms resolved)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


class Job:
    """A run and its observers; ``resume`` = a folder holding a checkpoint to continue from;
    ``overwrite`` = remove an earlier run's files from the output folder (else they are an
    error).  The job holds the folder's lock (run.lock) until :meth:`run` returns."""

    def __init__(self, p: Params, resume: str | None = None, overwrite: bool = False):
        self.p = p
        self.out = p.run.out
        check_memory(p)  # before the folder is made
        # a run resumed into another folder starts that folder afresh: an earlier run's
        # files there are refused without --overwrite, as for a new run
        self.lock = prepare_folder(self.out, resume is not None and same_folder(resume, self.out),
                                   overwrite)
        try:
            self._setup(resume)
        except BaseException:
            self.lock.release()
            raise

    def _setup(self, resume: str | None) -> None:
        p = self.p
        scene = None
        if resume:  # the checkpoint is checked against the scene before any kernel is made
            path = os.path.join(resume, CHECKPOINT)
            state, meta = io.read_state(path)
            check_checkpoint_contents(path, state, meta, p)
            scene = build_scene(p)
            check_checkpoint_scene(path, state, scene)
        self.sim = Simulation(p, out=self.out, scene=scene)
        r = p.run
        self.phase = "transient" if r.until_steady else "fixed"
        self.meas = None
        observer = {"shear": Measurements, "simple_shear": ShearBoxMeasurements}.get(
            self.sim.scene.name)
        self.profile_bounds: dict = {}
        if observer is not None:
            start = 10**18 if r.until_steady else int(r.steps * r.sample_from)
            extra = {}
            if observer is Measurements:
                extra["history_every"] = r.history_window * r.profile_every
                if r.history_window:
                    self.profile_bounds = {"slip_drift": r.steady_slip_drift,
                                           "nu_drift": r.steady_nu_drift}
            self.meas = observer(self.sim, r.slices, r.series_every, r.profile_every,
                                 start, r.trap_depth, r.blocks, **extra)
        if resume:
            self._resume(path, state, meta)
        if r.checkpoint_every:
            CheckpointWriter(self.sim, self.checkpoint, r.checkpoint_every)
        if r.snapshot_every:
            SnapshotWriter(self.sim, self.out, r.snapshot_every)
        self.status = LiveStatus(self)
        self.sim.attach(r.series_every, self.status)
        self.live = None
        if r.live:
            from render.movie import LiveViewer

            self.live = LiveViewer(self.sim, self.out, r.movie_every, r.movie_view,
                                   r.movie_color, r.movie_width, r.movie_height)

    # ------------------------------------------------------------------ files
    def checkpoint(self) -> str:
        """Write the state, the wall-force sums and the measurements' state (atomically)."""
        sim = self.sim
        snap = sim.snapshot()
        arrays = sim.state_arrays(snap)
        arrays.update(wall_force=snap.wall_sums, wall_steps=snap.wall_steps,
                      order=sim.engine.order)
        if self.meas:
            arrays.update({"m_" + k: v for k, v in self.meas.state().items()})
        meta = sim.meta()
        meta["phase"] = self.phase
        meta["average_from"] = self.meas.average_from if self.meas else None
        path = os.path.join(self.out, CHECKPOINT)
        io.write_state(path, arrays, meta)
        return path

    def _resume(self, path: str, state: dict, meta: dict) -> None:
        check_checkpoint(path, state, meta, self.sim, self.meas)
        self.sim.restore(state["x"], state["v"], state["acc"], int(state["step"]),
                         state["wall_force"], int(state["wall_steps"]), state.get("order"))
        self.phase = meta.get("phase", self.phase)
        if self.meas:
            self.meas.load_state({k[2:]: v for k, v in state.items() if k.startswith("m_")})
            if meta.get("average_from") is not None:
                self.meas.average_from = int(meta["average_from"])
            r = self.p.run
            if self.phase == "fixed" and self.meas.average_from >= r.steps:
                raise ParameterError(
                    f"run.steps = {r.steps}: this run averages its profiles from step "
                    f"{self.meas.average_from} (run.sample_from of the run.steps it started "
                    f"with), so it would end with none; resume with run.steps > "
                    f"{self.meas.average_from}")

    # ------------------------------------------------------------------ running
    def run(self) -> dict:
        previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

        def ask_stop(signum, frame):
            self.sim.stop_requested = signal.Signals(signum).name

        # signal handlers can only be set in the main thread; a sweep's Dask task runs in a
        # worker thread and stops the run through sim.stop_requested instead
        handlers = threading.current_thread() is threading.main_thread()
        if handlers:
            for sig in previous:
                signal.signal(sig, ask_stop)
        try:
            try:
                self._run_phases()
            finally:
                if handlers:
                    for sig, handler in previous.items():
                        signal.signal(sig, handler)
                if self.live:
                    self.live.close()  # the movie is playable whatever stopped the run
            self.checkpoint()
            summary = self.write_outputs()
            self._final_status("done")
            return summary
        except RunInterrupted:
            self.checkpoint()
            self._final_status("stopped")
            raise
        except BaseException:
            self._final_status("failed")
            raise
        finally:
            self.lock.release()

    def _final_status(self, state: str) -> None:
        """live.json's last word; a failure to write it never hides the run's own outcome."""
        try:
            self.status.write(state)
        except Exception:  # noqa: BLE001 - e.g. the disk is full: the run's error matters more
            pass

    def target_step(self) -> int:
        """The step this run goes to, as far as it is known now."""
        if self.phase == "averaging":
            return int(getattr(self, "average_end", self.p.run.steps))
        return int(self.p.run.steps)

    def _run_phases(self) -> None:
        r, sim = self.p.run, self.sim
        if self.phase == "fixed":
            sim.run(max(0, r.steps - sim.step))
            return
        if self.phase == "transient":
            self._run_transient()
        end = getattr(self, "average_end", None) or (self.meas.average_from + r.average_steps)
        sim.run(max(0, end - sim.step))

    def _steady_step(self, after_step: int = -1) -> int | None:
        r = self.p.run
        window = int(round(r.steady_window / self.sim.dt))
        return self.meas.steady_step(window, r.steady_tol, r.steady_drift, after_step,
                                     r.steady_fraction, **self.profile_bounds)

    def _run_transient(self) -> None:
        """Run until the steady criterion holds, at most to run.steps - run.average_steps; then
        schedule the average (of the last run.average_steps steps if never steady)."""
        r, sim = self.p.run, self.sim
        chunk = r.series_every * max(1, (r.profile_every // r.series_every))
        cap = max(0, r.steps - r.average_steps)
        checked = -1
        steady = None
        while sim.step < cap and steady is None:
            sim.run(min(chunk, cap - sim.step))
            steady = self._steady_step(checked)
            checked = sim.step
        self.phase = "averaging"
        first = sim.step + (-sim.step) % r.profile_every
        self.meas.average_from = first
        self.average_end = first + r.average_steps

    def write_outputs(self) -> dict:
        sim, sc, out = self.sim, self.sim.scene, self.out
        snap = sim.snapshot()
        meta = sim.meta()
        io.write_state(os.path.join(out, "final_state.npz"), sim.state_arrays(snap), meta)
        io.write_xyz(os.path.join(out, "final_state.xyz"), snap.x, snap.v, sc.n_flow,
                     sc.wall_id, sc.box, sc.y_lo, snap.step, snap.time)
        io.write_vtk(os.path.join(out, "final_state.vtk"), snap.x, snap.v, sc.n_flow,
                     sc.wall_id, snap.step, snap.time)
        if self.meas:
            res = self.meas.results()
            scalars = {k: v for k, v in res.items() if k not in ("series", "profile")}
            if self.p.run.until_steady:
                scalars["steady_step"] = self._steady_step()
            self._write_history(scalars, meta)
            scalars["average_from_step"] = int(min(self.meas.average_from, sim.step))
            meta["measurements"] = scalars
            io.write_profile(os.path.join(out, "timeseries"), res["series"], meta)
            if self.p.run.figures:
                from render.plots import plot_temperature_history

                plot_temperature_history(os.path.join(out, "temperature.png"),
                                         res["series"]["time"], res["series"]["T"])
            if res["samples"]:
                io.write_profile(os.path.join(out, "profile"), res["profile"], meta)
                if self.p.run.figures:
                    from render.plots import plot_run

                    x, v = sim.flowing()
                    plot_run(os.path.join(out, "profile.png"), res["profile"], x, v, sc)
        io.write_json(os.path.join(out, "summary.json"), meta)
        return meta


    def _write_history(self, scalars: dict, meta: dict) -> None:
        """history.{csv,npz} and history.png where the run kept a profile history; the drifts
        of its last window (the steady window's length, or the run's last half) go into the
        summary's measurements."""
        hist_every = getattr(self.meas, "history_every", 0)
        if not hist_every or not self.meas.history["step"]:
            return
        hist = self.meas.history_arrays()
        window = int(round(self.p.run.steady_window / self.sim.dt))
        end = int(hist["step"][-1])
        start = max(0, min(end - window, end // 2))
        scalars["profile_drifts"] = self.meas.profile_drifts(start, end)
        io.write_history(os.path.join(self.out, "history"), hist, meta)
        if len(hist["step"]) >= 2 and self.p.run.figures:
            from render.plots import plot_history

            plot_history(os.path.join(self.out, "history.png"), hist, self.sim.scene.gap)


def run_job(p: Params, resume: str | None = None, overwrite: bool = False) -> dict:
    """Run validated parameters ``p`` (continuing the checkpoint in ``resume``, if given) and
    write summary.json, final_state.{npz,xyz}, checkpoint.npz and, for the shear cell,
    timeseries.{csv,npz}, profile.{csv,npz} and profile.png.  Returns the summary dict."""
    return Job(p, resume, overwrite).run()


def resume_params(folder: str) -> Params:
    """The parameters a checkpoint was written with (unvalidated, for overrides)."""
    _, meta = io.read_state(os.path.join(folder, CHECKPOINT))
    p = Params.from_saved(meta["params"])
    p.run.out = folder
    return p


CHECKPOINT_KEYS = ("x", "v", "acc", "step", "wall_force", "wall_steps", "n_flow", "wall_id")
OPTIONAL_MEASUREMENT_KEYS = {"wall_prev", "wall_prev_steps", "residence_count", "residence_steps"}
"""Measurement state a checkpoint may lack: one written before the wall sums became a running
counter held wall sums since the last sample, which is what a reading of zero means; one
written before the residences were a count and a sum holds their list instead.  (Keys
starting with ``history_`` are optional too: a checkpoint from before the profile history
continues with an empty one.)"""


PHASES = {True: ("transient", "averaging"), False: ("fixed",)}
"""The phases a checkpoint may record, by run.until_steady (runner docstring)."""
SCALAR_KEYS = ("step", "wall_steps", "n_flow", "m_residence_count", "m_residence_steps",
               "m_wall_prev_steps", "m_history_window_count")
"""Checkpoint entries that are one whole number >= 0."""
ROW_GROUPS = (("m_series_", "m_series_step"), ("m_profile_", "m_profile_steps"),
              ("m_history_", "m_history_step"))
"""Measurement series whose arrays grow together: every array of a group holds as many rows
as its step record (the series: as each other)."""


def _nan_allowed(key: str, state: dict) -> np.ndarray | bool:
    """Where a measurement entry may hold NaN: the temperature of an empty slice (nu = 0), in
    the profiles and in the profile history, and the history's slips (a one-slice run has
    none)."""
    val = state[key]
    if key in ("m_history_slip_bottom", "m_history_slip_top"):
        return np.isnan(val)
    for prefix in ("m_profile_", "m_history_"):
        nu = state.get(prefix + "nu")
        if key == prefix + "T" and nu is not None and np.shape(nu) == val.shape:
            return np.isnan(val) & (nu == 0)
    return False


def check_checkpoint_contents(path: str, state: dict, meta: dict, p: Params) -> None:
    """Refuse, before any work, a checkpoint whose entries cannot be what a run wrote: values
    that are not numbers, NaN or infinite values anywhere (state or measurements), a step that
    is not a whole number >= 0 or lies beyond ``run.steps``, measurement series of unequal
    lengths, an unknown phase, an averaging start that is not a step."""
    from . import __version__

    if meta.get("version") != __version__:
        raise io.StateFileError(f"{path}: written by taichi-shear {meta.get('version')!r}, "
                                f"this is {__version__}: its format may differ")
    for key, val in state.items():
        if val.dtype.kind not in "biuf":
            raise io.StateFileError(f"{path}: {key} holds {val.dtype} values, not numbers")
        if val.dtype.kind == "f" and not np.all(np.isfinite(val) | _nan_allowed(key, state)):
            raise io.StateFileError(f"{path}: {key} holds NaN or infinite values")
    for key in SCALAR_KEYS:
        if key in state:
            val = state[key]
            if val.ndim != 0 or val != np.floor(val) or val < 0:
                raise io.StateFileError(f"{path}: {key} = {val!r} is not a whole number >= 0")
    step = int(state.get("step", 0))
    if isinstance(meta.get("step"), int) and meta["step"] != step:
        raise io.StateFileError(f"{path}: its step {step} differs from its meta entry's "
                                f"{meta['step']}: the file was altered")
    if step > p.run.steps:
        raise ParameterError(f"run.steps = {p.run.steps} is below the checkpoint's step {step} "
                             f"({path}): a resumed run goes on to run.steps; pass --steps "
                             f"{step} or more")
    for prefix, steps_key in ROW_GROUPS:
        rows = {k: len(v) if v.ndim else -1 for k, v in state.items() if k.startswith(prefix)
                and k not in ("m_history_window_sum", "m_history_window_count")}
        if not rows:
            continue
        want = rows.get(steps_key, max(rows.values()))
        bad = sorted(k for k, n in rows.items() if n != want)
        if bad:
            raise io.StateFileError(f"{path}: the measurement series {bad[0]} holds "
                                    f"{rows[bad[0]]} rows where its group holds {want}")
        if steps_key in state and np.any(state[steps_key] > step):
            raise io.StateFileError(f"{path}: {steps_key} records steps after the "
                                    f"checkpoint's step {step}")
    for key, val in state.items():  # the slice profiles: one column per slice
        if key.startswith(("m_profile_", "m_history_")) and val.ndim == 2 \
                and val.shape[1] != p.run.slices:
            raise io.StateFileError(f"{path}: {key} has {val.shape[1]} columns, this run's "
                                    f"run.slices = {p.run.slices}")
    if "m_wall_prev" in state and state["m_wall_prev"].shape != (2, 3):
        raise io.StateFileError(f"{path}: m_wall_prev has shape {state['m_wall_prev'].shape}, "
                                f"not (2, 3) (a force on each wall)")
    phase = meta.get("phase")
    if phase is not None and phase not in PHASES[bool(p.run.until_steady)]:
        raise io.StateFileError(f"{path}: phase {phase!r} is not one of "
                                f"{PHASES[bool(p.run.until_steady)]} (run.until_steady = "
                                f"{p.run.until_steady})")
    start = meta.get("average_from")
    if start is not None and (isinstance(start, bool) or not isinstance(start, int)
                              or start < 0):
        raise io.StateFileError(f"{path}: average_from = {start!r} is not a step >= 0")
    if not isinstance(meta.get("scene", {}), dict):
        raise io.StateFileError(f"{path}: its scene entry is not a JSON object")


def check_checkpoint(path: str, state: dict, meta: dict, sim: Simulation, meas) -> None:
    """Refuse a checkpoint that cannot continue this run, with a message naming what is wrong:
    missing keys, another package version's format, shapes that do not match the scene,
    non-finite values, a missing measurement state."""
    check_checkpoint_scene(path, state, sim.scene)
    if meas is not None:
        check_measurement_state(path, state, meas)


def check_checkpoint_scene(path: str, state: dict, sc) -> None:
    """The checkpoint's keys, and its spheres against the scene ``sc`` (:func:`build_scene`)."""
    missing = [k for k in CHECKPOINT_KEYS if k not in state]
    if missing:
        raise io.StateFileError(f"{path}: not a complete checkpoint: missing {missing}")
    n_all = len(sc.x)
    want = {"x": (n_all, 3), "v": (n_all, 3), "acc": (sc.n_flow, 3), "wall_force": (2, 3)}
    for key, shape in want.items():
        if tuple(np.shape(state[key])) != shape:
            raise io.StateFileError(f"{path}: {key} has shape {tuple(np.shape(state[key]))}, "
                                    f"this run's scene needs {shape} ({sc.n_flow} flowing and "
                                    f"{sc.n_wall} wall spheres)")
        if not np.all(np.isfinite(state[key])):
            raise io.StateFileError(f"{path}: {key} holds NaN or infinite values")
    if int(state["n_flow"]) != sc.n_flow or not np.array_equal(state["wall_id"], sc.wall_id):
        raise io.StateFileError(f"{path}: its spheres (n_flow = {int(state['n_flow'])}) are not "
                                f"this scene's ({sc.n_flow})")
    if int(state["step"]) < 0 or int(state["wall_steps"]) < 0:
        raise io.StateFileError(f"{path}: negative step count")
    if "order" in state and not np.array_equal(np.sort(state["order"]), np.arange(sc.n_flow)):
        raise io.StateFileError(f"{path}: its order (the spheres' order in memory) is not a "
                                f"permutation of the {sc.n_flow} flowing spheres")
    for key, want in (("box", np.asarray(sc.box, float)), ("y_lo", np.asarray(sc.y_lo))):
        if key in state and (np.shape(state[key]) != want.shape
                             or not np.array_equal(state[key], want)):
            raise io.StateFileError(f"{path}: its {key} {np.asarray(state[key]).tolist()} is "
                                    f"not this run's scene's {want.tolist()}")
    n_trap = {k: np.shape(state[k]) for k in ("m_trap_since", "m_trap_wall") if k in state}
    for key, shape in n_trap.items():
        if shape != (sc.n_flow,):
            raise io.StateFileError(f"{path}: {key} has shape {shape}, this run's scene needs "
                                    f"({sc.n_flow},)")


def check_measurement_state(path: str, state: dict, meas) -> None:
    """The measurements' state in the checkpoint against a fresh one of this run's layout."""
    fresh = meas.state()
    wanted = {k for k in fresh if k not in OPTIONAL_MEASUREMENT_KEYS
              and not k.startswith("history_")}
    have = {k[2:] for k in state if k.startswith("m_")}
    if wanted - have:
        raise io.StateFileError(f"{path}: the measurements' state is incomplete (missing "
                                f"{sorted(wanted - have)[:3]})")
    for k in wanted & have:
        # series grow with the run: only their trailing axes (slices) and the per-sphere
        # arrays' lengths must match this scene
        have_shape, want_shape = np.shape(state["m_" + k]), np.shape(fresh[k])
        fixed = k.startswith("trap_")
        if (have_shape != want_shape) if fixed else (have_shape[1:] != want_shape[1:]):
            raise io.StateFileError(f"{path}: measurement state m_{k} has shape "
                                    f"{have_shape}, this run needs {want_shape}")

