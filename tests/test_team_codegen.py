"""What the team's kernel compiles to: its top-level loop is parallel, and there Taichi turns
``a[i] += b`` on a field into an atomic add, a locked instruction on x86 (an f64's: a
compare-and-swap loop), which one thread's serialized kernel demotes to a plain add.  The
writes that one member alone makes (the closing kick, its force and spill buffers, its wall
sums, member 0's binning) are written as plain loads and stores, so that the team's kernel
with one member runs as fast as one thread's (docs/benchmarks.md; the rules in
docs/architecture.md).  Each function is compiled here inside a parallel loop of one working
slot per member, as the team's kernel calls it, and its assembly must hold no locked
instruction; the same writes as ``+=`` must hold some, or the check could not fail.

The assembly is read from Taichi's own dump (``print_kernel_asm``, offline cache off), in a
process of its own (the options are fixed when Taichi starts); x86-64 only."""

import platform

import pytest
from conftest import run_asm_script

pytestmark = pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"),
                                reason="reads x86-64 assembly (the lock prefix)")

SCRIPT = r"""
import glob, json, re
import taichi as ti

from taichi_shear.params import Params
from taichi_shear.simulation import Simulation
from taichi_shear.team import TEAM_SLOT

p = Params.from_dict({
    "scene": {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "init": "linear", "init_fluct": 0.1,
              "seed": 5, "placement": "lattice"},
    "contact": {"e": 0.7},
    "run": {"threads": 2, "progress": False, "free_flight": False, "team_watch": False}}).validate()
e = Simulation(p).engine
assert e.team == 2


@ti.func
def as_team(e: ti.template(), writes: ti.template()):
    # writes(e, t) for each member t in a parallel loop at the kernel's top level, one
    # working slot a member, as the team's kernel runs
    ti.loop_config(block_dim=TEAM_SLOT)
    for slot in range(e.team * TEAM_SLOT):
        if slot % TEAM_SLOT == 0:
            writes(e, slot // TEAM_SLOT)


@ti.func
def one_members(e: ti.template(), t):
    e.kick_one(t)
    e.force_add(t, 2 + t, ti.Vector([1.0, 0.0, 0.0], dt=e.dtype))
    e.wall_add(t, 0, ti.Vector([1.0, 0.0, 0.0], dt=e.dtype))
    e.nl.count_one(e.n_flow + t, e.x[e.n_flow + t], True)
    e.nl.scatter_one(e.n_flow + t, True)


@ti.func
def shared(e: ti.template(), t):
    e.v[t] += ti.Vector([1.0, 0.0, 0.0], dt=e.dtype)
    e.nl.count_one(e.n_flow + t, e.x[e.n_flow + t], False)


@ti.kernel
def member_writes(e: ti.template()):
    as_team(e, one_members)


@ti.kernel
def shared_writes(e: ti.template()):
    as_team(e, shared)


member_writes(e)
shared_writes(e)
locks = {}
for f in glob.glob("taichi_kernel_cpu_llvm_ir_optimized_asm_*.s"):
    text = open(f).read()
    for name in ("member_writes", "shared_writes"):
        if re.search(r"^" + name + r"_\w*range_for:", text, re.M):
            locks[name] = len(re.findall(r"^\s*lock\b", text, re.M))
print(json.dumps(locks))
"""


def test_one_members_writes_compile_to_no_locked_instruction(tmp_path):
    locks = run_asm_script(tmp_path, SCRIPT)
    assert set(locks) == {"member_writes", "shared_writes"}, locks  # both kernels were dumped
    assert locks["shared_writes"] >= 4  # the control: += and the atomic binning are locked
    assert locks["member_writes"] == 0, locks
