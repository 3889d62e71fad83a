"""The two short movies of docs/reproduction.md, continued from finished sweep runs:

* ``trapped_psi3.mp4``: the bottom wall at psi = pi/3 seen from above the flow (flowing spheres
  only), spheres trapped in the gaps between the wall spheres highlighted (``status``);
* ``s_shape_psi5.mp4``: the side of the psi = pi/5 cell coloured by the x-velocity, where the
  S-shaped velocity profile shows as wide colour bands at the walls and a narrow sheared core.

Each movie restarts the case's final state and renders a frame every ``--every`` steps while the
run goes on (the live viewer's renderer; nothing needs a display).

    python examples/movies.py            # from results/paper (runs missing cases), into docs/movies
    python examples/movies.py --quick    # from results/paper_quick, a few frames
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper"))
import common as C  # noqa: E402

MOVIES = (  # (file, sweep case, view, colouring)
    ("trapped_psi3.mp4", "psi3_e0.70", "wall_bottom", "status"),
    ("s_shape_psi5.mp4", "psi5_e0.50_long", "side", "vx"),
)


def continue_with_movie(case_dir: str, path: str, view: str, coloring: str, frames: int,
                        every: int, width: int, height: int) -> int:
    """Restart the final state of ``case_dir`` and write ``frames`` frames, one every ``every``
    steps, to the MP4 ``path``; returns the frame count."""
    import tempfile

    from render.movie import MovieWriter
    from render.views import Renderer
    from taichi_shear.io import read_state
    from taichi_shear.params import Params
    from taichi_shear.simulation import Simulation

    state, meta = read_state(os.path.join(case_dir, "final_state.npz"))
    p = Params.from_saved(meta["params"])
    p.run.progress, p.run.out = False, tempfile.mkdtemp(prefix="movie-")
    sim = Simulation(p)
    sim.restore(state["x"], state["v"], state["acc"], int(state["step"]))
    renderer = Renderer(sim.scene, width, height)
    writer = MovieWriter(path)
    try:
        for _ in range(frames):
            snap = sim.snapshot()
            writer.append(renderer.frame(snap.x, snap.v, view,
                                         coloring))
            sim.run(every)
    finally:
        writer.close()
    return writer.frames


def main(argv=None) -> int:
    ap = C.figure_parser(__doc__)
    ap.add_argument("--frames", type=int, default=None, help="frames per movie (default 120)")
    ap.add_argument("--every", type=int, default=2000, help="steps between frames (2000)")
    ap.add_argument("--size", default="480x270", help="WIDTHxHEIGHT (480x270)")
    args = ap.parse_args(argv)
    frames = args.frames or (4 if args.quick else 120)
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        ap.error(f"--size {args.size!r} must be WIDTHxHEIGHT")
    if frames < 1 or args.every < 1 or width < 16 or height < 16:
        ap.error("--frames and --every must be at least 1, --size at least 16x16")
    if args.out is None and not args.quick:
        args.out = os.path.join("docs", "movies")
    results, out = C.folders(args)
    C.cases_for([case for _, case, _, _ in MOVIES], args)
    for name, case, view, coloring in MOVIES:
        if not os.path.exists(os.path.join(results, case, "final_state.npz")):
            ap.error(f"{results}/{case} has no final_state.npz (the committed results/paper "
                     f"leaves state files out): run the sweep into another folder, e.g. "
                     f"taichi-shear sweep {C.SWEEP_FILE[args.quick]} --results runs/paper --only "
                     f"{case}, and pass --results runs/paper")
        path = os.path.join(out, name)
        n = continue_with_movie(os.path.join(results, case), path, view, coloring, frames,
                                args.every, width, height)
        print(f"{path}: {n} frames ({view}, {coloring}), {os.path.getsize(path) / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
