"""The serial mode's team of threads (run.threads > 1): one persistent kernel whose members
share the spheres and pairs and meet at spin barriers.  Each case runs in its own process,
because Taichi's thread count is fixed when it starts."""

import json
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.whole_machine  # a team of two threads needs both cores

SCRIPT = r"""
import json, sys, warnings
import numpy as np
from taichi_shear import backend
from taichi_shear.params import Params
from taichi_shear.simulation import Simulation

threads, runtime_threads, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
squeeze = "squeeze" in sys.argv[4:]  # row capacity cut to the first build's need: later builds overflow
# (from the lattice, whose rows are shortest at the start; the random placement's are longest)
scene = {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "init": "linear", "init_fluct": 0.1,
         "seed": 5, "placement": "lattice"}
if "flat" in sys.argv[4:]:  # 64 spheres bouncing off the flat wall at once (its reaction summed
    # in the drift, Team.drift_shared); their onsets spread over a step
    scene = {"kind": "binary", "partner": "flat_wall", "copies": 64, "speed": 1.0}
p = Params.from_dict({
    "scene": scene,
    "contact": {"e": 0.7},
    # one skin for both (auto gives one thread's lazy schedule a thicker one): the same builds
    "run": {"threads": threads, "progress": False, "steps": 3000, "skin": 0.02}}).validate()
# every launch counts as lost to one thread ("losing"); the other cases test the team's own
# arithmetic, which a busy test machine must not switch off half-way (run.team_watch off)
losing = "losing" in sys.argv[4:]
if "block16" in sys.argv[4:]:  # drift blocks of 16 spheres: 13 a share, taken by either member
    import taichi_shear.team as team
    team.DRIFT_BLOCK = 16
p.run.team_watch = losing
if losing:
    import taichi_shear.simulation as simulation
    simulation.team_is_losing = lambda launch_s, wait_s, team: True
    p.run.steps_per_launch = 500  # six launches: three lost by the team, three on one thread
_init = backend.init
backend.init = lambda arch, precision, threads: _init(arch, precision, runtime_threads)
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    sim = Simulation(p)
    if squeeze:
        sim.row_capacity = int(sim.engine.nl.need_row[None])
        sim.engine = sim._new_engine(sim.row_capacity)
        sim.engine.load(sim.scene.x, sim.scene.v)
        sim.engine.prime()
    sim.run(3000)
wf, steps = sim.wall_impulse()
np.savez(out, x=sim.engine.positions(), v=sim.engine.velocities(), wf=wf)
print(json.dumps({"team": sim.team, "steps": sim.step, "builds": int(sim.engine.nl.builds[None]),
                  "overflows": sim.overflows,
                  "warnings": [str(w.message) for w in caught]}))
"""


def run(tmp_path, name, threads, runtime_threads, *extra):
    out = str(tmp_path / f"{name}.npz")
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(threads), str(runtime_threads), out,
                        *extra],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout.strip().splitlines()[-1])
    with np.load(out) as z:
        return info, {k: z[k] for k in z.files}


def test_team_of_two_matches_one_thread_and_is_deterministic(tmp_path):
    one_info, one = run(tmp_path, "one", 1, 1)
    a_info, a = run(tmp_path, "a", 2, 2)
    _, b = run(tmp_path, "b", 2, 2)
    assert a_info["team"] == 2 and a_info["steps"] == one_info["steps"] == 3000
    assert a_info["builds"] == one_info["builds"] > 1  # the team rebuilt the list as often
    assert_team_runs_agree(a, b, one)


