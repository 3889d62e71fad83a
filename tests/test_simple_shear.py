"""The simple_shear scene: a Lees-Edwards (sliding) box.

Geometry against a brute-force sum over images; the neighbour list against the brute-force
pairs after the images have slid several box lengths; serial, parallel and team modes; the
conserved peculiar momentum; a bit-identical resume; the energy balance of a steady run; and
the checks on bad parameters."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import make_params, make_sim

from taichi_shear import backend
from taichi_shear.io import read_state
from taichi_shear.neighbors import brute_force_pairs
from taichi_shear.params import ParameterError
from taichi_shear.runner import resume_params, run_job
from taichi_shear.space import Box, sliding_shift

LX, LY, LZ = 7.0, 6.0, 5.0
RATE = 0.8


def image_sum_displacement(xi, xj, shift):
    """The shortest xi - (image of xj) over every image n = (nx, ny, nz) in {-2..2}^3 of a
    sliding box: the image (nx, ny, nz) sits at xj + (nx Lx + ny shift, ny Ly, nz Lz)."""
    best, best_n = None, None
    for nx in range(-2, 3):
        for ny in range(-2, 3):
            for nz in range(-2, 3):
                img = xj + np.array([nx * LX + ny * shift, ny * LY, nz * LZ])
                d = xi - img
                if best is None or d @ d < best @ best - 1e-12:
                    best, best_n = d, ny
    return best, best_n


def test_sliding_displacement_and_image_velocity_match_an_image_sum():
    """Fold y, then x and z (the Lees-Edwards convention) gives the nearest image whenever that
    image is closer than half the shortest box length (then |dy| < Ly/2 picks its row of
    images): always for the pairs the engine uses, which are within the list radius."""
    rng = np.random.default_rng(4)
    checked = 0
    for shift in (0.0, 1.3, -3.4, 3.5):
        box = Box((LX, LY, LZ), 0.0, True, RATE, shift)
        for _ in range(400):
            xi, xj = rng.uniform(0, 1, 3) * (LX, LY, LZ), rng.uniform(0, 1, 3) * (LX, LY, LZ)
            want, ny = image_sum_displacement(xi, xj, shift)
            if want @ want >= (0.5 * min(LX, LY, LZ)) ** 2:
                continue
            checked += 1
            np.testing.assert_allclose(box.displacement(xi, xj), want, atol=1e-12)
            # the image ny of j moves at v_j + ny U along x
            assert box.image_velocity_x(xi, xj) == pytest.approx(ny * RATE * LY)
    assert checked > 200


def test_kernel_geometry_matches_numpy():
    """The kernels' displacement, image velocity and wrap equal the NumPy Box's."""
    import taichi as ti

    from taichi_shear import space

    backend.init("cpu", "f64", 1)
    rng = np.random.default_rng(7)
    n, shift, speed = 500, -2.2, RATE * LY
    xi = rng.uniform(0, 1, (n, 3)) * (LX, LY, LZ)
    xj = rng.uniform(0, 1, (n, 3)) * (LX, LY, LZ)
    moved = xi + rng.uniform(-0.3, 0.3, (n, 3))  # positions one fold outside the cell
    v = rng.normal(size=(n, 3))
    out = np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3))

    @ti.kernel
    def geometry(a: ti.types.ndarray(), b: ti.types.ndarray(), m: ti.types.ndarray(),
                 vel: ti.types.ndarray(), d: ti.types.ndarray(), w: ti.types.ndarray(),
                 xw: ti.types.ndarray(), vw: ti.types.ndarray()):
        box = ti.Vector([LX, LY, LZ], dt=ti.f64)
        for i in range(n):
            p = ti.Vector([a[i, 0], a[i, 1], a[i, 2]], dt=ti.f64)
            q = ti.Vector([b[i, 0], b[i, 1], b[i, 2]], dt=ti.f64)
            dd = space.displacement(p, q, box, shift, True, True)
            w[i] = space.image_velocity_x(p[1], q[1], box, speed, True)
            x1 = ti.Vector([m[i, 0], m[i, 1], m[i, 2]], dt=ti.f64)
            v1 = ti.Vector([vel[i, 0], vel[i, 1], vel[i, 2]], dt=ti.f64)
            x2, v2 = space.wrap_position(x1, v1, box, shift, speed, True, True)
            for k in ti.static(range(3)):
                d[i, k], xw[i, k], vw[i, k] = dd[k], x2[k], v2[k]

    geometry(xi, xj, moved, v, *out)
    box = Box((LX, LY, LZ), 0.0, True, RATE, shift)
    np.testing.assert_allclose(out[0], box.displacement(xi, xj), atol=1e-12)
    np.testing.assert_allclose(out[1], box.image_velocity_x(xi, xj), atol=1e-12)
    xw, vw = box.wrap(moved, v)
    np.testing.assert_allclose(out[2], xw, atol=1e-12)
    np.testing.assert_allclose(out[3], vw, atol=1e-12)
    # a wrap keeps the deviation from the imposed profile u = rate (y - Ly/2)
    dev0 = v[:, 0] - RATE * (moved[:, 1] - LY / 2)
    np.testing.assert_allclose(vw[:, 0] - RATE * (xw[:, 1] - LY / 2), dev0, atol=1e-12)


SHEAR = {"kind": "simple_shear", "n": 300, "phi": 0.3, "shear_rate": 2.0, "init_fluct": 0.5,
         "seed": 2}


def test_list_stays_exact_as_the_images_slide():
    """After every 4000 steps (the images slide about a box length each time, 5.8 in all) the listed
    pairs hold every contact of the brute-force search with the box's current offset, and a
    fresh build lists exactly the brute-force pairs within the list radius."""
    sim = make_sim(SHEAR, {"e": 0.7}, {"steps_per_launch": 700})
    eng, sc = sim.engine, sim.scene
    r_list = 1.0 + sim.params.list_skin()
    seen = 0
    for _ in range(6):
        sim.run(4000)
        box = eng.space_at(sim.step)
        x = eng.positions()
        contacts = {p for p in brute_force_pairs(x, sc.n_flow, sc.box, 1.0, True, box.shift)
                    if p[1] > p[0]}
        i, j = eng.listed_pairs()
        assert contacts <= set(zip(i.tolist(), j.tolist()))
        seen += len(contacts)
        eng.rebuild()
        i, j = eng.listed_pairs()
        near = {p for p in brute_force_pairs(x, sc.n_flow, sc.box, r_list, True, box.shift)
                if p[1] > p[0]}
        assert set(zip(i.tolist(), j.tolist())) == near
    assert seen > 20  # contacts were there to miss
    slid = sc.shear_rate * sc.box[1] * sim.time / sc.box[0]
    assert slid > 5.0


def test_peculiar_momentum_is_conserved():
    """Forces conserve sum v; the drift moves spheres along the imposed profile and a wrap
    keeps v - u(y): so sum (v_x - rate (y - L/2)), sum v_y and sum v_z stay at 0 (the start's
    noise has zero mean) to rounding, while sum v_x itself jumps at every wrap."""
    sim = make_sim(SHEAR, {"e": 0.7}, {})
    for _ in range(4):
        sim.run(2000)
        x, v = sim.flowing()
        w = v[:, 0] - sim.scene.shear_rate * (x[:, 1] - 0.5 * sim.scene.box[1])
        # rounding: ~N sqrt(steps) ulps of velocities ~ U = 12 V
        assert abs(w.sum()) < 1e-8 and abs(v[:, 1].sum()) < 1e-10 and abs(v[:, 2].sum()) < 1e-10


MODES = r"""
import json, sys
import numpy as np
from taichi_shear import backend
from taichi_shear.params import Params
from taichi_shear.simulation import Simulation
_init = backend.init
backend.init = lambda arch, precision, threads: _init(arch, precision, 2)
out = {}
for name, mode, threads in (("serial", "serial", 1), ("parallel", "parallel", 1),
                            ("team", "serial", 2)):
    p = Params.from_dict({"scene": SHEAR_SCENE, "contact": {"e": 0.7},
                          "run": {"mode": mode, "threads": threads, "progress": False,
                                  "steps_per_launch": 700, "team_watch": False}}).validate()
    sim = Simulation(p)
    sim.run(6000)
    out[name] = sim.engine.positions().tolist(), sim.engine.velocities().tolist(), sim.team
