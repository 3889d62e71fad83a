"""Write ``examples/simple_shear/sweep.toml``: the simple-shear map of the paper's Figs. 5-10 on
a Lees-Edwards box, nu in {0.1, ..., 0.62} x e in {0.5, ..., 0.98}, one case per point.

    python examples/simple_shear/make_sweep.py            # rewrites sweep.toml
    python examples/simple_shear/make_sweep.py --quick    # rewrites sweep_quick.toml
    python examples/simple_shear/make_sweep.py --calibrate results/simple_shear
    taichi-shear sweep examples/simple_shear/sweep.toml --jobs 2

Choices per case (the reasons are in docs/simple_shear.md):

* N = 1000 spheres (a cube of side 9.4-17.4 d);
* the shear rate makes EKT's temperature (ekt.simple_shear, Eq. 22) equal to v^2:
  shear_rate = v / sqrt(T/u'^2), with the velocity scale v = VELOCITY_SCALE (1 V), lowered
  where Enskog's collision frequency f = 24 nu g0 sqrt(T/pi) (g0 of Eq. 18) would make
  t_c f exceed CONTACT_SHARE.  t_c f = 2 <contacts> / N is the share of time a sphere spends
  in contact: it must stay small for the soft spheres to collide as the hard spheres of the
  theory do (binary, instantaneous collisions).  At v = 1 V it reaches 0.2 at nu = 0.5 and 3 at
  nu = 0.62, a packing of lasting contacts; docs/simple_shear.md shows what that does.  Each
  case starts at about its steady temperature (init_fluct = v);
  Where g0 and T exceed EKT's (dense, inelastic: up to 2x at nu = 0.62), that estimate of t_c f
  is low: ``--calibrate RESULTS`` reads each case's measured t_c f from a finished map and
  writes calibration.json, which lowers the velocity scale of every case whose t_c f exceeded
  1.5 CONTACT_SHARE by the measured excess (f is proportional to sqrt(T), hence to the scale);
* the run lasts the longest of MIN_STRAIN / shear_rate, RELAXATIONS relaxation times of T,
  1 / ((1 - e^2) f), MIN_COLLISIONS collisions per sphere and MIN_STEPS steps (the shear
  stress is a small anisotropy of the contact forces: at 60 collisions a sphere its block
  error was 10 %, at 400,000 steps 1-3 %), but at most MAX_STEPS (the
  table reports the strain each case reached); the first SAMPLE_FROM of it is left out of the
  averages, which sample the profiles PROFILE_SAMPLES times.
"""

from __future__ import annotations

import math
import os

from ekt.closures import radial_distribution
from ekt.files import write_json
from ekt.simple_shear import simple_shear
from taichi_shear.contact import PAIR_REDUCED_MASS, contact_time, damping_from_restitution

NUS = (0.1, 0.2, 0.3, 0.4, 0.45, 0.5, 0.55, 0.58, 0.6, 0.62)
ES = (0.5, 0.7, 0.8, 0.9, 0.95, 0.98)
N = 1000
KN = 2.0e5
VELOCITY_SCALE = 1.0  # V
CONTACT_SHARE = 0.1  # largest t_c f
RELAXATIONS = 8.0
MIN_STRAIN = 2.0
MIN_COLLISIONS = 60.0
MIN_STEPS = 400_000
MAX_STEPS = 2_000_000
PROFILE_SAMPLES = 40
SERIES_EVERY = 1000
CALIBRATION = "calibration.json"
CALIBRATE_ABOVE = 1.5  # a case is calibrated where its t_c f exceeded this x CONTACT_SHARE
SAMPLE_FROM = 0.25
STEPS_PER_CONTACT = 30.0
QUICK = {"nus": (0.2, 0.5), "es": (0.7, 0.9), "n": 300, "steps": 40_000,
         "results": "results/simple_shear_quick", "file": "sweep_quick.toml"}
"""The quick map (figures.py --quick, the tests): 4 cases of 300 spheres, 40,000 steps each."""
HERE = os.path.dirname(os.path.abspath(__file__))


