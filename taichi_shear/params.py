"""Typed, validated parameters: one source of truth for every setting, its unit and its range.

Three sections, as in a scene file::

    [scene]   kind = "shear", n = 3132, psi = "pi/5", ...
    [contact] kn = 2e5, e = 0.7
    [run]     steps = 20000, arch = "cpu", ...

:func:`load_toml` reads a file, :func:`apply_overrides` applies ``--name value`` pairs from the CLI,
and :meth:`Params.validate` rejects every bad value before any work is done, with an error naming
the parameter and the allowed range (:class:`ParameterError`).  Units: d = 1, rho_p = 1, V = 1.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field
from typing import Any

from ekt.angles import pi_fraction

from . import contact as C
from . import units as U
from .units import SPHERE_VOLUME

PHI_MAX = 0.68
"""Largest volume fraction the schema admits for the box scenes (d^3/d^3); the placer's own
capacity for the given n (scenes.lattice_capacity) is checked as well."""
IMPOSED_STEP_SHARE = 0.5
"""Share of the drift guard's bound (skin/2 per step) that the fastest imposed velocity of a
simple-shear box, shear_rate L/2, may use; the rest is left to the velocity fluctuations."""
STEP_SKIN = 0.02
"""run.skin = 0 (auto) where every sphere and pair is stepped (d): the step-by-step schedules
(one thread with run.free_flight off, the team, the parallel mode) are fastest near it on the
paper's cell (docs/benchmarks.md)."""
FREE_FLIGHT_SKIN = 0.08
"""run.skin = 0 (auto) where the free flight's lazy schedule runs (d): a pair costs nothing
between its checks there, while a list build is O(N) and took half of the run's time at 0.02;
0.08 ran 1.3-2x faster than 0.02 from the paper's cell to N = 10^6 (docs/benchmarks.md)."""


class ParameterError(ValueError):
    """A parameter is unknown, of the wrong type or outside its allowed range."""


def spec(default, kind, lo=None, hi=None, lo_open=False, hi_open=False, choices=None,
         unit="", doc="", optional=False):
    """A dataclass field with its type, range and unit in the metadata."""
    meta = dict(kind=kind, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, choices=choices,
                unit=unit, doc=doc, optional=optional)
    return field(default=default, metadata=meta)


def _range_text(m) -> str:
    """The allowed values as words: a list, "true or false", "text", or an interval."""
    if m["choices"]:
        return "one of " + ", ".join(repr(c) for c in m["choices"])
    if m["kind"] is bool:
        return "true or false"
    if m["kind"] is str:
        return "a path" if m["doc"].endswith("folder") else "text"
    lo = "-inf" if m["lo"] is None else _fmt(m["lo"])
    hi = "inf" if m["hi"] is None else _fmt(m["hi"])
    left = "(" if (m["lo_open"] or m["lo"] is None) else "["
    right = ")" if (m["hi_open"] or m["hi"] is None) else "]"
    return f"{left}{lo}, {hi}{right}" + (f" {m['unit']}" if m["unit"] else "")


def _fmt(x) -> str:
    for name, val in (("pi/2", math.pi / 2), ("pi", math.pi)):
        if isinstance(x, float) and abs(x - val) < 1e-15:
            return name
    return f"{x:g}" if isinstance(x, float) else str(x)




def parse_angle(value: Any, name: str) -> float:
    """An angle in radians: a number, or a string such as "pi/5", "2pi/5", "0.2 pi"."""
    if isinstance(value, bool):
        raise ParameterError(f"{name} = {value!r} must be a number or a string like 'pi/5'")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        try:
            angle = pi_fraction(value)
        except ValueError as exc:
            raise ParameterError(f"{name} = {value!r}: {exc}; allowed: a number (rad) or a "
                                 f"fraction of pi such as 'pi/5'") from exc
        if angle is not None:
            return angle
        try:
            return float(value)
        except ValueError:
            pass
    raise ParameterError(f"{name} = {value!r} must be a number (rad) or a string like 'pi/5'")


EXACT_FLOAT_INT = 2**53
"""Integers below this in magnitude are exact as doubles: a count written as 1e6 is taken
from its float only there."""


def _int_from_text(low: str, name: str, value: str) -> int:
    """An integer parameter from command-line text: exactly, as Python's int reads it (any
    size, so the checks of its range see the very number); a float form such as 1e6 only
    where it is a whole number below EXACT_FLOAT_INT, where its float holds it exactly."""
    try:
        return int(low)
    except ValueError:
        pass
    try:
        f = float(low)
    except ValueError:
        _bad(name, value, int)
    if not f.is_integer():
        _bad(name, value, int)
    if abs(f) >= EXACT_FLOAT_INT:
        raise ParameterError(f"{name} = {value!r}: write this integer in full digits (as a "
                             f"float it is exact only below 2^53)")
    return int(f)