print(json.dumps(out))
""".replace("SHEAR_SCENE", repr(SHEAR))


@pytest.mark.slow
def test_serial_parallel_and_team_agree():
    """The sliding box runs in every mode: parallel loops bit-identical to the serial mode, a
    team of two equal to one thread to rounding (its force sums are added in another order)."""
    r = subprocess.run([sys.executable, "-c", MODES], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    xs, vs = (np.array(a) for a in res["serial"][:2])
    xp, vp = (np.array(a) for a in res["parallel"][:2])
    xt, vt = (np.array(a) for a in res["team"][:2])
    assert res["team"][2] == 2
    assert np.array_equal(xs, xp) and np.array_equal(vs, vp)
    np.testing.assert_allclose(xt, xs, atol=1e-9)
    np.testing.assert_allclose(vt, vs, atol=1e-7)


RUN = {"series_every": 250, "profile_every": 1000, "sample_from": 0.25,
       "checkpoint_every": 1000}


def test_resumed_simple_shear_run_is_bit_identical(tmp_path):
    def params(out, steps, **run):
        return make_params(SHEAR, {"e": 0.7}, {**RUN, "steps": steps, "out": str(out),
                                               **run}).validate()

    run_job(params(tmp_path / "whole", 4000))
    run_job(params(tmp_path / "split", 2000, sample_from=0.5))
    p = resume_params(str(tmp_path / "split"))
    p.run.steps = 4000
    resumed = run_job(p.validate(), resume=str(tmp_path / "split"))
    assert resumed["step"] == 4000
    a, _ = read_state(str(tmp_path / "whole" / "final_state.npz"))
    b, _ = read_state(str(tmp_path / "split" / "final_state.npz"))
    assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["v"], b["v"])
    ta, tb = (np.load(tmp_path / k / "timeseries.npz") for k in ("whole", "split"))
    for k in ("step", "T", "p", "s", "dissipation"):
        assert np.array_equal(ta[k], tb[k]), k


def test_steady_run_balances_energy_and_reports_homogeneous(tmp_path):
    """In steady simple shear the work of the shear stress, s rate, equals the dashpots'
    dissipation rate (the peculiar kinetic energy's balance with no flux divergence); the
    measured ratio is within 4 block errors of 1 (the block error includes the correlation
    of the samples; 4 sigma keeps a false failure below 1e-4).  The flow is homogeneous at
    nu = 0.4, e = 0.7 and the measured profile is the imposed one."""
    p = make_params({"kind": "simple_shear", "n": 600, "phi": 0.4, "shear_rate": 1.8,
                     "init_fluct": 1.0, "seed": 3}, {"e": 0.7},
                    {"steps": 120000, "series_every": 500, "profile_every": 2000,
                     "sample_from": 0.25, "out": str(tmp_path / "r")}).validate()
    m = run_job(p)["measurements"]
    assert abs(m["energy_balance"] - 1.0) < 4 * m["energy_balance_err"]
    assert m["energy_balance_err"] < 0.1  # resolved well enough to mean something
    assert m["homogeneous"], m["inhomogeneity"]
    assert m["velocity_departure"] < 0.05
    # the collision-frequency and pressure estimates of g0 are the same Enskog g0
    assert m["g0_collisions"] == pytest.approx(m["g0_pressure"], rel=0.1)


def test_bad_shear_rate_and_volume_fraction_are_refused_before_any_work():
    p = make_params({"kind": "simple_shear", "n": 500, "phi": 0.3, "shear_rate": 500.0}, {}, {})
    with pytest.raises(ParameterError, match=r"scene.shear_rate = 500 .* allowed: \(0, "):
        p.validate()
    p = make_params({"kind": "simple_shear", "n": 500, "phi": 0.7}, {}, {})
    with pytest.raises(ParameterError, match=r"scene.phi = 0.7 is outside the allowed range "
                                             r"\(0, 0.68\]"):
        p.validate()
    p = make_params({"kind": "simple_shear", "n": 70, "phi": 0.65}, {}, {})
    with pytest.raises(ParameterError, match="scene.phi = 0.65 is above what the placer"):
        p.validate()
    p = make_params({"kind": "simple_shear", "n": 500, "psi": 1.0}, {}, {})
    with pytest.raises(ParameterError, match="scene.psi .* not of 'simple_shear'"):
        p.validate()


def test_shift_is_folded_and_matches_the_kernel_formula():
    speed_dt, lx = 0.0123, 7.0
    for step in (0, 1, 999, 10**6, 10**9):
        s = sliding_shift(speed_dt, lx, step)
        assert -lx / 2 <= s <= lx / 2
        assert (speed_dt * step - s) / lx == pytest.approx(round((speed_dt * step - s) / lx))


@pytest.mark.slow
def test_dilute_quasi_elastic_limit_matches_kinetic_theory(tmp_path):
    """nu = 0.05, e = 0.98: T/u'^2, p/u'^2 and s/p against the kinetic theory of Table I at
    L = 1 (ekt.simple_shear; at this density every g0 is within 0.2 % of Carnahan-Starling).
    The theory is the Navier-Stokes order of the Chapman-Enskog expansion; its neglected
    Burnett terms are of order a*^2, a* = u' / (collision frequency) ~ 0.12 here, i.e. a few
    per cent: 5 % on the two well-resolved ratios (block errors 0.3 % and 1.5 %), and on s/p
    (block error ~10 %: the stress is almost all kinetic and noisy) 5 % plus 3 block errors.
    The shear rate puts EKT's temperature at 1 V^2 and the run starts there; T's relaxation
    time 1/((1 - e^2) f) is ~35 d/V, and the 54 d/V averaged (after 18) showed no drift when
    this test was written (the run's eighths within 1.5 % of each other)."""
    from ekt.simple_shear import simple_shear

    th = simple_shear(0.05, 0.98)
    rate = 1.0 / float(th["T_over_du2"]) ** 0.5
    p = make_params({"kind": "simple_shear", "n": 500, "phi": 0.05, "shear_rate": rate,
                     "init_fluct": 1.0, "seed": 1}, {"e": 0.98},
                    {"steps": 600000, "series_every": 1000, "profile_every": 10000,
                     "sample_from": 0.25, "out": str(tmp_path / "r")}).validate()
    m = run_job(p)["measurements"]
    assert m["T_over_du2"] == pytest.approx(float(th["T_over_du2"]), rel=0.05)
    assert m["p_over_du2"] == pytest.approx(float(th["p_over_du2"]), rel=0.05)
    assert abs(m["s_over_p"] - float(th["s_over_p"])) < (0.05 * float(th["s_over_p"])
                                                         + 3 * m["s_over_p_err"])
    assert m["s_over_p_err"] < 0.2 * m["s_over_p"]


def test_until_steady_waits_for_both_temperature_and_pressure(tmp_path):
    """With run.until_steady a simple-shear run is called steady only when both T and p meet
    the criterion over the window (a start at 25x the steady temperature must cool first),
    then averages run.average_steps more."""
    p = make_params({"kind": "simple_shear", "n": 300, "phi": 0.3, "shear_rate": 1.6,
                     "init_fluct": 5.0, "seed": 4}, {"e": 0.7},
                    {"steps": 200000, "until_steady": True, "steady_window": 3.0,
                     "average_steps": 20000, "series_every": 250, "profile_every": 1000,
                     "out": str(tmp_path / "r")}).validate()
    summary = run_job(p)
    m = summary["measurements"]
    z = np.load(tmp_path / "r" / "timeseries.npz")
    assert m["steady_step"] is not None and m["steady_step"] > 0
    k = int(np.searchsorted(z["step"], m["steady_step"]))
    assert z["T"][0] > 5 * z["T"][k]  # it had cooled from the hot start before
    assert summary["step"] == m["average_from_step"] + 20000


def test_pair_distances_near_contact_match_a_brute_force_count():
    """The k-d tree over the spheres and their sliding y images counts, shell by shell, the same
    ordered pairs as the brute-force minimum image of space.Box."""
    from taichi_shear import measure as M

    rng = np.random.default_rng(9)
    box = Box((LX, LY, LZ), 0.0, True, RATE, -2.7)
    x = rng.uniform(0, 1, (400, 3)) * (LX, LY, LZ)
    edges = np.linspace(0.6, 1.5, 7)
    d = box.displacement(x[:, None, :], x[None, :, :])
    r = np.sqrt(np.einsum("ijk,ijk->ij", d, d))[~np.eye(len(x), dtype=bool)]
    want = np.histogram(r, bins=edges)[0]
    assert want.sum() > 100
    np.testing.assert_array_equal(M.pair_distance_counts(x, box, edges), want)


def test_contact_value_recovers_an_exponential_pair_distribution():
    """Shell counts made from g(r) = 7 exp(-20 (r - 1)) (ideal-gas counts times g) give back
    g(1+) = 7 to rounding: the fit is exact for the form it assumes."""
    from taichi_shear import measure as M
    from taichi_shear.homogeneous import G_EDGES, G_FIT_BINS

    n, volume = 1000, 2000.0
    shell = 4.0 / 3.0 * np.pi * (G_EDGES[1:] ** 3 - G_EDGES[:-1] ** 3)
    r = 0.5 * (G_EDGES[1:] + G_EDGES[:-1])
    counts = n * (n / volume) * shell * 7.0 * np.exp(-20.0 * (r - 1.0))
    assert M.contact_value(G_EDGES, counts, n, volume, G_FIT_BINS) == pytest.approx(7.0, rel=1e-9)
