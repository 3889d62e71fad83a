"""Command line: ``taichi-shear run|bench|params``.

``taichi-shear run [SCENE.toml] [--name value ...]`` runs a scene file (optional) with overrides,
one flag per parameter (``taichi-shear params`` lists them), and writes into ``--out``:
summary.json, final_state.npz, final_state.xyz, profile.csv, profile.npz and profile.png.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from .io import FolderLost, OutputFolderError, StateFileError
from .params import (
    RESUME_SAFE,
    ParameterError,
    Params,
    apply_overrides,
    describe,
    field_index,
    load_toml,
    trajectory_diff,
)


def _param_parser(prog: str, description: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog, description=description,
                                 epilog="Parameters (flag = --name):\n" + describe(),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene_file", nargs="?", help="TOML scene file ([scene], [contact], [run])")
    ap.add_argument("--resume", metavar="DIR", default=None,
                    help="continue the run whose checkpoint.npz is in DIR (flags may change "
                         "only its length, output intervals, live viewer and threads)")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace an earlier run's files in the output folder (only "
                         "taichi-shear's own files are removed)")
    for name, (sec, _field) in field_index().items():
        ap.add_argument(f"--{name}", f"--{sec}.{name}", dest=f"p_{name}", default=None,
                        metavar="VALUE", help=argparse.SUPPRESS)
    return ap


def params_from_args(args: argparse.Namespace) -> Params:
    """Validated parameters of a run: the scene file (or the checkpoint's, with --resume) with
    the flags applied.  A resumed run may change only what RESUME_SAFE lists."""
    overrides = {k[2:]: v for k, v in vars(args).items() if k.startswith("p_") and v is not None}
    if not getattr(args, "resume", None):
        p = load_toml(args.scene_file) if args.scene_file else Params()
        return apply_overrides(p, overrides).validate()
    from .io import read_state
    from .runner import CHECKPOINT

    if args.scene_file:
        raise ParameterError(f"a scene file ({args.scene_file}) cannot be given with --resume: "
                             f"a resumed run keeps its checkpoint's parameters")
    _, meta = read_state(os.path.join(args.resume, CHECKPOINT), meta_only=True)
    if not isinstance(meta.get("params"), dict):
        raise ParameterError(f"{os.path.join(args.resume, CHECKPOINT)}: no parameters in its "
                             f"meta entry: not a taichi-shear checkpoint")
    p = Params.from_saved(meta["params"])
    p.run.out = args.resume
    p = apply_overrides(p, overrides)
    diff = trajectory_diff(meta["params"], p)  # before validate: the change is the error
    if diff:
        name, old, new = diff[0]
        raise ParameterError(
            f"--resume continues a run, it does not change its physics: {name} = {new!r} "
            f"differs from the checkpoint's {old!r}; a resumed run may change only "
            f"{', '.join(sorted(RESUME_SAFE))}")
    return p.validate()


def _profile_bounds_text(r, m: dict) -> str:
    """The profile bounds of the steady criterion and the last window's drifts, as words."""
    d = m.get("profile_drifts")
    if not d or (r.steady_slip_drift is None and r.steady_nu_drift is None):
        return ""
    slip = max(abs(d["slip_bottom"]), abs(d["slip_top"]))
    return (f", slip drift <= {r.steady_slip_drift} V (last window: {slip:.3f}) and core "
            f"volume fraction drift <= {r.steady_nu_drift} (last window: {abs(d['nu_core']):.3f})")


def cmd_run(argv: list[str]) -> int:
    ap = _param_parser("taichi-shear run", "Run a DEM simulation and write its outputs.")
    args = ap.parse_args(argv)
    try:
        p = params_from_args(args)
    except (ParameterError, StateFileError, OSError) as exc:
        print(f"taichi-shear: error: {exc}", file=sys.stderr)
        return 2
    from .runner import CHECKPOINT, run_job
    from .simulation import RunInterrupted, SimulationError

    if p.run.live:
        print(f"watch it: taichi-shear view {p.run.out}  (then open the address it prints)",
              flush=True)
    try:
        summary = run_job(p, resume=args.resume, overwrite=args.overwrite)
    except (ParameterError, StateFileError, OutputFolderError) as exc:
        print(f"taichi-shear: error: {exc}", file=sys.stderr)
        return 2
    except FolderLost as exc:
        print(f"taichi-shear: I/O error: {exc}; the run stopped", file=sys.stderr)
        return 4
    except OSError as exc:  # a write failed during the run (disk full, folder removed, ...)
        print(f"taichi-shear: I/O error: {exc}; the run stopped; its last checkpoint (if any) "
              f"is {os.path.join(p.run.out, CHECKPOINT)}", file=sys.stderr)
        return 4
    except KeyboardInterrupt:  # Ctrl-C before the run's own handler was set (during set-up)
        print("taichi-shear: interrupted during set-up; nothing was run", file=sys.stderr)
        return 130
    except SimulationError as exc:
        print(f"taichi-shear: {exc}", file=sys.stderr)
        return 3
    except RunInterrupted as exc:
        path = os.path.join(p.run.out, CHECKPOINT)
        print(f"taichi-shear: stopped by {exc.signal_name} at step {exc.step}; checkpoint "
              f"written to {path}; continue with: taichi-shear run --resume {p.run.out}",
              file=sys.stderr)
        return 130 if exc.signal_name == "SIGINT" else 143
    m = summary.get("measurements", {})
    if p.run.until_steady and m.get("steady_step") is None:
        print(f"taichi-shear: warning: not steady within run.steps = {p.run.steps} by the "
              f"{p.run.steady_tol:.0%} criterion and {p.run.steady_drift:.0%} drift bound"
              f"{_profile_bounds_text(p.run, m)} over "
              f"{p.run.steady_window:g} d/V: the last {p.run.average_steps} steps were averaged "
              f"anyway (steady_step is null in summary.json; raise run.steps and --resume)",
              file=sys.stderr)
    t = summary["timings"]
    rate = (f"{t['steps_per_s']:,.0f} steps/s" if t["steps_per_s"] is not None else
            "the checkpoint was at run.steps already")
    print(f"done: {t['steps']} steps in {t['run_s']:.2f} s ({rate}); "
          f"compile {t['jit_s']:.2f} s ({t['kernels_compiled']} kernels compiled, "
          f"{t['kernels_from_cache']} from the cache); outputs in {p.run.out}")
    return 0


def cmd_params(argv: list[str]) -> int:
    print(describe())
    return 0


def cmd_bench(argv: list[str]) -> int:
    from .bench import main as bench_main

    return bench_main(argv)


MAX_FPS = 240
"""The most frames per second ``taichi-shear movie`` writes."""


def cmd_movie(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="taichi-shear movie",
                                 description="Render a run's saved snapshots into an MP4.")
    ap.add_argument("run_dir")
    from .params import parameter_option

    parameter_option(ap, "--view", "run.movie_view", help_text="view of the frames")
    parameter_option(ap, "--color", "run.movie_color", help_text="colouring of the frames")
    ap.add_argument("--size", default="1280x720", help="WIDTHxHEIGHT in pixels")
    ap.add_argument("--fps", type=int, default=20)
    ap.add_argument("--out", default=None,
                    help="MP4 path (default RUN_DIR/snapshots_VIEW.mp4: never the live "
                         "viewer's movie_VIEW.mp4)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing MP4")
    parameter_option(ap, "--arch", "run.arch")
    parameter_option(ap, "--precision", "run.precision", help_text="precision of the renderer")
    parameter_option(ap, "--threads", "run.threads", default=2,
                     help_text="CPU threads of the renderer")
    args = ap.parse_args(argv)
    from .params import check_frame_size

    try:
        width, height = (int(t) for t in args.size.lower().split("x"))
        check_frame_size(width, height, f"--size {args.size}")
        if not 1 <= args.fps <= MAX_FPS:
            raise ParameterError(f"--fps {args.fps} is outside the allowed range [1, {MAX_FPS}]")
    except ValueError as exc:
        why = exc if isinstance(exc, ParameterError) else f"--size {args.size!r} must be " \
            f"WIDTHxHEIGHT"
        print(f"taichi-shear movie: error: {why}", file=sys.stderr)
        return 2
    from render.movie import movie_from_snapshots

    from . import backend
    from .folder import RunFolder

    out = args.out or os.path.join(args.run_dir, f"snapshots_{args.view}.mp4")
    if os.path.exists(out) and not args.overwrite:
        print(f"taichi-shear movie: error: {out} exists: --overwrite to replace it, or --out "
              f"elsewhere", file=sys.stderr)
        return 2
    try:
        if not RunFolder(args.run_dir).snapshots():
            raise FileNotFoundError(f"no snapshots in {args.run_dir}/snapshots (run with "
                                    f"--snapshot_every N to save them)")
    except FileNotFoundError as exc:
        print(f"taichi-shear movie: error: {exc}", file=sys.stderr)
        return 2
    backend.init(args.arch, args.precision, args.threads)
    try:
        n = movie_from_snapshots(args.run_dir, out, args.view, args.color, width, height,
                                 args.fps)
    except (FileNotFoundError, StateFileError, OutputFolderError) as exc:
        print(f"taichi-shear movie: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the disk filled, the folder went away, ...
        print(f"taichi-shear movie: I/O error: {exc}; no movie was written to {out}",
              file=sys.stderr)
        return 4
    print(f"{n} frames written to {out}")
    return 0


def cmd_plot(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="taichi-shear plot",
                                 description="Plot a run's profiles, with EKT curves if asked.")
    ap.add_argument("run_dir")
    ap.add_argument("--ekt", default=None, choices=("richman", "corrected", "neutral"),
                    help="overlay the EKT solution with these wall conditions, for the run's "
                         "e, psi, H and measured mean volume fraction")
    ap.add_argument("--out", default=None, help="PNG path (default RUN_DIR/profiles_ekt.png)")
    args = ap.parse_args(argv)
    import numpy as np

    from render.plots import plot_profiles

    from .folder import RunFolder

    try:
        table = RunFolder(args.run_dir).table("profile") if os.path.isdir(args.run_dir) else None
        if table is None:
            raise StateFileError(f"no profile.npz in {args.run_dir}")
        prof, meta = table
        h, e, psi = meta["scene"]["H"], meta["params"]["contact"]["e"], meta["scene"]["psi"]
        if not {"y", "nu", "u", "T"} <= set(prof):
            raise StateFileError(f"{args.run_dir}/profile.npz lacks the columns y, nu, u, T")
        for k, col in prof.items():  # an error bar may be NaN (too few blocks), and the T
            # of an empty slice; no other value
            ok = np.isfinite(col) | (k.endswith("_err") & np.isnan(col))
            if k == "T":
                ok |= np.isnan(col) & (prof["nu"] == 0)
            if not np.all(ok):
                raise StateFileError(f"{args.run_dir}/profile.npz: its column {k} holds NaN "
                                     f"or infinite values")
    except StateFileError as exc:
        print(f"taichi-shear plot: error: {exc}", file=sys.stderr)
        return 2
    except (KeyError, TypeError) as exc:
        print(f"taichi-shear plot: error: {args.run_dir}/profile.npz: its header lacks the "
              f"run's scene or parameters ({exc})", file=sys.stderr)
        return 2
    ekt_result = None
    if args.ekt:
        from ekt import solve

        try:
            ekt_result = solve(e, psi, float(np.mean(prof["nu"])), h, bc=args.ekt)
        except ValueError as exc:  # e = 1, a volume fraction outside EKT's range, ...
            print(f"taichi-shear plot: error: --ekt: no EKT solution for this run: {exc}",
                  file=sys.stderr)
            return 2
        if not ekt_result.success:
            print(f"taichi-shear plot: EKT did not converge: {ekt_result.message}",
                  file=sys.stderr)
    out = args.out or os.path.join(args.run_dir, "profiles_ekt.png")
    try:
        plot_profiles(out, prof, h, ekt=ekt_result)
    except OSError as exc:
        print(f"taichi-shear plot: I/O error: {exc}; {out} was not written", file=sys.stderr)
        return 4
    print(f"written {out}")
    return 0


def cmd_sweep(argv: list[str]) -> int:
    from .sweep import main as sweep_main

    return sweep_main(argv)


def cmd_ekt(argv: list[str]) -> int:
    from ekt.cli import main as ekt_main

    return ekt_main(argv)


def cmd_export(argv: list[str]) -> int:
    from .export import main as export_main

    return export_main(argv)


def cmd_view(argv: list[str]) -> int:
    from .viewer import main as view_main

    return view_main(argv)


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's own flush at exit does not raise
    again on the closed pipe (the recipe of Python's signal module documentation)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


COMMANDS = {"run": cmd_run, "bench": cmd_bench, "params": cmd_params, "ekt": cmd_ekt,
            "movie": cmd_movie, "plot": cmd_plot, "sweep": cmd_sweep, "view": cmd_view,
            "export": cmd_export}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        if argv and argv[0] not in ("-h", "--help"):
            print(f"taichi-shear: error: unknown command {argv[0]!r}; the commands are "
                  f"{', '.join(COMMANDS)}", file=sys.stderr)
        print("usage: taichi-shear {run,bench,params,ekt,movie,plot,sweep,view,export} ...\n"
              "  run     run a simulation (taichi-shear run --help)\n"
              "  bench   time the paper's cell against LAMMPS (taichi-shear bench --help)\n"
              "  params  list every parameter with its default, range and unit\n"
              "  ekt     solve the EKT plane-shear problem (taichi-shear ekt --help)\n"
              "  movie   render saved snapshots into an MP4 (taichi-shear movie --help)\n"
              "  plot    a run's profiles with EKT curves (taichi-shear plot --help)\n"
              "  sweep   many runs on Dask, resumable (taichi-shear sweep --help)\n"
              "  view    watch a run or a sweep in a local web page (taichi-shear view --help)\n"
              "  export  a saved state as a LAMMPS data file (taichi-shear export --help)",
              file=sys.stderr if argv and argv[0] not in ("-h", "--help") else sys.stdout)
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    t0 = time.perf_counter()
    try:
        rc = COMMANDS[argv[0]](argv[1:])
    except KeyboardInterrupt:  # Ctrl-C while importing or setting up, before any run began
        print(f"taichi-shear {argv[0]}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout left (taichi-shear params | head)
        _quiet_stdout()
        return 0
    if os.environ.get("TAICHI_SHEAR_TIMING"):
        print(f"[{argv[0]} took {time.perf_counter() - t0:.1f} s]", file=sys.stderr)
    return rc


if __name__ == "__main__":
    sys.exit(main())