def _coerce(value: Any, m: dict, name: str, from_text: bool) -> Any:
    """Check (TOML) or convert (CLI text) one value to the field's type."""
    kind = m["kind"]
    if value is None:
        if m["optional"]:
            return None
        raise ParameterError(f"{name} must be given ({_range_text(m)})")
    if m["optional"] and isinstance(value, str) and value.strip().lower() in ("none", ""):
        return None  # TOML has no null: an optional parameter is switched off by "none"
    if from_text and isinstance(value, str):
        low = value.strip().lower()
        if kind is bool:
            if low in ("true", "1", "yes", "on"):
                return True
            if low in ("false", "0", "no", "off"):
                return False
            raise ParameterError(f"{name} = {value!r} must be true or false")
        if kind is int:
            return _int_from_text(low, name, value)
        if kind is float:
            try:
                return float(low)
            except ValueError:
                _bad(name, value, kind)
        if kind == "angle":
            return parse_angle(value, name)
        return value
    if kind == "angle":
        return parse_angle(value, name)
    if kind is bool:
        if not isinstance(value, bool):
            _bad(name, value, kind)
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            _bad(name, value, kind)
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            _bad(name, value, kind)
        return float(value)
    if kind is str and not isinstance(value, str):
        _bad(name, value, kind)
    return value


def _bad(name, value, kind):
    tname = {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}.get(
        kind, str(kind))
    raise ParameterError(f"{name} = {value!r} has the wrong type: it must be {tname}")


def _check_range(value, m: dict, name: str) -> None:
    if value is None:
        return
    if m["choices"] is not None:
        if value not in m["choices"]:
            raise ParameterError(f"{name} = {value!r} is not allowed: {_range_text(m)}")
        return
    lo, hi = m["lo"], m["hi"]
    bad = (
        (lo is not None and (value < lo or (m["lo_open"] and value == lo)))
        or (hi is not None and (value > hi or (m["hi_open"] and value == hi)))
        or (isinstance(value, float) and not math.isfinite(value))
    )
    if bad:
        raise ParameterError(
            f"{name} = {_fmt(value) if isinstance(value, float) else value} is outside the "
            f"allowed range {_range_text(m)}")


FRAME_MIN_WIDTH = 86
"""Narrowest frame (pixels): the colour bar's strip and 16 pixels of scene
(render.views.COLORBAR_PX + MIN_SCENE_PX; the tests check the sum)."""

MAX_SPHERES = 10_000_000
"""The most flowing spheres (scene.n), and the most wall spheres, a scene may hold."""


@dataclass
class SceneParams:
    """What is simulated."""

    kind: str = spec("shear", str, choices=U.SCENE_KINDS,
                     doc="shear: the paper's cell; binary: one collision; box: periodic box; "
                         "simple_shear: a Lees-Edwards box")
    n: int = spec(3132, int, lo=0, hi=MAX_SPHERES, doc="number of flowing spheres (shear, box)")
    psi: float = spec(math.pi / 5, "angle", lo=0.0, hi=math.pi / 2, lo_open=True, hi_open=True,
                      unit="rad", doc="wall bumpiness, sin(psi) = (1 + l)/2")
    lx: float = spec(20.0, float, lo=0.0, lo_open=True, unit="d", doc="cell length along x")
    lz: float = spec(10.0, float, lo=0.0, lo_open=True, unit="d", doc="cell width along z")
    h: float = spec(18.0, float, lo=1.0, unit="d", doc="gap between the bumpy walls' tops")
    wall: str = spec("hex", str, choices=U.WALL_KINDS, doc="bumpy wall kind")
    placement: str = spec("random", str, choices=U.PLACEMENTS,
                          doc="shear cell: flowing spheres placed at random (pushed apart "
                              "until none overlap) or on a jittered lattice")
    init: str = spec("linear", str, choices=U.INITS,
                     doc="initial velocities: at rest, or u = y/H")
    init_fluct: float = spec(0.0, float, lo=0.0, hi=10.0, unit="V",
                             doc="std of Gaussian initial velocity noise per component")
    wall_speed: float = spec(1.0, float, lo=0.0, hi=100.0, unit="V", doc="top wall speed")
    flat_walls: bool = spec(True, bool, doc="flat walls at y = -1 and H + 1")
    partner: str = spec("sphere", str, choices=U.PARTNERS,
                        doc="binary collision partner")
    speed: float = spec(1.0, float, lo=0.0, hi=100.0, lo_open=True, unit="V",
                        doc="binary collision impact speed")
    impact: float = spec(0.0, float, lo=0.0, hi=1.0, hi_open=True, unit="d",
                         doc="binary collision impact parameter")
    copies: int = spec(1, int, lo=1, hi=10_000,
                       doc="binary: side-by-side collisions, their onsets spread over one step")
    phi: float = spec(0.3, float, lo=0.0, hi=PHI_MAX, lo_open=True,
                      doc="box volume fraction (box, simple_shear)")
    shear_rate: float = spec(1.0, float, lo=0.0, hi=1e4, lo_open=True, unit="V/d",
                             doc="simple_shear: imposed shear rate du/dy of the sliding box")
    temperature: float = spec(1.0, float, lo=0.0, hi=100.0, lo_open=True, unit="V^2",
                              doc="box initial granular temperature")
    seed: int = spec(0, int, lo=0, hi=2**63 - 1, doc="random seed of the placement and noise")


