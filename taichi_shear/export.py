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
        for key in ("x", "v", "n_flow", "wall_id", "box", "y_lo", "step"):
            if key not in state:
                raise io.StateFileError(f"{args.state}: no {key!r} in it")
        io.check_writable_folder(os.path.dirname(os.path.abspath(args.lammps)), "--lammps")
        write_lammps_data(args.lammps, state, meta)
    except (io.StateFileError, io.OutputFolderError) as exc:
        print(f"taichi-shear export: error: {exc}", file=sys.stderr)
        return 2
    print(f"{len(state['x'])} spheres at step {int(state['step'])} written to {args.lammps}")
    return 0
