"""The team's gain (``taichi-shear bench --team-gain``): a team of threads against one thread,
both stepping every sphere, in one process and from one state, alternated round by round.

Timing the two in separate processes, one after the other, compares two moments of a shared
machine: on this project's 2-core VM one process's speed drifted 1.5-2x within minutes.  Here
three copies of the bench cell run side by side in one Taichi runtime of ``threads`` threads,
restored from the same snapshot: the team, the one-thread kernel (Simulation.use_one_thread)
and the team's kernel with member 0 alone (Engine.one_member: what the team's watch falls back
to).  Each round runs ``steps`` steps of each, in a rotating order; the ratios are taken round
by round, so the machine's drift cancels.  The step-by-step schedule (run.free_flight = false)
throughout: the free flight's lazy schedule is one thread's only.
"""

import statistics
import time

COPIES = ("team", "one thread", "team kernel, one member")


def _copies(n: int, threads: int, skin: float, steps: int) -> dict:
    """The three copies, restored from the team's state after 2 x ``steps`` steps."""
    from .benchcell import make_params
    from .simulation import Simulation

    def make():
        sim = Simulation(make_params("cpu", threads, "serial", "f64", skin, n,
                                     free_flight=False))
        sim.params.run.team_watch = False  # the copies must stay what they are
        return sim

    team, one, solo = make(), make(), make()
    one.use_one_thread()
    solo.engine.one_member()
    solo.team = 1
    team.run(2 * steps)
    s = team.snapshot()
    copies = dict(zip(COPIES, (team, one, solo)))
    for c in copies.values():
        c.restore(s.x, s.v, s.acc, s.step, s.wall_sums, s.wall_steps, team.engine.order)
    return copies


def team_gain(n: int, threads: int, skin: float, steps: int, rounds: int) -> dict:
    """{copy: steps/s (median)}, the paired time ratios of one thread and of the team's kernel
    with one member to the team ((median, lower, upper quartile)), the team members' barrier
    waits (median share of the team's wall time, per member), and what the copies did: the
    threads that work in each engine at the end (Team.members), whether one thread and the
    team's kernel with one member ended bit-identical (Engine.one_member says they must),
    and the team's largest distance (d) from one thread's positions (rounding at most: a
    sphere's force sum differs from one thread's order only while partners from both
    members' rows touch it)."""
    import numpy as np

    threads = max(2, threads)
    copies = _copies(n, threads, skin, steps)
    team = copies["team"]
    team.engine.take_spins()
    times = {k: [] for k in copies}
    waits = []
    for r in range(rounds + 1):  # round 0 untimed: each copy's first launches
        names = COPIES[r % 3:] + COPIES[:r % 3]
        for k in names:
            t0 = time.perf_counter()
            copies[k].run(steps)
            wall = time.perf_counter() - t0
            if k == "team":
                spins = team.engine.take_spins() * team.engine.spin_seconds()
            if r:
                times[k].append(wall)
                if k == "team":
                    waits.append(spins / wall)
    end = {k: c.engine.positions() for k, c in copies.items()}
    out = {"rates": {k: steps / statistics.median(t) for k, t in times.items()},
           "teams": {k: int(c.engine.members[None]) for k, c in copies.items()},
           "members": threads,
           "identical": bool(np.array_equal(end[COPIES[1]], end[COPIES[2]])),
           "team_dx": float(np.abs(end["team"] - end[COPIES[1]]).max())}
    for k in COPIES[1:]:
        q = sorted(a / b for a, b in zip(times[k], times["team"]))
        out[k] = (statistics.median(q), q[len(q) // 4], q[(3 * len(q)) // 4])
    out["waits"] = [statistics.median(w[m] for w in waits) for m in range(threads)]
    return out


def report(n: int, threads: int, skin: float, steps: int, rounds: int) -> int:
    """Print the table of :func:`team_gain`."""
    r = team_gain(n, threads, skin, steps, rounds)
    print(f"\n## the team of {r['members']} against one thread, N = {n:,}, step by step, "
          f"{rounds} rounds of {steps} steps each, one process")
    print("| copy | steps/s (median) | time / the team's (median, quartiles) |")
    print("|---|---|---|")
    print(f"| team of {r['members']} | {r['rates']['team']:,.1f} | 1 |")
    for k in COPIES[1:]:
        m, lo, hi = r[k]
        print(f"| {k} | {r['rates'][k]:,.1f} | {m:.3f} ({lo:.3f} to {hi:.3f}) |")
    print("team gain over one thread (median of paired rounds): "
          f"{r['one thread'][0]:.2f}x; members' barrier waits: "
          + ", ".join(f"{100 * w:.1f} %" for w in r["waits"]))
    print(f"one thread and the team's kernel with one member ended bit-identical: "
          f"{r['identical']}; the team's largest distance from one thread: {r['team_dx']:.2e} d")
    if any(t != (r["members"] if k == "team" else 1) for k, t in r["teams"].items()):
        print(f"NOTE: a copy changed its thread count during the rounds: {r['teams']}")
    return 0