@dataclass
class ContactParams:
    """Linear spring-dashpot contact law (normal only)."""

    kn: float = spec(2.0e5, float, lo=0.0, lo_open=True, unit="rho_p d V^2",
                     doc="normal stiffness")
    e: float = spec(0.7, float, lo=0.0, hi=1.0, lo_open=True,
                    doc="restitution of a pair of flowing spheres")
    e_wall: float | None = spec(None, float, lo=0.0, hi=1.0, lo_open=True, optional=True,
                                doc="restitution against walls (default: same gamma_n as pairs)")
    dashpot: str = spec("predicted", str, choices=U.DASHPOT_VELOCITIES,
                        doc="velocity the dashpot reads: v(t + dt) predicted from the half step, "
                            "or the half-step v(t + dt/2) as LAMMPS does")

    def damping(self) -> tuple[float, float]:
        """(gamma_pp, gamma_wall) in rho_p d^2 V."""
        g_pp = C.damping_from_restitution(self.e, self.kn, C.PAIR_REDUCED_MASS)
        g_w = g_pp if self.e_wall is None else C.damping_from_restitution(
            self.e_wall, self.kn, C.WALL_REDUCED_MASS)
        return g_pp, g_w

    def contact_time(self) -> float:
        return C.contact_time(self.kn, self.damping()[0], C.PAIR_REDUCED_MASS)

    def wall_restitution(self) -> float:
        return C.restitution(self.kn, self.damping()[1], C.WALL_REDUCED_MASS)


KERNEL_BUILDS = ("auto", "full", "quick")
"""run.kernels: how Taichi compiles the kernels (Params.optimised_kernels)."""

QUICK_BUILD_WORK = 1e9
"""Sphere-steps (run.steps x scene.n) up to which run.kernels = "auto" compiles the kernels
without Taichi's IR optimisations.  Measured on the paper's cell (docs/benchmarks.md, "Time to
first result"): the cold compile of its 17 kernels drops from 25.6 s to 4.9 s and its stepping
slows by 16 % (2.2e-10 s more a sphere-step), so a quick build costs at most ~0.5 s where the
offline cache already holds the full one, and saves ~20 s where it holds neither."""


