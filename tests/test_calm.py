"""The drift's ``calm`` flag (Integrator.drift_one): a sphere marked calm has no force and no
acceleration, so its drift may skip reading them.  Checked on every schedule that keeps the
flags (all but the free flight's lazy one, which reads the vectors: Integrator.is_calm):
after collisions, flat-wall contacts and wraps, every calm sphere's force buffer, spill
buffers and acceleration are exactly zero, and most spheres are calm (the flag is used).
That the shortcut changes no trajectory is tests/test_list_age.py's quiet-path test."""

import numpy as np
import pytest
from conftest import make_sim

from taichi_shear import backend, reuse
from taichi_shear import forces as F

SMALL = {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "seed": 1, "init": "linear",
         "init_fluct": 0.1}
SCHEDULES = {  # run section: the schedule it gives the engine
    "step by step (one thread)": {"free_flight": False},
    "team of two": {"threads": 2, "team_watch": False},
    "parallel mode": {"mode": "parallel"},
}


def calm_violations(eng) -> tuple[int, int]:
    """(calm spheres with a nonzero force, acceleration or spill term, calm spheres), in
    slot order straight from the fields."""
    n = eng.n_flow
    calm = eng.calm.to_numpy()[:n] != 0
    busy = np.any(eng.frc.to_numpy()[:n] != 0.0, axis=1) | np.any(eng.acc.to_numpy()[:n] != 0.0, axis=1)
    if eng.team > 1:
        busy |= np.any(eng.frc_extra.to_numpy()[:, :n] != 0.0, axis=(0, 2))
    return int(np.sum(calm & busy)), int(np.sum(calm))


@pytest.mark.parametrize("name", list(SCHEDULES))
def test_a_calm_sphere_has_no_force_and_no_acceleration(name):
    """3000 steps in launches of 100 (e = 0.7): at every launch boundary no calm sphere has a
    force, a spill term or an acceleration, and at the end more than half are calm (of 412:
    most fly free between collisions)."""
    run = SCHEDULES[name]
    backend.init("cpu", "f64", run.get("threads", 1))
    try:
        sim = make_sim(SMALL, {"e": 0.7}, run)
        assert sim.engine.team == run.get("threads", 1)
        calm = []
        for _ in range(30):
            sim.run(100)
            bad, n_calm = calm_violations(sim.engine)
            assert bad == 0, f"{name}: {bad} calm spheres have a force or an acceleration"
            calm.append(n_calm)
        assert calm[-1] > SMALL["n"] // 2, calm
    finally:
        backend.init("cpu", "f64", 1)


def test_a_load_makes_every_sphere_not_calm():
    """A state written from the host (restore, the spatial sort) brings its own accelerations:
    every flag goes back to 0 until the sphere's next full drift."""
    sim = make_sim(SMALL, {"e": 0.7}, {"free_flight": False})
    sim.run(500)
    assert calm_violations(sim.engine)[1] > 0
    s = sim.snapshot()
    sim.restore(s.x, s.v, s.acc, s.step, s.wall_sums, s.wall_steps, sim.engine.order)
    assert calm_violations(sim.engine)[1] == 0


def test_a_contact_that_does_not_stir_its_spheres_is_caught(monkeypatch):
    """Sabotage: contacts that leave their spheres' flags alone.  A sphere hit while calm then
    keeps its flag with a force in its buffer: the check above sees it at the end of a launch
    of 10 steps, before the overlap guard stops the run (the hit spheres fly on into each
    other, their forces never read)."""
    @F.ti.func
    def no_stir(self, i):
        pass

    monkeypatch.setattr(F.ForceAssembly, "stir", no_stir)
    reuse.forget()  # an engine compiled with the sabotage, never kept for another test
    try:
        sim = make_sim(SMALL, {"e": 0.7}, {"free_flight": False})
        bad = 0
        for _ in range(100):
            sim.run(10)
            bad = calm_violations(sim.engine)[0]
            if bad:
                break
    finally:
        reuse.forget()
    assert bad > 0
