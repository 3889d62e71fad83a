"""Write ``examples/simple_shear/sweep.toml``: the simple-shear map of the paper's Figs. 5-10 on
a Lees-Edwards box, nu in {0.1, ..., 0.62} x e in {0.5, ..., 0.98}, one case per point.

    python examples/simple_shear/make_sweep.py            # rewrites sweep.toml
    python examples/simple_shear/make_sweep.py --quick    # rewrites sweep_quick.toml
    taichi-shear sweep examples/simple_shear/sweep.toml --jobs 2

Choices per case (the reasons are in docs/simple_shear.md):

* N = 1000 spheres (a cube of side 9.4-17.4 d);
* the shear rate makes EKT's temperature (ekt.simple_shear, Eq. 22) equal to VELOCITY_SCALE^2:
  shear_rate = VELOCITY_SCALE / sqrt(T/u'^2).  The spheres then move at about 1 V in every case,
  so the contacts are equally stiff against the flow (overlap ~ sqrt(T m_ij / k_n) ~ 0.1 % of d)
  and each case is started at about its steady temperature (init_fluct = VELOCITY_SCALE);
* the run lasts RELAXATIONS relaxation times of T, 1 / ((1 - e^2) f) with f Enskog's collision
  frequency at that temperature, and at least MIN_TIME d/V; the first SAMPLE_FROM of it is
  left out of the averages.
"""

from __future__ import annotations

import math
import os

from ekt.closures import radial_distribution
from ekt.simple_shear import simple_shear
from taichi_shear.contact import PAIR_REDUCED_MASS, contact_time, damping_from_restitution

NUS = (0.1, 0.2, 0.3, 0.4, 0.45, 0.5, 0.55, 0.58, 0.6, 0.62)
ES = (0.5, 0.7, 0.8, 0.9, 0.95, 0.98)
N = 1000
KN = 2.0e5
VELOCITY_SCALE = 1.0  # V
RELAXATIONS = 8.0
MIN_TIME = 40.0  # d/V
SAMPLE_FROM = 0.25
STEPS_PER_CONTACT = 30.0
QUICK = {"nus": (0.2, 0.5), "es": (0.7, 0.9), "n": 300, "steps": 40_000,
         "results": "results/simple_shear_quick", "file": "sweep_quick.toml"}
"""The quick map (figures.py --quick, the tests): 4 cases of 300 spheres, 40,000 steps each."""
HERE = os.path.dirname(os.path.abspath(__file__))


def case(nu: float, e: float) -> dict:
    """The parameters of the point (nu, e)."""
    rate = VELOCITY_SCALE / math.sqrt(float(simple_shear(nu, e)["T_over_du2"]))
    g0 = float(radial_distribution(nu)[0])
    freq = 24.0 * nu * g0 * VELOCITY_SCALE / math.sqrt(math.pi)
    t_run = max(MIN_TIME, RELAXATIONS / ((1.0 - e * e) * freq))
    dt = contact_time(KN, damping_from_restitution(e, KN, PAIR_REDUCED_MASS),
                      PAIR_REDUCED_MASS) / STEPS_PER_CONTACT
    steps = int(math.ceil(t_run / dt / 10_000)) * 10_000
    return {"name": f"nu{nu:.2f}_e{e:.2f}", "rate": rate, "steps": steps}


def main(quick: bool = False) -> None:
    nus, es, n = (QUICK["nus"], QUICK["es"], QUICK["n"]) if quick else (NUS, ES, N)
    name = QUICK["file"] if quick else "sweep.toml"
    results = QUICK["results"] if quick else "results/simple_shear"
    lines = [
        "# The simple-shear map (the paper's Figs. 5-10) on a Lees-Edwards box; written by",
        "# examples/simple_shear/make_sweep.py (edit that, not this).  Run with",
        f"#   taichi-shear sweep examples/simple_shear/{name} --jobs 2",
        f'results = "{results}"',
        "",
        "[base.scene]",
        'kind = "simple_shear"',
        f"n = {n}",
        f"init_fluct = {VELOCITY_SCALE}",
        "seed = 1",
        "",
        "[base.contact]",
        f"kn = {KN}",
        "",
        "[base.run]",
        f"steps_per_contact = {STEPS_PER_CONTACT}",
        f"sample_from = {SAMPLE_FROM}",
        f"series_every = {500 if quick else 1000}",
        f"profile_every = {2000 if quick else 5000}",
        "checkpoint_every = 200000",
        "progress = false",
        "",
    ]
    for e in es:
        for nu in nus:
            c = case(nu, e)
            steps = QUICK["steps"] if quick else c["steps"]
            lines += ["[[case]]", f'name = "{c["name"]}"',
                      f"scene = {{ phi = {nu}, shear_rate = {c['rate']:.6g} }}",
                      f"contact = {{ e = {e} }}", f"run = {{ steps = {steps} }}", ""]
    with open(os.path.join(HERE, name), "w") as fh:
        fh.write("\n".join(lines))


if __name__ == "__main__":
    import sys

    main(quick="--quick" in sys.argv[1:])