@dataclass
class RunParams:
    """How it is run."""

    steps: int = spec(20000, int, lo=0, hi=10**12, doc="time steps to run")
    dt: float = spec(0.0, float, lo=0.0, unit="d/V", doc="time step; 0: t_c / steps_per_contact")
    steps_per_contact: float = spec(30.0, float, lo=1.0, doc="t_c / dt when dt = 0")
    skin: float = spec(0.0, float, lo=0.0, hi=0.5, unit="d",
                       doc="neighbour-list skin; 0: auto, 0.08 where the free flight's lazy "
                           "schedule runs (serial, one thread, f64, no sliding box), 0.02 "
                           "otherwise; it changes no result, only the speed")
    precision: str = spec("f64", str, choices=U.PRECISIONS, doc="floating-point precision")
    arch: str = spec("cpu", str, choices=U.ARCHES, doc="Taichi backend")
    threads: int = spec(1, int, lo=1, hi=1024,
                        doc="CPU threads: a team in the serial mode's kernel, or parallel loops; "
                            "either steps every sphere (no free flight), so one thread, the "
                            "default, ran fastest on every CPU cell where the free flight runs; "
                            "on a sliding (Lees-Edwards) box, where it does not, a team of 2 "
                            "ran 1.7x one thread (docs/benchmarks.md)")
    team_watch: bool = spec(True, bool,
                            doc="a team that waits at its barriers longer than one thread would "
                                "take goes on with one thread (off: it runs on, so runs at one "
                                "thread count stay bit-identical whatever the machine's load)")
    mode: str = spec("auto", str, choices=("auto",) + U.MODES,
                     doc="auto: serial on a 1-thread CPU, parallel otherwise")
    kernels: str = spec("auto", str, choices=KERNEL_BUILDS,
                        doc="how Taichi compiles the kernels: full (its IR optimisations on) or "
                            "quick (off: a cold compile of the paper's cell ~5x shorter, a "
                            "stepping ~16 % slower, the same trajectory bit for bit); auto: "
                            "quick for runs of at most 1e9 sphere-steps (run.steps x scene.n), "
                            "full above; Taichi's TI_ADVANCED_OPTIMIZATION, where set, decides")
    max_overlap: float = spec(0.05, float, lo=0.0, hi=0.5, lo_open=True, unit="d",
                              doc="overlap guard: a larger overlap stops the run")
    free_flight: bool = spec(True, bool,
                             doc="positions on a grid of 2^-52 of the cell's size, and in the serial "
                                 "mode with one thread (f64, no sliding box) spheres in free flight "
                                 "and pairs that cannot touch left alone between the steps that "
                                 "can change them (the same trajectory as stepping every one; "
                                 "false: the engine before, off the grid)")
    steps_per_launch: int = spec(1000, int, lo=1, hi=10**6, doc="steps per kernel launch (serial)")
    sort_every: int = spec(-1, int, lo=-1, hi=10**9,
                           doc="steps between spatial sorts of the spheres in memory (0: never; "
                               "-1: auto, every 20,000 steps from N = 20,000 up); a sort "
                               "changes the trajectory only by the order of the force sums")
    progress: bool = spec(True, bool, doc="show a progress line on stderr")
    figures: bool = spec(True, bool, doc="draw the run's PNGs (profile, temperature, history) "
                                         "at its end; false: only the data files (a sweep of "
                                         "many short cases spends seconds a case drawing)")
    out: str = spec("runs/shear", str, doc="output folder")
    slices: int = spec(20, int, lo=1, hi=10_000, doc="slices of the profiles across 0 <= y <= H")
    series_every: int = spec(1000, int, lo=1, hi=10**9,
                             doc="steps between time-series samples (T, wall stresses, trapping)")
    profile_every: int = spec(2000, int, lo=1, hi=10**9,
                              doc="steps between profile samples (a multiple of series_every)")
    sample_from: float = spec(0.5, float, lo=0.0, hi=1.0, hi_open=True,
                              doc="fraction of run.steps before profiles are averaged")
    until_steady: bool = spec(False, bool,
                              doc="run until the 10 % steady criterion holds, then average")
    steady_window: float = spec(200.0, float, lo=0.0, lo_open=True, unit="d/V",
                                doc="window of the steady-state criterion (long: at e = 0.5 the "
                                    "flow still drifts after 400 d/V)")
    steady_tol: float = spec(0.1, float, lo=0.0, hi=1.0, lo_open=True,
                             doc="allowed relative fluctuation of T about its window mean")
    steady_drift: float = spec(0.03, float, lo=0.0, hi=1.0, lo_open=True,
                               doc="allowed relative change of mean T between the two halves "
                                   "of the steady window")
    steady_fraction: float = spec(0.5, float, lo=0.0, hi=1.0,
                                  doc="the steady window also spans at least this fraction of "
                                      "the run so far (0.5: its last half; 0: a fixed window)")
    steady_slip_drift: float | None = spec(0.02, float, lo=0.0, hi=1.0, lo_open=True,
                                           optional=True, unit="V",
                                           doc="shear cell: allowed change of each wall's slip "
                                               "between the steady window's halves (none: "
                                               "not tested)")
    steady_nu_drift: float | None = spec(0.01, float, lo=0.0, hi=1.0, lo_open=True,
                                         optional=True,
                                         doc="shear cell: allowed change of the core volume "
                                             "fraction (densest quarter of the slices) between "
                                             "the steady window's halves (none: not tested)")
    history_window: int = spec(10, int, lo=0, hi=10**6,
                               doc="shear cell: profile samples averaged into one row of the "
                                   "profile history, history.npz (0: no history)")
    average_steps: int = spec(100_000, int, lo=1, hi=10**12,
                              doc="with until_steady: steps averaged once steady (or, if never "
                                  "steady, the last steps before run.steps, flagged)")
    trap_depth: float = spec(0.0, float, lo=-0.5, hi=0.5, unit="d",
                             doc="centre below y = trap_depth (above H - trap_depth): trapped")
    blocks: int = spec(10, int, lo=2, hi=1000, doc="blocks of the block-averaged error bars")
    checkpoint_every: int = spec(100_000, int, lo=0, hi=10**12,
                                 doc="steps between checkpoints (0: only at the end and on signals)")
    snapshot_every: int = spec(0, int, lo=0, hi=10**12,
                               doc="steps between extended-XYZ snapshots (0: none)")
    live: bool = spec(False, bool, doc="render live frames (movie MP4 + latest.png) while running")
    movie_every: int = spec(20000, int, lo=1, hi=10**12, doc="steps between live frames")
    movie_view: str = spec("side", str,
                           choices=U.VIEWS,
                           doc="view of the live frames")
    movie_color: str = spec("vx", str, choices=U.COLORINGS,
                            doc="colouring of the live frames")
    movie_width: int = spec(1280, int, lo=FRAME_MIN_WIDTH, hi=8192,
                            doc="live frame width, colour bar included (pixels, even)")
    movie_height: int = spec(720, int, lo=16, hi=8192, doc="live frame height (pixels, even)")

    def section(self, name: str) -> dict:
        """The values of one section of :data:`RUN_SECTIONS` ("integrator", "backend",
        "output", "live")."""
        if name not in RUN_SECTIONS:
            raise KeyError(f"no run section {name!r}; sections: {', '.join(RUN_SECTIONS)}")
        return {k: getattr(self, k) for k in RUN_SECTIONS[name]}


SCENE_KIND_FIELDS = {
    "shear": ("n", "psi", "lx", "lz", "h", "wall", "placement", "init", "init_fluct",
              "wall_speed", "flat_walls", "seed"),
    "binary": ("partner", "speed", "impact", "copies"),
    "box": ("n", "phi", "temperature", "seed"),
    "simple_shear": ("n", "phi", "shear_rate", "init_fluct", "seed"),
}
"""The scene parameters each kind reads (besides ``kind``); another kind's parameter, named in a
file or a flag (even at its default value) or set away from its default, is an error, never
silently ignored."""

