"""The benchmark cell (taichi-shear bench and its GPU check): the paper's cell, widened in x and
z at its density for larger N, started as the LAMMPS peer starts."""

import re

PAPER_N, PAPER_LX, PAPER_LZ = 3132, 20.0, 10.0

REPEAT_LINE = re.compile(r"repeat 1: taichi ([\d,]+) steps/s")
MEMORY_LINE = re.compile(r"memory ([\d,]+) bytes a sphere")
"""Lines of ``taichi-shear bench``'s output that its parent processes (--busy, --scaling) read."""


def cell_size(n: int) -> tuple[float, float]:
    """(lx, lz) of a cell holding n flowing spheres at the paper's density (same gap H = 18,
    the paper's aspect ratio): the paper's cell widened by sqrt(n / 3132) in x and z."""
    k = (n / PAPER_N) ** 0.5
    return PAPER_LX * k, PAPER_LZ * k


def make_params(arch: str, threads: int, mode: str, precision: str, skin: float,
                n: int = PAPER_N, sort_every: int = -1, free_flight: bool = True):
    """Validated Params of the benchmark cell with n flowing spheres (e = 0.7, kn = 2e5);
    ``sort_every``: run.sort_every (-1: the default, automatic); ``free_flight``:
    run.free_flight (the default, on)."""
    from .params import Params

    lx, lz = cell_size(n)
    p = Params.from_dict({
        # the lattice start: the same cell as every earlier benchmark, and set up in seconds
        # at N = 10^6, where the random placement's push-off would take minutes
        "scene": {"kind": "shear", "n": n, "lx": lx, "lz": lz, "psi": "pi/5", "init": "linear",
                  "init_fluct": 0.1, "seed": 12345, "placement": "lattice"},
        "contact": {"kn": 2e5, "e": 0.7},
        "run": {"arch": arch, "threads": threads, "mode": mode, "precision": precision,
                "skin": skin, "progress": False, "kernels": "full", "steps_per_launch": 1000,
                "sort_every": sort_every, "free_flight": free_flight},
    })
    return p.validate()
