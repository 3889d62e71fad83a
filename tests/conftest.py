"""Shared helpers: every test runs on Taichi's CPU backend (the only one CI has)."""

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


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