RUN_SECTIONS = {
    "integrator": ("steps", "dt", "steps_per_contact", "skin", "max_overlap", "free_flight",
                   "steps_per_launch", "sort_every"),
    "backend": ("arch", "precision", "threads", "team_watch", "mode", "kernels"),
    "output": ("out", "progress", "figures", "slices", "series_every", "profile_every",
               "sample_from", "until_steady", "steady_window", "steady_tol", "steady_drift", "steady_fraction",
               "steady_slip_drift", "steady_nu_drift", "history_window",
               "average_steps", "trap_depth", "blocks", "checkpoint_every", "snapshot_every"),
    "live": ("live", "movie_every", "movie_view", "movie_color", "movie_width", "movie_height"),
}
"""The run table in four sections: how it integrates, where it runs, what it measures and
writes, and the live viewer.  A scene file keeps them in one flat [run] table (the names are
unique), ``taichi-shear params`` lists them by section, and ``RunParams.section(name)`` gives
one as a dict."""


SECTIONS = {"scene": SceneParams, "contact": ContactParams, "run": RunParams}


@dataclass
class Params:
    scene: SceneParams = field(default_factory=SceneParams)
    contact: ContactParams = field(default_factory=ContactParams)
    run: RunParams = field(default_factory=RunParams)
    given: set = field(default_factory=set, repr=False, compare=False)
    """The parameters a file or a flag named (``section.name``): another scene kind's parameter
    named there is an error even at its default value."""

    # ------------------------------------------------------------------ derived
    def time_step(self) -> float:
        """dt (d/V): run.dt if set, else t_c / run.steps_per_contact."""
        return self.run.dt if self.run.dt > 0 else self.contact.contact_time() / self.run.steps_per_contact

    def resolved_sort_every(self) -> int:
        """Steps between spatial sorts (0: never): run.sort_every, with -1 (auto) resolved by
        the scene's N (ordering.AUTO_SORT_MIN_N, ordering.AUTO_SORT_EVERY)."""
        from .ordering import AUTO_SORT_EVERY, AUTO_SORT_MIN_N

        if self.run.sort_every >= 0:
            return self.run.sort_every
        return AUTO_SORT_EVERY if self.scene.n >= AUTO_SORT_MIN_N else 0

    def optimised_kernels(self) -> bool:
        """Whether Taichi's own IR optimisations compile this run's kernels (run.kernels):
        Taichi's TI_ADVANCED_OPTIMIZATION where the environment sets it, else "full", "quick",
        or for "auto" full only above QUICK_BUILD_WORK sphere-steps.  Either build gives the
        same trajectory bit for bit (tests/test_reference_state.py)."""
        env = os.environ.get("TI_ADVANCED_OPTIMIZATION")
        if env is not None and env.strip():
            return env.strip().lower() not in ("0", "false", "off", "no")
        if self.run.kernels != "auto":
            return self.run.kernels == "full"
        return self.run.steps * max(1, self.scene.n) > QUICK_BUILD_WORK

    def resolved_mode(self) -> str:
        if self.run.mode != "auto":
            return self.run.mode
        return "serial" if self.run.arch == "cpu" else "parallel"

    def lazy_schedule(self) -> bool:
        """Whether the engine runs the free flight's lazy schedule (Engine.lazy): run.free_flight
        in f64, the serial mode with one thread, and no sliding (Lees-Edwards) box."""
        r = self.run
        sliding = self.scene.kind == "simple_shear" and self.scene.shear_rate != 0.0
        return (r.free_flight and r.precision == "f64" and self.resolved_mode() == "serial"
                and r.threads == 1 and not sliding)

    def list_skin(self) -> float:
        """The neighbour-list skin (d): run.skin, with 0 (auto) resolved by the schedule:
        FREE_FLIGHT_SKIN for the lazy one where the cell's periodic sides hold 3 cells of
        1 + FREE_FLIGHT_SKIN (the list's grid), else STEP_SKIN."""
        if self.run.skin > 0:
            return self.run.skin
        if self.lazy_schedule() and self._periodic_side() >= 3 * (1.0 + FREE_FLIGHT_SKIN):
            return FREE_FLIGHT_SKIN
        return STEP_SKIN

    def _periodic_side(self) -> float:
        """The cell's shortest periodic side (d): min(lx, lz) of the shear cell, the box's side
        (from scene.n and scene.phi) of the box scenes."""
        s = self.scene
        if s.kind == "shear":
            return min(s.lx, s.lz)
        return self._box_side()

    def _box_side(self) -> float:
        """The box scenes' side (d) for scene.n spheres at volume fraction scene.phi."""
        return (self.scene.n * SPHERE_VOLUME / self.scene.phi) ** (1 / 3)

    # ------------------------------------------------------------------ validation
    def validate(self) -> Params:
        """Check every field and the cross-field constraints; raise ParameterError on the first
        bad value.  Returns self."""
        for sec_name in SECTIONS:
            sec = getattr(self, sec_name)
            for f in dataclasses.fields(sec):
                name = f"{sec_name}.{f.name}"
                value = _coerce(getattr(sec, f.name), f.metadata, name, from_text=False)
                _check_range(value, f.metadata, name)
                setattr(sec, f.name, value)
        self._check_scene_kind()
        self._check_time_step()
        self._check_geometry()
        r = self.run
        if r.profile_every % r.series_every:
            raise ParameterError(f"run.profile_every = {r.profile_every} must be a multiple of "
                                 f"run.series_every = {r.series_every}")
        profile_test = r.steady_slip_drift is not None or r.steady_nu_drift is not None
        if (r.until_steady and profile_test and self.scene.kind == "shear"
                and r.history_window == 0):
            raise ParameterError("run.history_window = 0 keeps no profile history, which the "
                                 "steady criterion's run.steady_slip_drift and "
                                 "run.steady_nu_drift read: set run.history_window >= 1 or "
                                 "both bounds to none")
        for name in ("checkpoint_every", "snapshot_every") + (("movie_every",) if r.live else ()):
            val = getattr(r, name)
            if val and val % r.series_every:
                raise ParameterError(f"run.{name} = {val} must be 0 or a multiple of "
                                     f"run.series_every = {r.series_every}")
        if r.live:
            check_frame_size(r.movie_width, r.movie_height)
        if self.resolved_mode() == "serial" and self.run.arch != "cpu":
            raise ParameterError("run.mode = 'serial' runs on the CPU only: use 'parallel' or "
                                 "'auto' with run.arch = " + repr(self.run.arch))
        return self

    def _check_scene_kind(self) -> None:
        s = self.scene
        used = SCENE_KIND_FIELDS[s.kind]
        for f in dataclasses.fields(s):
            if f.name == "kind" or f.name in used or (
                    getattr(s, f.name) == f.default and f"scene.{f.name}" not in self.given):
                continue
            owners = [k for k, names in SCENE_KIND_FIELDS.items() if f.name in names]
            raise ParameterError(
                f"scene.{f.name} = {getattr(s, f.name)!r} is a parameter of scene.kind = "
                f"{' or '.join(repr(o) for o in owners)}, not of {s.kind!r}; the {s.kind!r} "
                f"scene reads {', '.join(used)}")

    def _check_time_step(self) -> None:
        bound = C.stable_dt_bound(self.contact.kn)
        dt = self.time_step()
        if dt > bound:
            tc = self.contact.contact_time()
            what = "run.dt" if self.run.dt > 0 else "run.steps_per_contact"
            raise ParameterError(
                f"{what} gives dt = {dt:.4g}, above the stability bound {bound:.4g} "
                f"(= t_c/{tc / bound:.2f}); allowed: dt in (0, {bound:.4g}] d/V, i.e. "
                f"run.steps_per_contact >= {tc / bound:.2f}")

    def _check_geometry(self) -> None:
        from . import scenes  # NumPy only

        s, r_list = self.scene, 1.0 + self.list_skin()
        if s.kind == "shear":
            self._check_wall_count()
            for name, length in (("scene.lx", s.lx), ("scene.lz", s.lz)):
                if length < 3 * r_list:
                    raise ParameterError(
                        f"{name} = {length:g} is below 3 neighbour-list radii; allowed: "
                        f">= {3 * r_list:g} d")
            free_h = s.h - 1.0
            cap = scenes.lattice_capacity(s.lx, free_h, s.lz, False)
            how = ""
            if s.placement == "random":
                random_cap = scenes.random_capacity(s.lx, s.h, s.lz)
                if random_cap < cap:
                    cap, how = random_cap, " placed at random (scene.placement = 'lattice' packs " \
                        "more)"
            if s.n > cap:
                raise ParameterError(
                    f"scene.n = {s.n} is more than fit between the walls of this cell{how}: "
                    f"allowed [0, {cap}] for lx = {s.lx:g}, lz = {s.lz:g}, h = {s.h:g}")
        elif s.kind in ("box", "simple_shear"):
            side = self._check_box_side(r_list)
            if s.kind == "simple_shear":
                self._check_shear_rate(side)

    def _check_wall_count(self) -> None:
        """The two bumpy walls' spheres, counted before any is built, within MAX_SPHERES."""
        from .walls import wall_sphere_count  # NumPy only

        s = self.scene
        count = 2 * wall_sphere_count(s.wall, s.psi, s.lx, s.lz)
        if count > MAX_SPHERES:
            what = (f"scene.psi = {s.psi:.4g} rad" if s.wall == "hex" else
                    f"scene.wall = {s.wall!r}")
            raise ParameterError(
                f"{what} with lx = {s.lx:g} and lz = {s.lz:g} makes walls of {count:.3g} spheres, "
                f"more than the {MAX_SPHERES:,} a scene may hold; raise scene.psi (the hexagonal "
                f"wall's spacing is 2 sin(psi) d) or shrink lx and lz")

    def _check_box_side(self, r_list: float) -> float:
        """The box scenes' side (d) for scene.n and scene.phi, checked against the cell grid
        and the placer's capacity."""
        from . import scenes  # NumPy only

        s = self.scene
        if s.n < 1:
            raise ParameterError(f"scene.n = 0 is outside the allowed range [1, ...] for a "
                                 f"{s.kind!r} scene")
        side = self._box_side()
        if side < 3 * r_list:
            raise ParameterError(
                f"scene.n = {s.n} at scene.phi = {s.phi:g} makes a box of side {side:.3g}, "
                f"below 3 neighbour-list radii ({3 * r_list:g}); allowed: scene.n >= "
                f"{math.ceil((3 * r_list) ** 3 * s.phi / SPHERE_VOLUME)}")
        cap = scenes.lattice_capacity(side, side, side, True)
        if s.n > cap:
            raise ParameterError(
                f"scene.phi = {s.phi:g} is above what the placer reaches for n = {s.n} "
                f"(at most {cap} spheres in that box, i.e. phi <= "
                f"{cap * SPHERE_VOLUME / side**3:.3f})")
        return side

    def _check_shear_rate(self, side: float) -> None:
        """The imposed velocity at the box's edge, shear_rate L/2, may move a sphere at most
        IMPOSED_STEP_SHARE of the drift guard's skin/2 in one step."""
        dt, skin = self.time_step(), self.list_skin()
        top = IMPOSED_STEP_SHARE * 0.5 * skin / (0.5 * side * dt)
        if self.scene.shear_rate > top:
            raise ParameterError(
                f"scene.shear_rate = {self.scene.shear_rate:g} moves the box's edge (at "
                f"shear_rate L/2, L = {side:.3g} d) by {self.scene.shear_rate * side / 2 * dt:.3g}"
                f" d a step, more than {IMPOSED_STEP_SHARE:g} x skin/2 = "
                f"{IMPOSED_STEP_SHARE * 0.5 * skin:.3g} d; allowed: (0, {top:.4g}] V/d for this "
                f"box, dt and skin {skin:g} d (raise run.skin, or lower dt)")

    # ------------------------------------------------------------------ dict / TOML
    def to_dict(self) -> dict:
        return {name: dataclasses.asdict(getattr(self, name)) for name in SECTIONS}

    @classmethod
    def from_dict(cls, data: dict) -> Params:
        """Build from nested dicts; unknown sections or keys are errors."""
        p = cls()
        for sec_name, values in data.items():
            if sec_name not in SECTIONS:
                raise ParameterError(
                    f"unknown section [{sec_name}]; allowed: {', '.join(SECTIONS)}")
            if not isinstance(values, dict):
                raise ParameterError(f"[{sec_name}] must be a table of key = value pairs")
            sec = getattr(p, sec_name)
            known = {f.name: f for f in dataclasses.fields(sec)}
            for key, value in values.items():
                if key not in known:
                    raise ParameterError(
                        f"unknown parameter {sec_name}.{key}; allowed: {', '.join(known)}")
                setattr(sec, key, _coerce(value, known[key].metadata, f"{sec_name}.{key}", False))
                p.given.add(f"{sec_name}.{key}")
        return p

    @classmethod
    def from_saved(cls, data: dict) -> Params:
        """:meth:`from_dict` of a saved run's parameters (a summary's or checkpoint's): a
        parameter the saved dict lacks was added after the run was made, and takes the value
        it had in effect then (:data:`LEGACY_DEFAULTS`), not today's default."""
        if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
            raise ParameterError("the saved parameters are not sections of values (a JSON "
                                 "object of objects): the file is not a taichi-shear run's")
        data = {sec: dict(vals) for sec, vals in data.items()}
        kind = data.get("scene", {}).get("kind", "shear")
        if "scene" in data and kind in SCENE_KIND_FIELDS:
            # a run saved before the kinds' parameters were told apart wrote every kind's; the
            # others' had no effect on it
            data["scene"] = {k: v for k, v in data["scene"].items()
                             if k == "kind" or k in SCENE_KIND_FIELDS[kind]}
        for name, value in LEGACY_DEFAULTS.items():
            sec, key = name.split(".")
            if sec == "scene" and key not in SCENE_KIND_FIELDS.get(kind, ()):
                continue  # another kind's parameter (the placement is the shear cell's)
            if sec in data:
                data[sec].setdefault(key, value)
        return cls.from_dict(data)


