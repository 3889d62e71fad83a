"""The paper's cell over 20,000 steps against a committed reference state, bit for bit.

tests/data/paper_cell_20000.npz was written by session 3's engine (commit 674329a, before the
architecture and reliability work) with :func:`paper_cell_state` below: N = 3132, psi = pi/5,
e = 0.7, the seeded linear start with noise 0.1 on the jittered lattice (the default placement
then; the random placement came later and is tested in tests/test_geometry.py), one thread,
serial mode, f64, positions off the grid (``run.free_flight = false``: the free flight of
session 12 puts them on a grid, and is checked against the step-by-step schedule in
tests/test_free_flight.py).  Any change to
the placement, the contact law, the integrator, the neighbour list or the order of the force
sums shows up here as a difference in the last bits.  (Regenerate only on purpose:
``python -c "from tests.test_reference_state import write; write()"`` from the repository.)
"""

import os
import subprocess
import sys

import numpy as np

DATA = os.path.join(os.path.dirname(__file__), "data", "paper_cell_20000.npz")


def paper_cell_state(steps: int = 20000) -> dict:
    from taichi_shear.params import Params
    from taichi_shear.simulation import Simulation

    p = Params.from_dict({"scene": {"kind": "shear", "n": 3132, "psi": "pi/5", "init": "linear",
                                    "init_fluct": 0.1, "seed": 12345, "placement": "lattice"},
                          "contact": {"kn": 2e5, "e": 0.7},
                          "run": {"progress": False, "steps_per_launch": 1000,
                                  "free_flight": False}}).validate()
    sim = Simulation(p)
    sim.run(steps)
    return {"x": sim.engine.positions(), "v": sim.engine.velocities(),
            "acc": sim.engine.accelerations(), "step": sim.step}


def write() -> None:
    np.savez_compressed(DATA, **paper_cell_state())


def test_the_paper_cell_matches_the_committed_state_bit_for_bit():
    now = paper_cell_state()
    with np.load(DATA) as ref:
        assert int(ref["step"]) == now["step"] == 20000
        for key in ("x", "v", "acc"):
            diff = np.abs(now[key] - ref[key]).max()
            assert np.array_equal(now[key], ref[key]), f"{key} differs by up to {diff:.3g}"


def test_the_build_users_run_matches_it_too(tmp_path):
    """The suite compiles with Taichi's IR optimisations off (tests/conftest.py), users with
    them on: the same 20,000 steps in a process with them on give the same state."""
    repo = os.path.abspath(os.path.join(os.path.dirname(DATA), "..", ".."))
    code = ("import sys, numpy as np; sys.path.insert(0, sys.argv[1]); "
            "from tests.test_reference_state import paper_cell_state; "
            "np.savez(sys.argv[2], **paper_cell_state()); "
            "from taichi.lang import impl; print('optimised', impl.current_cfg().advanced_optimization)")
    path = tmp_path / "state.npz"
    r = subprocess.run([sys.executable, "-c", code, repo, str(path)], capture_output=True,
                       text=True, timeout=600, env={**os.environ, "TI_ADVANCED_OPTIMIZATION": "1"})
    assert r.returncode == 0, r.stderr
    assert "optimised True" in r.stdout
    with np.load(path) as now, np.load(DATA) as ref:
        assert int(now["step"]) == int(ref["step"]) == 20000
        for key in ("x", "v", "acc"):
            assert np.array_equal(now[key], ref[key]), key
