"""Shared helpers: every test runs on Taichi's CPU backend (the only one CI has)."""

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# Taichi's own IR optimisations off (its environment variable, inherited by every subprocess
# the tests start): each engine configuration compiles in about half the time, and the kernels
# give the same trajectory bit for bit (tests/test_reference_state.py runs the committed
# reference with them off, here, and on, as users run, in a subprocess). Set
# TI_ADVANCED_OPTIMIZATION=1 to test the users' build throughout.
os.environ.setdefault("TI_ADVANCED_OPTIMIZATION", "0")
# The suite's kernels go to an offline cache of their own: they fill over 100 MB, where Taichi
# starts evicting its least recently used files, and would push the user's own runs' kernels
# out of the default cache (~/.cache/taichi), so that the next run compiles again.
os.environ.setdefault("TI_OFFLINE_CACHE_FILE_PATH",
                      os.path.join(os.path.expanduser("~"), ".cache", "taichi-shear-tests"))


def make_params(scene=None, contact=None, run=None):
    """Validated-later Params from section dicts; progress off, no PNGs (tests/test_cli.py and
    tests/test_render.py draw them), output to nowhere."""
    from taichi_shear.params import Params

    run = {"progress": False, "figures": False, **(run or {})}
    return Params.from_dict({"scene": scene or {}, "contact": contact or {}, "run": run})


def make_sim(scene=None, contact=None, run=None, out=None):
    from taichi_shear.simulation import Simulation

    return Simulation(make_params(scene, contact, run), out=out)


@pytest.fixture
def sim_factory():
    return make_sim


def check_departs(ref, weak, steps: int) -> None:
    """A run with a weakened bound (``weak``) must not be the reference's: either the overlap
    guard stops it, or after ``steps`` steps its positions differ from ``ref``'s by > 1e-6 d."""
    import numpy as np

    from taichi_shear.simulation import SimulationError

    ref.run(steps)
    try:
        weak.run(steps)
    except SimulationError as exc:
        assert "overlap" in str(exc)
        return
    assert np.max(np.abs(ref.engine.positions() - weak.engine.positions())) > 1e-6


@pytest.fixture
def departs():
    """:func:`check_departs`, for the tests that weaken a bound to show it is needed."""
    return check_departs


# ------------------------------------------------------------------ compiled assembly
ASM_DUMP = r"""
import taichi as ti

_init = ti.init
def init(*a, **k):  # every (re-)init dumps its kernels' assembly into the working folder
    k["offline_cache"] = False
    k["print_kernel_asm"] = True
    return _init(*a, **k)
ti.init = init
"""
"""The head of a script whose kernels' x86-64 assembly Taichi dumps (print_kernel_asm, the
offline cache off: every kernel compiled), as ``taichi_kernel_cpu_llvm_ir_optimized_asm_*.s``."""


def run_asm_script(tmp_path, body: str) -> dict:
    """Run ASM_DUMP + ``body`` in a process of its own (Taichi's options are fixed when it
    starts) in ``tmp_path``; returns the JSON its last output line holds."""
    import json
    import subprocess
    import sys

    script = tmp_path / "codegen.py"  # a file: Taichi reads a kernel's source
    script.write_text(ASM_DUMP + body)
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


# ------------------------------------------------------------------ pytest-xdist workers
# The README's test command runs a worker per core (pytest-xdist, `-n auto`): most tests use one core
# (compiling kernels, one thread stepping, EKT solves). A test marked `whole_machine` needs
# both cores to itself: a team of two threads, a sweep of two workers, or timing that a second
# busy process would upset. Every test holds a shared lock on one file for its duration and a
# whole-machine test an exclusive one, so a whole-machine test never runs beside another test.
# A second file, taken exclusively for a moment before the shared lock and held by a
# whole-machine test while it waits, keeps the other worker from starving it.


def pytest_configure(config):
    config.addinivalue_line("markers", "whole_machine: runs with no other test beside it "
                                       "(both cores: a team of two, a sweep of two workers, "
                                       "or timing a second busy process would upset)")
    config.addinivalue_line("markers", "slow: a costly physics or end-to-end check, left out "
                                       "of the everyday command (-m 'not slow') and run by "
                                       "the second one (-m slow); CI runs both")


# ------------------------------------------------------------------ nothing into the checkout
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRATCH = ("__pycache__", ".pytest_cache", ".egg-info", "/build/", ".ruff_cache", ".pyc")
"""Paths Python, pytest and pip write into any checkout; the rest must stay as it was."""


def _checkout_paths() -> set:
    """Every file and folder of the checkout (relative paths), less .git and SCRATCH."""
    found = set()
    for root, dirs, files in os.walk(REPO):
        rel = os.path.relpath(root, REPO)
        dirs[:] = [d for d in dirs if d != ".git"
                   and not any(x in f"/{rel}/{d}/" for x in SCRATCH)]
        for name in dirs + files:
            found.add(os.path.normpath(os.path.join(rel, name)))
    return found


def pytest_sessionstart(session):
    # only in this project's checkout (a copy of this file elsewhere guards nothing)
    if not os.environ.get("PYTEST_XDIST_WORKER") and os.path.isdir(os.path.join(REPO, ".git")):
        session.config._checkout_before = _checkout_paths()


def pytest_sessionfinish(session, exitstatus):
    before = getattr(session.config, "_checkout_before", None)
    if before is None or os.environ.get("PYTEST_XDIST_WORKER"):
        return
    after = _checkout_paths()
    new = sorted(after - before)
    if new:
        import sys

        sys.stderr.write("\nthe tests wrote into the checkout (they must write under their "
                         f"tmp_path): {new[:10]}\n")
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@pytest.fixture(autouse=True)
def _one_machine(request, tmp_path_factory):
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        yield
        return
    import fcntl

    shared = tmp_path_factory.getbasetemp().parent  # the same folder for every worker
    exclusive = request.node.get_closest_marker("whole_machine") is not None
    with open(shared / "machine.turnstile", "a") as gate, open(shared / "machine.lock", "a") as lock:
        fcntl.flock(gate, fcntl.LOCK_EX)
        if not exclusive:
            fcntl.flock(gate, fcntl.LOCK_UN)
        fcntl.flock(lock, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        if exclusive:
            fcntl.flock(gate, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