RESUME_SAFE = frozenset({
    "run.steps", "run.average_steps", "run.threads", "run.team_watch", "run.steps_per_launch",
    "run.sort_every", "run.kernels",
    "run.progress", "run.figures",
    "run.out", "run.checkpoint_every", "run.snapshot_every", "run.live", "run.movie_every",
    "run.movie_view", "run.movie_color", "run.movie_width", "run.movie_height",
})
"""Parameters a resumed run (or a sweep case with a folder) may change: how long it runs, how
often it writes, the live viewer and the thread count.  Every other parameter defines the
trajectory or the measurements' layout and must equal the checkpoint's."""


LEGACY_DEFAULTS = {
    "scene.placement": "lattice", "scene.init": "rest", "run.history_window": 0,
    "run.steady_slip_drift": None, "run.steady_nu_drift": None, "run.sort_every": 0,
    "run.free_flight": False,
}
"""What a saved run made before these parameters existed had in effect: the lattice start and
the start at rest (the defaults until random placement and the linear start replaced them),
no profile history and no profile bounds in the steady criterion, positions off the grid (before
the free flight)."""


def trajectory_diff(old: dict, new: Params) -> list[tuple[str, Any, Any]]:
    """(name, old value, new value) of every parameter outside :data:`RESUME_SAFE` in which
    ``new`` (validated or not) differs from ``old`` (a :meth:`Params.to_dict` of a saved run)."""
    ref = Params.from_saved(old).validate().to_dict()
    now = new.to_dict()
    diff = []
    for sec, values in now.items():
        for key, value in values.items():
            name = f"{sec}.{key}"
            if name not in RESUME_SAFE and ref[sec].get(key) != value:
                diff.append((name, ref[sec].get(key), value))
    return diff


