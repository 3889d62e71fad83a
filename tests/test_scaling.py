"""The scaling bench's pieces (taichi_shear.scaling, taichi_shear.lammps_peer): the timed steps
per N, the LAMMPS bench deck's variables, and (where ``lmp`` is installed) a short LAMMPS run of
a taichi-shear state that is timed and whose memory is read.  No timing is asserted."""

import math
import re

import pytest
from conftest import make_sim

from taichi_shear import lammps_peer, scaling


def test_timed_steps_follow_n_within_bounds():
    """About TARGET_PARTICLE_STEPS particle-steps a measurement, clipped to [MIN, MAX]."""
    assert scaling.steps_for(3132) == scaling.MAX_STEPS
    assert scaling.steps_for(10**6) == int(scaling.TARGET_PARTICLE_STEPS / 10**6)
    assert scaling.steps_for(10**9) == scaling.MIN_STEPS
    sizes = [3132, 25000, 200000, 1000000]
    steps = [scaling.steps_for(n) for n in sizes]
    assert steps == sorted(steps, reverse=True)


def small_cell():
    return make_sim({"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "seed": 3, "init": "linear",
                     "init_fluct": 0.1, "psi": "pi/5"}, {"e": 0.7}, {"checkpoint_every": 0})


def test_bench_files_give_every_variable_of_the_deck(tmp_path):
    """Every ${name} the deck reads is set by write_bench_files or time_lammps (nequil, nrun);
    the data file holds every sphere."""
    sim = small_cell()
    sim.run(50)
    files = lammps_peer.write_bench_files(sim, str(tmp_path), 0.1)
    wanted = set(re.findall(r"\$\{(\w+)\}", lammps_peer.BENCH_DECK))
    given = set(files) - {"deck"} | {"nequil", "nrun"}
    assert wanted <= given, wanted - given
    with open(files["data"]) as fh:
        head = fh.read(2000)
    assert f"{len(sim.scene.x)} atoms" in head
    assert files["dt"] == sim.dt and files["vtop"] == sim.scene.wall_speed


def test_lammps_memory_line_is_read():
    line = "Per MPI rank memory allocation (min/avg/max) = 5.514 | 5.6 | 5.686 Mbytes"
    assert float(scaling.LAMMPS_MEMORY.search(line).group(1)) == 5.6


@pytest.mark.skipif(not lammps_peer.have_lammps(),
                    reason="LAMMPS (lmp) is not installed: apt-get install -y lammps")
def test_lammps_times_a_taichi_shear_state(tmp_path):
    """LAMMPS reads the exported state, runs the deck and reports a loop time; its memory per
    sphere is read from its own report."""
    sim = small_cell()
    sim.run(50)
    files = lammps_peer.write_bench_files(sim, str(tmp_path), 0.1)
    rate = lammps_peer.time_lammps(files, 10, 200, 1)
    assert math.isfinite(rate) and rate > 0
    mem = scaling.lammps_memory_per_sphere(files, 1, len(sim.scene.x))
    assert math.isfinite(mem) and mem > 0