def case(nu: float, e: float, calibration: dict | None = None) -> dict:
    """The parameters of the point (nu, e): name, shear rate (V/d), velocity scale (V), steps
    and the profile interval; ``calibration``: {name: factor} on the velocity scale."""
    name = f"nu{nu:.2f}_e{e:.2f}"
    t_c = contact_time(KN, damping_from_restitution(e, KN, PAIR_REDUCED_MASS), PAIR_REDUCED_MASS)
    g0 = float(radial_distribution(nu)[0])
    freq_per_speed = 24.0 * nu * g0 / math.sqrt(math.pi)  # Enskog's f / sqrt(T)
    speed = min(VELOCITY_SCALE, CONTACT_SHARE / (t_c * freq_per_speed))
    speed *= (calibration or {}).get(name, 1.0)
    rate = speed / math.sqrt(float(simple_shear(nu, e)["T_over_du2"]))
    freq = freq_per_speed * speed
    t_run = max(MIN_STRAIN / rate, RELAXATIONS / ((1.0 - e * e) * freq), MIN_COLLISIONS / freq)
    steps = int(math.ceil(t_run / (t_c / STEPS_PER_CONTACT) / 10_000)) * 10_000
    steps = min(MAX_STEPS, max(MIN_STEPS, steps))
    every = max(1, round(steps * (1.0 - SAMPLE_FROM) / PROFILE_SAMPLES / SERIES_EVERY))
    return {"name": name, "rate": rate, "speed": speed, "steps": steps,
            "profile_every": every * SERIES_EVERY}


def calibrate(results: str) -> dict:
    """{case: factor < 1} from a finished map: CONTACT_SHARE over the measured t_c f where
    that exceeded CALIBRATE_ABOVE x CONTACT_SHARE; written to calibration.json beside this
    script."""
    import glob
    import json

    out = {}
    for path in sorted(glob.glob(os.path.join(results, "*", "summary.json"))):
        with open(path) as fh:
            m = json.load(fh).get("measurements", {})
        tcf = m.get("t_c_times_collision_frequency")
        if tcf and tcf > CALIBRATE_ABOVE * CONTACT_SHARE:
            out[os.path.basename(os.path.dirname(path))] = CONTACT_SHARE / tcf
    write_json(os.path.join(HERE, CALIBRATION), dict(sorted(out.items())))
    return out


def load_calibration() -> dict:
    import json

    path = os.path.join(HERE, CALIBRATION)
    if not os.path.exists(path):
        return {}
    with open(path) as fh:
        return json.load(fh)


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
        "seed = 1",
        "",
        "[base.contact]",
        f"kn = {KN}",
        "",
        "[base.run]",
        f"steps_per_contact = {STEPS_PER_CONTACT}",
        f"sample_from = {SAMPLE_FROM}",
        f"series_every = {500 if quick else SERIES_EVERY}",
        f"profile_every = {2000 if quick else 5 * SERIES_EVERY}",
        "checkpoint_every = 200000",
        "progress = false",
        "",
    ]
    calibration = {} if quick else load_calibration()
    for e in es:
        for nu in nus:
            c = case(nu, e, calibration)
            run = (f"steps = {QUICK['steps']}" if quick else
                   f"steps = {c['steps']}, profile_every = {c['profile_every']}")
            lines += ["[[case]]", f'name = "{c["name"]}"',
                      f"scene = {{ phi = {nu}, shear_rate = {c['rate']:.6g}, "
                      f"init_fluct = {c['speed']:.6g} }}",
                      f"contact = {{ e = {e} }}", f"run = {{ {run} }}", ""]
    with open(os.path.join(HERE, name), "w") as fh:
        fh.write("\n".join(lines))


if __name__ == "__main__":
    import sys

    if "--calibrate" in sys.argv[1:]:
        print(calibrate(sys.argv[sys.argv.index("--calibrate") + 1]))
    main(quick="--quick" in sys.argv[1:])