def trajectory_hash(p: Params) -> str:
    """A short hash of the parameters outside :data:`RESUME_SAFE` (a sweep's index records it)."""
    import hashlib
    import json

    d = p.to_dict()
    kept = {f"{s}.{k}": v for s, vals in d.items() for k, v in vals.items()
            if f"{s}.{k}" not in RESUME_SAFE}
    return hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()[:16]


def read_toml(path: str, what: str = "scene file") -> dict:
    """The tables of a TOML file; a missing, binary or malformed file is a ParameterError that
    names it (``what``: "scene file", "sweep file")."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{path}: not a text (TOML) {what}: {exc}") from exc
    except OSError as exc:
        raise ParameterError(f"{what} {path}: {exc.strerror or exc}") from exc


def load_toml(path: str) -> Params:
    """Read a scene file (TOML) into unvalidated Params (call validate())."""
    return Params.from_dict(read_toml(path))


def field_index() -> dict[str, tuple[str, dataclasses.Field]]:
    """Flag name -> (section, field) for every parameter (names are unique across sections)."""
    out = {}
    for sec_name, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            out[f.name] = (sec_name, f)
    return out


def check_frame_size(width: int, height: int, how: str = "") -> None:
    """A movie frame's size: run.movie_width and run.movie_height's ranges, both even (H.264's
    4:2:0 colour halves each side).  ``how``: the words that named them (``--size 1281x720``)."""
    fields = {f.name: f for f in dataclasses.fields(RunParams)}
    for name, value in (("movie_width", width), ("movie_height", height)):
        what = how or f"run.{name} = {value}"
        m = fields[name].metadata
        if not (m["lo"] <= value <= m["hi"]):
            raise ParameterError(f"{what}: the frame's {name[6:]} must be in {_range_text(m)} "
                                 f"pixels")
        if value % 2:
            raise ParameterError(f"{what}: the frame's {name[6:]} must be even (H.264 video)")


def apply_overrides(p: Params, overrides: dict[str, str]) -> Params:
    """Apply CLI text values keyed by field name (``e``) or ``section.name`` (``contact.e``)."""
    index = field_index()
    for key, text in overrides.items():
        name = key.split(".", 1)[-1]
        if name not in index or ("." in key and key.split(".")[0] != index[name][0]):
            raise ParameterError(f"unknown parameter {key}; see --help for the list")
        sec_name, f = index[name]
        value = _coerce(text, f.metadata, f"{sec_name}.{name}", from_text=True)
        setattr(getattr(p, sec_name), name, value)
        p.given.add(f"{sec_name}.{name}")
    return p


def describe() -> str:
    """One line per parameter: name, default, range and meaning (for --help and the README),
    the run table by section."""
    lines = []
    for sec_name, cls in SECTIONS.items():
        fields = {f.name: f for f in dataclasses.fields(cls)}
        groups = RUN_SECTIONS if sec_name == "run" else {None: tuple(fields)}
        for group, names in groups.items():
            if group:
                lines.append(f"# run: {group}")
            for name in names:
                f = fields[name]
                m = f.metadata
                lines.append(f"{sec_name}.{f.name} = {f.default!r}  {_range_text(m)}  "
                             f"{m['doc']}")
    return "\n".join(lines)


def parameter_option(ap, flag: str, name: str, default=None, help_text: str | None = None):
    """Add ``flag`` to an argparse parser for the parameter ``name`` (e.g. "run.arch"): its
    type, allowed range and meaning come from the schema, so a command's option is checked
    exactly as the parameter is.  ``default``: the command's own default (else the field's)."""
    sec_name, fname = name.split(".")
    f = {g.name: g for g in dataclasses.fields(SECTIONS[sec_name])}[fname]
    m = f.metadata

    def parse(text):
        import argparse

        try:
            value = _coerce(text, m, name, from_text=True)
            _check_range(value, m, name)
        except ParameterError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from exc
        return value

    shown = f.default if default is None else default
    whose = (f"the parameter {name}" if shown == f.default else
             f"this command's own; the parameter {name} defaults to {f.default!r}")
    ap.add_argument(flag, type=parse, default=shown, metavar="VALUE" if not m["choices"] else
                    "{" + ",".join(m["choices"]) + "}",
                    help=(help_text or m["doc"]) + f"; {_range_text(m)} (default {shown!r}: "
                    f"{whose})")


def to_toml(p: Params) -> str:
    """The parameters as a scene file (TOML) that :func:`load_toml` reads back to the same
    values (None values are left out: they mean "the default"; the [scene] table holds its
    kind's parameters only)."""
    import json

    lines = []
    kind_fields = SCENE_KIND_FIELDS.get(p.scene.kind, ())
    for sec_name, values in p.to_dict().items():
        lines.append(f"[{sec_name}]")
        for key, value in values.items():
            if value is None or (sec_name == "scene" and key != "kind"
                                 and key not in kind_fields):
                continue  # a default, or another scene kind's parameter (refused when read)
            if isinstance(value, bool):
                text = "true" if value else "false"
            elif isinstance(value, (int, float)):
                text = repr(value)
            else:
                text = json.dumps(value)
            lines.append(f"{key} = {text}")
        lines.append("")
    return "\n".join(lines)
