"""``taichi-shear export STATE --lammps FILE``: a saved state as a LAMMPS data file.

The file is for ``atom_style sphere`` (``units lj``, ``boundary p f p``): the flowing spheres are
atom type 1, the bottom wall's type 2 and the top wall's type 3, each with diameter 1 and
density 1 (set the wall groups' density as the deck needs, e.g. very large for infinite mass);
positions and velocities are written to 17 significant digits, so LAMMPS starts from exactly
the saved state.  The box is [0, Lx) x [y_lo, y_lo + Ly] x [0, Lz).  Format: the LAMMPS manual,
``read_data`` (sections Atoms # sphere: id type diameter density x y z; Velocities: id vx vy vz
wx wy wz).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from . import io
from .units import DENSITY, DIAMETER

FLOW_TYPE, BOTTOM_TYPE, TOP_TYPE = 1, 2, 3


def atom_types(n_flow: int, wall_id: np.ndarray) -> np.ndarray:
    """LAMMPS atom type of every sphere: 1 flowing, 2 bottom wall, 3 top wall."""
    return np.concatenate([np.full(n_flow, FLOW_TYPE),
                           np.where(np.asarray(wall_id) == 0, BOTTOM_TYPE, TOP_TYPE)])


STATE_KEYS = ("x", "v", "n_flow", "wall_id", "box", "y_lo", "step")
"""What a state file must hold to be exported."""


def check_exportable(path: str, state: dict, meta: dict | None = None) -> None:
    """Refuse a state LAMMPS would reject or misread: entries missing or not numbers, x and v
    not (N, 3) of one N, NaN or infinite values, a box side <= 0, n_flow outside [0, N], a
    wall_id not one 0 (bottom) or 1 (top) per wall sphere, a sphere outside the box in y (its
    fixed boundary, unless ``meta``'s scene is periodic in y), a step that is not a whole
    number >= 0."""
    def bad(text):
        return io.StateFileError(f"{path}: {text}: not a state LAMMPS can read")

    for key in STATE_KEYS:
        if key not in state:
            raise bad(f"no {key!r} in it")
        if np.asarray(state[key]).dtype.kind not in "biuf":
            raise bad(f"{key} holds {np.asarray(state[key]).dtype} values, not numbers")
        if not np.all(np.isfinite(state[key])):
            raise bad(f"{key} holds NaN or infinite values")
    x, v = np.asarray(state["x"]), np.asarray(state["v"])
    if x.ndim != 2 or x.shape[1] != 3:
        raise bad(f"x has shape {x.shape}, not (N, 3)")
    if v.shape != x.shape:
        raise bad(f"v has shape {v.shape}, x {x.shape}: one velocity per sphere is needed")
    for key in ("n_flow", "step", "y_lo"):
        if np.ndim(state[key]) != 0:
            raise bad(f"{key} is not one number")
    n, n_flow, step = len(x), float(state["n_flow"]), float(state["step"])
    if n_flow != int(n_flow) or not 0 <= n_flow <= n:
        raise bad(f"n_flow = {state['n_flow']} is outside [0, {n}] (the spheres it holds)")
    if step != int(step) or step < 0:
        raise bad(f"step = {state['step']} is not a whole number >= 0")
    wall_id = np.asarray(state["wall_id"])
    if wall_id.shape != (n - int(n_flow),) or not np.all(np.isin(wall_id, (0, 1))):
        raise bad(f"wall_id must hold one 0 or 1 for each of the {n - int(n_flow)} wall "
                  f"spheres (it has shape {wall_id.shape})")
    box = np.asarray(state["box"], float)
    if box.shape != (3,) or np.any(box <= 0):
        raise bad(f"box = {box.tolist()} must be three sides > 0")
    y_lo = float(state["y_lo"])
    scene = (meta or {}).get("scene")
    if isinstance(scene, dict) and scene.get("periodic_y"):
        return
    outside = np.flatnonzero((x[:, 1] < y_lo) | (x[:, 1] > y_lo + box[1]))
    if len(outside):
        raise bad(f"sphere {outside[0]} lies at y = {x[outside[0], 1]:.6g}, outside the box's "
                  f"[{y_lo:g}, {y_lo + box[1]:g}] (LAMMPS's y boundary is fixed)")


def write_lammps_data(path: str, state: dict, meta: dict) -> None:
    """Write the LAMMPS data file of a state (io.read_state's arrays and meta), atomically."""
    x, v = np.asarray(state["x"], float), np.asarray(state["v"], float)
    n_flow = int(state["n_flow"])
    types = atom_types(n_flow, state["wall_id"])
    lx, ly, lz = (float(b) for b in state["box"])
    y_lo = float(state["y_lo"])
    step = int(state["step"])
    with io.atomic_open(path) as fh:
        fh.write(f"LAMMPS data file from taichi-shear {meta.get('version', '?')}: step {step}, "
                 f"{n_flow} flowing spheres (type 1), walls types 2 (bottom) and 3 (top)\n\n")
        fh.write(f"{len(x)} atoms\n3 atom types\n\n")
        fh.write(f"0 {lx!r} xlo xhi\n{y_lo!r} {y_lo + ly!r} ylo yhi\n0 {lz!r} zlo zhi\n\n")
        fh.write("Atoms # sphere\n\n")
        for k, (p, t) in enumerate(zip(x.tolist(), types.tolist()), start=1):
            fh.write(f"{k} {t} {DIAMETER!r} {DENSITY!r} {p[0]!r} {p[1]!r} {p[2]!r}\n")
        fh.write("\nVelocities\n\n")
        for k, q in enumerate(v.tolist(), start=1):
            fh.write(f"{k} {q[0]!r} {q[1]!r} {q[2]!r} 0 0 0\n")


def read_lammps_data(path: str) -> dict:
    """The atoms of a data file written by :func:`write_lammps_data` (ids, types, x, v, box)."""
    lines = open(path).read().splitlines()
    box = {}
    for line in lines:
        parts = line.split()
        if len(parts) == 4 and parts[2].endswith("lo") and parts[3].endswith("hi"):
            box[parts[2][0]] = (float(parts[0]), float(parts[1]))
    a, b = lines.index("Atoms # sphere"), lines.index("Velocities")
    atoms = np.array([ln.split() for ln in lines[a + 2:b - 1]], dtype=float)
    vel = np.array([ln.split() for ln in lines[b + 2:] if ln.strip()], dtype=float)
    return {"id": atoms[:, 0].astype(int), "type": atoms[:, 1].astype(int), "x": atoms[:, 4:7],
            "v": vel[:, 1:4], "box": box}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="taichi-shear export", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("state", help="a state file: final_state.npz, checkpoint.npz, last_good.npz")
    ap.add_argument("--lammps", required=True, metavar="FILE", help="the data file to write")
    args = ap.parse_args(argv)
    try:
        state, meta = io.read_state(args.state)
        check_exportable(args.state, state, meta)
        if os.path.isdir(args.lammps):
            raise io.OutputFolderError(f"--lammps {args.lammps!r} is a folder: name the data "
                                       f"file to write")
        io.check_writable_folder(os.path.dirname(os.path.abspath(args.lammps)), "--lammps")
    except (io.StateFileError, io.OutputFolderError) as exc:
        print(f"taichi-shear export: error: {exc}", file=sys.stderr)
        return 2
    try:
        write_lammps_data(args.lammps, state, meta)
    except OSError as exc:  # the disk filled, the folder went away, ...
        print(f"taichi-shear export: I/O error: {exc}; {args.lammps} was not written",
              file=sys.stderr)
        return 4
    print(f"{len(state['x'])} spheres at step {int(state['step'])} written to {args.lammps}")
    return 0
