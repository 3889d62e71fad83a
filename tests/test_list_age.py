"""The drift's shortcuts change nothing: quiet spheres' fast path equals the full update bit for
bit, and the neighbour list aged against the walls' shear flow never misses a contact."""

import numpy as np
import pytest
from conftest import make_sim

from taichi_shear import engine as E
from taichi_shear.neighbors import brute_force_pairs
from taichi_shear.scenes import periodic_box, shear_cell

SMALL = {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "seed": 1, "init": "linear",
         "init_fluct": 0.1}


def test_reference_flow_goes_through_the_walls():
    """Hexagonal walls: the bottom ones at rest at y = -0.5, the top ones at speed 1 at y = H +
    0.5, so u_ref(y) = (y + 0.5) / (H + 1); a periodic box has no reference flow."""
    sc = shear_cell(100, np.pi / 5, lx=10.0, lz=6.0, h=8.0, seed=0)
    u0, y0, rate = E.reference_shear(sc)
    assert (u0, y0) == (0.0, -0.5)
    assert rate == pytest.approx(1.0 / 9.0, rel=1e-12)
    assert E.reference_shear(periodic_box(50, 0.3, seed=0)) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("threads", [1, 2])
def test_quiet_spheres_fast_path_equals_the_full_update(monkeypatch, threads):
    """3000 steps (collisions, flat-wall contacts, wraps) with and without the quiet-sphere
    shortcut: positions, velocities, accelerations and wall sums bit-identical."""
    from taichi_shear import backend

    backend.init("cpu", "f64", threads)
    run = {"threads": threads, "mode": "serial", "team_watch": False}  # both stay a team
    fast = make_sim(SMALL, {"e": 0.7}, run)
    monkeypatch.setattr(E, "QUIET_PATH", False)
    full = make_sim(SMALL, {"e": 0.7}, run)
    assert fast.engine.quiet_path and not full.engine.quiet_path
    for s in (fast, full):
        s.run(3000)
    for get in ("positions", "velocities", "accelerations"):
        assert np.array_equal(getattr(fast.engine, get)(), getattr(full.engine, get)()), get
    assert np.array_equal(fast.wall_impulse()[0], full.wall_impulse()[0])
    backend.init("cpu", "f64", 1)


@pytest.mark.parametrize("skin", [0.005, 0.02])
def test_aged_list_never_misses_a_contact(skin):
    """A sheared cell with a thin skin (many rebuilds): every 40 steps over 6000 (0.7 d/V) every
    touching pair (centres closer than 1, walls included) is in the list, and the list was
    rebuilt less often than the rule without the shear flow (max_i |v_i| dt summed to skin/2)
    would have: the top wall alone moves skin/2 in skin/(2 V dt) steps."""
    sim = make_sim(SMALL, {"e": 0.7}, {"skin": skin})
    sc, eng = sim.scene, sim.engine
    checked = 0
    for _ in range(150):
        sim.run(40)
        x = eng.positions()
        touching = brute_force_pairs(x, sc.n_flow, sc.box, 1.0, sc.periodic_y)
        touching = {(i, j) for i, j in touching if j > i}
        listed = set(zip(*(a.tolist() for a in eng.listed_pairs())))
        assert touching <= listed, sorted(touching - listed)[:5]
        checked += len(touching)
    assert checked > 50  # contacts were there to miss (132 in both runs)
    wall_rule_builds = 6000 / (skin / (2 * sim.dt))
    assert eng.nl.builds[None] < wall_rule_builds