def assert_team_runs_agree(a, b, one):
    """Two runs of a team of two (a, b) are bit-identical; against one thread only the order
    of the force sums differs (a sphere's own member's terms, then member 0's spill, and the
    drift blocks' wall sums): rounding, 1e-16 per sum, has not grown past 1e-10 in 3000 steps."""
    for k in ("x", "v", "wf"):
        assert np.array_equal(a[k], b[k]), k
    np.testing.assert_allclose(a["x"], one["x"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(a["v"], one["v"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(a["wf"], one["wf"], rtol=1e-10)


@pytest.mark.slow
def test_team_drift_in_small_blocks_matches_one_thread_and_is_deterministic(tmp_path):
    """With drift blocks of 16 spheres the members take many runs of blocks from each share,
    either member any run (Team.drift_shared): every sphere is still drifted once a step, and
    the flat walls' reactions, summed block by block, do not depend on who drifted what."""
    _, one = run(tmp_path, "one", 1, 1)
    a_info, a = run(tmp_path, "a", 2, 2, "block16")
    _, b = run(tmp_path, "b", 2, 2, "block16")
    assert a_info["team"] == 2 and a_info["steps"] == 3000
    assert_team_runs_agree(a, b, one)


@pytest.mark.slow
def test_team_sums_the_flat_walls_reaction_block_by_block(tmp_path):
    """64 spheres that bounce off the flat wall, drifted in blocks of 16 by either member: the
    wall's reaction (summed in the drift) is bit-identical run to run and equals one thread's
    to rounding, and every sphere bounced as with one thread."""
    one_info, one = run(tmp_path, "one", 1, 1, "flat")
    a_info, a = run(tmp_path, "a", 2, 2, "flat", "block16")
    _, b = run(tmp_path, "b", 2, 2, "flat", "block16")
    assert a_info["team"] == 2
    for k in ("x", "v", "wf"):
        assert np.array_equal(a[k], b[k]), k
    assert np.all(one["v"][:, 1] > 0)  # every sphere bounced
    assert abs(one["wf"]).max() > 0  # the wall felt them: the reaction sums are exercised
    # sums of 64 terms in another order: rounding, not a lost or doubled term (1/64)
    np.testing.assert_allclose(a["wf"], one["wf"], rtol=1e-12, atol=0)
    np.testing.assert_allclose(a["v"], one["v"], rtol=0, atol=1e-12)


@pytest.mark.slow
def test_team_that_cannot_run_concurrently_falls_back_to_one_thread(tmp_path):
    """A team of two in a one-thread runtime runs its members one after the other: the first
    spins at its barrier until it gives up, and the run goes on, warned, on one thread from
    the failed launch's start, ending where a one-thread run ends."""
    one_info, one = run(tmp_path, "one", 1, 1)
    info, got = run(tmp_path, "fallback", 2, 1)
    assert info["team"] == 1 and info["steps"] == 3000
    assert any("did not run concurrently" in w for w in info["warnings"])
    for k in ("x", "v", "wf"):
        assert np.array_equal(got[k], one[k]), k


def test_team_slower_than_one_thread_goes_on_with_one_thread(tmp_path):
    """A team that loses to one thread (here: told so at every launch) in TEAM_PATIENCE
    launches in a row goes on, warned, with one thread from the current state: the run still
    ends where a one-thread run ends, to the rounding of the team's force sums before."""
    from taichi_shear.simulation import TEAM_PATIENCE

    one_info, one = run(tmp_path, "one", 1, 1)
    info, got = run(tmp_path, "losing", 2, 2, "losing")
    assert info["team"] == 1 and info["steps"] == 3000
    switch = 500 * TEAM_PATIENCE
    assert any("slower than one thread" in w and f"from step {switch}" in w
               for w in info["warnings"]), info["warnings"]
    np.testing.assert_allclose(got["x"], one["x"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(got["v"], one["v"], rtol=0, atol=1e-10)


def test_team_is_losing_reads_the_longest_wait():
    """One thread would take team x (launch - longest wait): a member that waited more than
    half of a launch of a team of two means one thread would have been faster."""
    from taichi_shear.team import team_is_losing

    assert team_is_losing(1.0, 0.6, 2) and not team_is_losing(1.0, 0.4, 2)
    assert team_is_losing(1.0, 0.7, 3) and not team_is_losing(1.0, 0.6, 3)
    assert not team_is_losing(1.0, 0.99, 1)


@pytest.mark.slow
def test_team_handles_a_list_overflow(tmp_path):
    """A build that overflows the rows inside the team kernel stops the launch; the driver
    reallocates and finishes that step on one thread (its force sums in one-thread order), so
    the run stays equal, to rounding, to a team run that never overflowed."""
    ref_info, ref = run(tmp_path, "ref", 2, 2)
    info, got = run(tmp_path, "squeezed", 2, 2, "squeeze")
    assert info["overflows"] >= 1 and ref_info["overflows"] == 0
    assert info["team"] == 2 and info["steps"] == 3000
    np.testing.assert_allclose(got["x"], ref["x"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(got["v"], ref["v"], rtol=0, atol=1e-10)


SHARES = r"""
import json, sys
import numpy as np
from taichi_shear.ordering import STALE_TRAVEL
from taichi_shear.params import Params
from taichi_shear.simulation import Simulation

p = Params.from_dict({
    "scene": {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "init": "linear", "init_fluct": 0.1,
              "seed": 5, "placement": "lattice"},
    "contact": {"e": 0.7},
    "run": {"threads": 2, "progress": False, "skin": 0.02, "team_watch": False}}).validate()
sim = Simulation(p)
sim.run(3000)  # the flow mixed the lattice; the last build was the team's (member_rebuild)
e = sim.engine

def shares():
    n = int(e.nl.n_pairs[None])
    return {"pair_lo": e.pair_lo.to_numpy().tolist(), "own_hi": e.own_hi.to_numpy().tolist(),
            "spill": e.spill.to_numpy().tolist(), "pi": e.nl.pair_i.to_numpy()[:n].tolist(),
            "pj": e.nl.pair_j.to_numpy()[:n].tolist()}

team_build = shares()
e.rebuild()  # the serial build of the whole list (share_pairs)
serial_build = shares()
builds = int(e.nl.builds[None])
e.list_travel[None] = STALE_TRAVEL  # the next step's drift makes the team build (member_rebuild)
sim.run(1)
assert int(e.nl.builds[None]) == builds + 1
team_now = shares()
e.rebuild()  # the serial build of the same positions
print(json.dumps({"team": team_build, "serial": serial_build, "n_flow": e.n_flow,
                  "builds": builds, "team_now": team_now, "serial_now": shares()}))
"""


@pytest.mark.slow
def test_team_members_own_the_rows_of_their_spheres(tmp_path):
    """Each member's pairs are the rows of its half of the spheres, it adds their forces to its
    own spheres' buffer and to its spill buffer only for partners past its half's end: checked
    against the listed pairs in NumPy, after a build by the team and after the serial build of
    the same state (the two ways the shares are set); and a build by the team lists the same
    pairs, in the same order, as the serial build of the same positions."""
    r = subprocess.run([sys.executable, "-c", SHARES], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    n_flow = got["n_flow"]
    half = n_flow // 2  # Team.share(0, n_flow) of two members
    assert got["builds"] > 2
    for how in ("team", "serial"):
        s = got[how]
        pi, pj = np.array(s["pi"]), np.array(s["pj"])
        assert np.all(np.diff(pi) >= 0)  # rows in order
        assert s["pair_lo"] == [0, int(np.searchsorted(pi, half)), len(pi)], how
        assert s["own_hi"] == [half, n_flow], how
        mine = (pi < half) & (pj < n_flow)  # member 0's pairs with a flowing partner
        reach = max(half, int(pj[mine].max()) + 1)
        assert s["spill"][0] == [half, reach], how
        assert reach > half, how  # the band is not empty here: the spill is exercised
        # member 1's pairs never reach back into member 0's spheres
        assert np.all(pj[pi >= half] > pi[pi >= half])
    assert got["team"]["spill"] == got["serial"]["spill"]
    # the team's build (each member builds its own rows, with the full stencil) lists the same
    # pairs in the same order as the serial build of the same positions (the half stencil)
    assert got["team_now"] == got["serial_now"]


GAIN = r"""
import json
from taichi_shear.team_bench import team_gain
r = team_gain(600, 2, 0.02, 200, 3)
print(json.dumps(r))
"""


@pytest.mark.slow
def test_team_gain_bench_runs_its_three_copies_as_labelled(tmp_path):
    """``taichi-shear bench --team-gain``'s copies (no timing is asserted): the team stays a
    team of two and the others one thread; one thread and the team's kernel with member 0
    alone end bit-identical (Engine.one_member); the team ends within rounding of them."""
    r = subprocess.run([sys.executable, "-c", GAIN], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["teams"] == {"team": 2, "one thread": 1, "team kernel, one member": 1}
    assert got["identical"]
    # 1,000 steps from one state: at most rounding (a sphere's sum differs from one thread's
    # order only when partners of both members' rows touch it at once: often not at all)
    assert got["team_dx"] < 1e-9
    assert all(v > 0 for v in got["rates"].values())
    assert len(got["waits"]) == 2
