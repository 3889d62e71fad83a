"""The paper's cell over 20,000 steps against a committed reference state, bit for bit, on any
x86-64 machine.

tests/data/paper_cell_20000.npz holds the initial state (``x0``, ``v0``: the seeded scene of
:func:`reference_params`) and the state 20,000 steps later (``x``, ``v``, ``acc``): N = 3132,
psi = pi/5, e = 0.7, the seeded linear start with noise 0.1 on the jittered lattice, one
thread, serial mode, f64, positions off the grid (``run.free_flight = false``; the free flight
is checked against the step-by-step schedule in tests/test_free_flight.py).

The engine is started from the stored initial state, so the comparison is of the engine alone:
its kernels use IEEE-754 additions, multiplications, divisions and square roots only, with no
FP contraction (tests/test_codegen.py) and no call to a mathematical library, so their result
does not depend on the x86-64 CPU that runs them.  The scene's set-up (NumPy and the C library)
is compared with the stored initial state in a test of its own.  Any change to the contact
law, the integrator, the neighbour list or the order of the force sums shows up here as a
difference in the last bits; a stiffness one ulp away is shown to be caught.  (Regenerate only
on purpose: ``python -c "from tests.test_reference_state import write; write()"`` from the
repository.)
"""

import os
import subprocess
import sys

import numpy as np

DATA = os.path.join(os.path.dirname(__file__), "data", "paper_cell_20000.npz")
STEPS = 20000
KN = 2e5


def reference_params(kn: float = KN):
    from taichi_shear.params import Params

    return Params.from_dict({"scene": {"kind": "shear", "n": 3132, "psi": "pi/5", "init": "linear",
                                       "init_fluct": 0.1, "seed": 12345, "placement": "lattice"},
                             "contact": {"kn": kn, "e": 0.7},
                             "run": {"progress": False, "steps_per_launch": 1000,
                                     "free_flight": False}}).validate()


def paper_cell_state(steps: int = STEPS, x0=None, v0=None, kn: float = KN) -> dict:
    """The state after ``steps`` steps, from (x0, v0) where given, else from the seeded scene
    (returned as x0, v0)."""
    from taichi_shear.simulation import Simulation

    sim = Simulation(reference_params(kn))
    start_x, start_v = sim.scene.x.copy(), sim.scene.v.copy()
    if x0 is not None:
        sim.set_state(x0, v0)
        start_x, start_v = np.asarray(x0), np.asarray(v0)
    sim.run(steps)
    return {"x0": start_x, "v0": start_v, "x": sim.engine.positions(),
            "v": sim.engine.velocities(), "acc": sim.engine.accelerations(), "step": sim.step}


def write() -> None:
    np.savez_compressed(DATA, **paper_cell_state())


def _reference() -> dict:
    with np.load(DATA) as ref:
        return {k: ref[k] for k in ref.files}


def _differs(now: dict, ref: dict) -> list[str]:
    return [f"{k} differs by up to {np.abs(now[k] - ref[k]).max():.3g}"
            for k in ("x", "v", "acc") if not np.array_equal(now[k], ref[k])]


def test_the_engine_from_the_stored_start_matches_the_committed_state_bit_for_bit():
    ref = _reference()
    now = paper_cell_state(x0=ref["x0"], v0=ref["v0"])
    assert int(ref["step"]) == now["step"] == STEPS
    assert not _differs(now, ref), _differs(now, ref)


def test_a_stiffness_one_ulp_away_is_caught():
    """The comparison can fail: k_n one ulp above 2e5 ends elsewhere after the same steps."""
    ref = _reference()
    now = paper_cell_state(x0=ref["x0"], v0=ref["v0"], kn=float(np.nextafter(KN, np.inf)))
    assert _differs(now, ref)


def test_the_set_up_builds_the_stored_start():
    """The seeded scene (NumPy's generator, the lattice, the jitter's cube roots through the C
    library's pow, the linear profile) is the stored initial state bit for bit: the set-up
    takes no CPU-dispatched path (scenes.cube_root_draws)."""
    from taichi_shear.simulation import build_scene

    ref = _reference()
    scene = build_scene(reference_params())
    assert np.array_equal(scene.x, ref["x0"]), np.abs(scene.x - ref["x0"]).max()
    assert np.array_equal(scene.v, ref["v0"]), np.abs(scene.v - ref["v0"]).max()


def test_the_build_users_run_matches_it_too(tmp_path):
    """The suite compiles with Taichi's IR optimisations off (tests/conftest.py), long runs
    with them on (run.kernels): the same 20,000 steps in a process with them on give the same
    state."""
    repo = os.path.abspath(os.path.join(os.path.dirname(DATA), "..", ".."))
    code = ("import sys, numpy as np; sys.path.insert(0, sys.argv[1]); "
            "from tests.test_reference_state import paper_cell_state, _reference; "
            "ref = _reference(); "
            "np.savez(sys.argv[2], **paper_cell_state(x0=ref['x0'], v0=ref['v0'])); "
            "from taichi.lang import impl; print('optimised', impl.current_cfg().advanced_optimization)")
    path = tmp_path / "state.npz"
    r = subprocess.run([sys.executable, "-c", code, repo, str(path)], capture_output=True,
                       text=True, timeout=600, env={**os.environ, "TI_ADVANCED_OPTIMIZATION": "1"})
    assert r.returncode == 0, r.stderr
    assert "optimised True" in r.stdout
    with np.load(path) as now:
        now = {k: now[k] for k in now.files}
    assert int(now["step"]) == STEPS
    assert not _differs(now, _reference())
