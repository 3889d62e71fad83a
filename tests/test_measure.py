"""Measurements against constructed cases with known answers."""

import math

import numpy as np
import pytest

from taichi_shear import measure as M


def square_layers(a, nx, nz, ys):
    """Spheres on a square lattice of spacing a in x-z, one layer at each height in ys."""
    i, k = np.meshgrid(np.arange(nx), np.arange(nz), indexing="ij")
    pts = [np.column_stack([(i.ravel() + 0.5) * a, np.full(i.size, y), (k.ravel() + 0.5) * a])
           for y in ys]
    return np.vstack(pts)


def test_volume_fraction_of_a_lattice_is_exact():
    a, nx, nz, h = 1.25, 8, 4, 6.0
    lx, lz = a * nx, a * nz
    x = square_layers(a, nx, nz, [0.5, 1.5, 2.5, 3.5, 4.5, 5.5])
    v = np.zeros_like(x)
    # slices of unit thickness aligned with the layers: each holds one whole layer
    sf = M.slice_fields(x, v, h, lx, lz, nslices=6)
    np.testing.assert_allclose(sf.nu, math.pi / 6 / a**2, rtol=1e-13)
    # 24 slices of 0.25: a sphere's slab from its centre to 0.25 above holds
    # pi (r^2 t - t^3/3) at t = 0.25, r = 0.5: pi (0.0625 - 0.005208) of volume
    sf = M.slice_fields(x, v, h, lx, lz, nslices=24)
    inner = math.pi * (0.25 * 0.25 - 0.25**3 / 3) / (a * a * 0.25)
    outer = (math.pi / 12 - math.pi * (0.25 * 0.25 - 0.25**3 / 3)) / (a * a * 0.25)
    np.testing.assert_allclose(sf.nu, np.tile([outer, inner, inner, outer], 6), rtol=1e-12)
    # volume is conserved for spheres straddling the slice edges too
    w = M.slab_volumes(np.array([0.1, 2.77, 5.9]), M.slice_edges(6.0, 7))
    np.testing.assert_allclose(w.sum(axis=1)[1], math.pi / 6, rtol=1e-13)
    assert w.sum(axis=1)[0] < math.pi / 6  # partly below y = 0


def test_temperature_of_a_constructed_velocity_field():
    a, nx, nz = 1.1, 10, 6
    x = square_layers(a, nx, nz, [0.5, 1.5])
    u0, c = 0.3, 0.2
    sign = np.where(np.arange(len(x)) % 2 == 0, 1.0, -1.0)
    v = np.zeros_like(x)
    v[:, 0] = u0 + c * sign
    v[:, 2] = 0.5 * c * sign[::-1]
    sf = M.slice_fields(x, v, 2.0, a * nx, a * nz, nslices=2)
    np.testing.assert_allclose(sf.u[:, 0], u0, rtol=1e-12)
    np.testing.assert_allclose(sf.T, (c**2 + (0.5 * c) ** 2) / 3, rtol=1e-12)
    assert M.mean_temperature(x, v, 2.0, 2) == pytest.approx((c**2 + 0.25 * c**2) / 3)
    # a uniform drift is not temperature
    assert M.mean_temperature(x, v + [5.0, -1.0, 2.0], 2.0, 2) == pytest.approx(
        (c**2 + 0.25 * c**2) / 3)


def test_stress_of_hand_built_configurations():
    lx = lz = 4.0
    h = 2.0
    kn, delta = 2e5, 1e-3
    # two spheres at rest, one above the other, overlapping by delta, inside one slab [0, 2]
    x_all = np.array([[2.0, 0.3 + 0.5 * delta, 2.0], [2.0, 1.3 - 0.5 * delta, 2.0]])
    v_all = np.zeros_like(x_all)
    contacts = M.contact_list(x_all, v_all, 2, (lx, 10.0, lz), False, kn, 10.0, 10.0)
    r, f, yi, yj = contacts
    assert len(r) == 1
    assert np.linalg.norm(f) == pytest.approx(kn * delta, rel=1e-6)
    sf = M.slice_fields(x_all, v_all, h, lx, lz, nslices=1, contacts=contacts)
    # one slab holds the whole branch vector: sigma_yy = r_y f_y / V, no shear, no kinetic part
    want = (1 - delta) * kn * delta / (lx * lz * h)
    assert sf.normal_stress[0] == pytest.approx(want, rel=1e-9)
    assert abs(sf.shear_stress[0]) < 1e-12 and np.all(sf.stress_kinetic == 0)
    # two free spheres in one slab moving at +-w along x: sigma_xx = 2 m w^2 / V, u = 0
    w = 0.3
    x2 = np.array([[1.0, 0.5, 1.0], [3.0, 0.5, 3.0]])
    v2 = np.array([[w, 0, 0], [-w, 0, 0]])
    sf = M.slice_fields(x2, v2, 1.0, lx, lz, nslices=1)
    assert sf.stress_kinetic[0, 0, 0] == pytest.approx(2 * (math.pi / 6) * w * w / (lx * lz))
    assert sf.u[0, 0] == pytest.approx(0.0)


def test_segment_fractions_split_a_branch_across_slices():
    edges = np.array([0.0, 1.0, 2.0])
    frac = M._segment_fractions(np.array([0.75]), np.array([1.5]), edges)
    np.testing.assert_allclose(frac, [[0.25 / 0.75, 0.5 / 0.75]])


def test_steady_state_detector():
    rng = np.random.default_rng(0)
    t = np.arange(400)
    relax = 1.0 + 4.0 * np.exp(-t / 30.0) + rng.normal(0, 0.02, t.size)
    k = M.steady_index(relax, window=50)
    assert k is not None and 100 < k < 250  # after the transient has decayed below 10 %
    haff = 1.0 / (1.0 + 0.1 * t) ** 2  # homogeneous cooling: never steady
    assert M.steady_index(haff, window=50) is None
    noisy = 1.0 + rng.normal(0, 0.2, t.size)
    assert M.steady_index(noisy, window=50) is None
    # a slow relaxation (8 % over a window) passes the 10 % band but not a 3 % drift bound
    slow = 1.0 - 0.08 * t / 50.0 * (t < 300) - 0.08 * 6 * (t >= 300) + rng.normal(0, 0.005, t.size)
    assert M.steady_index(slow, window=50) is not None and M.steady_index(slow, window=50) < 300
    k = M.steady_index(slow, window=50, drift=0.03)
    assert k is not None and k >= 300 + 25  # the drift has stopped for at least half a window
    # windows before ``first`` are skipped: the same answer when resumed from a later sample
    assert M.steady_index(slow, window=50, drift=0.03, first=310) == k


def test_steady_window_spanning_half_the_run_rejects_a_power_law():
    """T ~ t^-0.3 changes by 19 % over [t/2, t] at every t: a fixed window of 50 samples calls it
    steady once the decay is slow enough, a window of half the run never does; an exponential
    relaxation is still found, later (once the transient is out of the last half)."""
    t = np.arange(1, 4001, dtype=float)
    power = t ** -0.3
    assert M.steady_index(power, window=50, drift=0.03) is not None
    assert M.steady_index(power, window=50, drift=0.03, fraction=0.5) is None
    relax = 1.0 + 4.0 * np.exp(-t / 30.0)
    fixed = M.steady_index(relax, window=50, drift=0.03)
    grown = M.steady_index(relax, window=50, drift=0.03, fraction=0.5)
    assert fixed is not None and grown is not None and fixed < grown < 400


def test_block_average_counts_correlated_samples_once():
    rng = np.random.default_rng(1)
    n, phi = 20000, 0.95
    x = np.zeros(n)
    for i in range(1, n):  # AR(1): correlation time ~ 1/(1 - phi) = 20 samples
        x[i] = phi * x[i - 1] + rng.normal()
    mean, err = M.block_average(x, 20)
    naive = x.std(ddof=1) / math.sqrt(n)
    # the true standard error is naive * sqrt((1 + phi)/(1 - phi)) ~ 6.2 naive
    assert 4 * naive < err < 9 * naive
    plateau, _ = M.blocking_error(x)
    assert 4 * naive < plateau < 9 * naive
    iid = rng.normal(size=n)
    _, err_iid = M.block_average(iid, 20)
    assert 0.5 < err_iid / (iid.std(ddof=1) / math.sqrt(n)) < 1.6


def test_trapped_spheres_and_eq27():
    y = np.array([-0.3, 0.2, 5.0, 17.9, 18.4])
    mask = M.trapped_mask(y, 18.0, depth=0.0)
    assert list(mask) == [1, 0, 0, 0, 2]
    assert M.trapped_thickness_eq27(3132, 20.0, 10.0, 0.40, 0.44) == pytest.approx(
        3132 / 400 * (1 - 0.40 / 0.44))
    assert M.trapped_thickness_eq27(3132, 20.0, 10.0, 0.44, 0.44) == 0.0


def test_slip_velocity_extrapolates_the_outer_slices():
    y = np.array([0.5, 1.5, 2.5, 3.5])
    u = 0.1 + 0.2 * y  # linear: u(0) = 0.1, u(H = 4) = 0.9
    bottom, top = M.slip_velocities(y, u, 4.0)
    assert bottom == pytest.approx(0.1) and top == pytest.approx(0.1)


def test_kd_tree_and_engine_list_give_the_same_contacts():
    from conftest import make_sim

    sim = make_sim({"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "init": "linear",
                    "init_fluct": 0.2, "seed": 2}, {"e": 0.8})
    sim.run(2000)
    x, v = sim.engine.positions(), sim.engine.velocities()
    g = sim.params.contact.damping()
    a = M.contact_list(x, v, 412, sim.scene.box, False, 2e5, *g)
    b = M.contact_list(x, v, 412, sim.scene.box, False, 2e5, *g, pairs=sim.engine.listed_pairs())
    assert len(a[0]) >= 1 and len(a[0]) == len(b[0])
    order_a = np.lexsort((a[2], a[0][:, 0]))
    order_b = np.lexsort((b[2], b[0][:, 0]))
    np.testing.assert_allclose(a[1][order_a], b[1][order_b], rtol=1e-12)


@pytest.mark.slow
def test_measurements_of_saved_snapshots_equal_the_live_ones_and_observers_only_read():
    """Prepare / sample / conclude over Snapshots: fed the snapshots a run handed its live
    observer (which measures on the device), an unattached Measurements gives the same wall
    stresses and trapped counts exactly (the same wall sums, integer counts) and the same
    temperatures and profiles to rounding (sums in another order; its contacts come from a
    k-d tree).  And the run with its observers attached ends where the bare run ends, bit for
    bit."""
    from conftest import make_params

    from taichi_shear.observers import Measurements
    from taichi_shear.simulation import Simulation

    def params():
        return make_params({"n": 300, "lx": 8.0, "lz": 6.0, "h": 6.0, "seed": 2,
                            "init": "linear", "init_fluct": 0.1}, {"e": 0.8}, {}).validate()

    sim = Simulation(params())
    live = Measurements(sim, nslices=8, series_every=250, profile_every=500, average_from=1000)
    snaps = []
    sim.attach(250, lambda s: snaps.append(s.snapshot()))
    sim.advance(3000)
    offline = Measurements(None, nslices=8, series_every=250, profile_every=500,
                           average_from=1000, scene=sim.scene, contact=sim.params.contact)
    for snap in snaps:
        offline.sample(snap)
    a, b = live.results(), offline.results()
    assert a["samples"] == b["samples"] == 5  # steps 1000, 1500, ..., 3000
    for k in ("p_bottom", "s_top", "trapped_bottom"):
        np.testing.assert_array_equal(a["series"][k], b["series"][k])
    np.testing.assert_allclose(a["series"]["T"], b["series"]["T"], rtol=1e-12)
    for k in ("nu", "u", "T", "s", "sigma_yy"):
        np.testing.assert_allclose(a["profile"][k], b["profile"][k], rtol=1e-12, atol=1e-15)
    bare = Simulation(params())
    bare.advance(3000)
    np.testing.assert_array_equal(bare.engine.positions(), sim.engine.positions())
    np.testing.assert_array_equal(bare.wall_impulse()[0], sim.wall_impulse()[0])


def test_history_rows_are_window_means_of_the_profile_samples():
    """Each row of the profile history is the mean of the profile samples of its window (every
    profile_every steps, from the start whatever average_from says), its slips and core
    volume fraction are those of the row's own mean profile."""
    from conftest import make_params

    from taichi_shear.observers import Measurements, core_volume_fraction
    from taichi_shear.simulation import Simulation

    p = make_params({"n": 300, "lx": 8.0, "lz": 6.0, "h": 6.0, "seed": 2, "init": "linear",
                     "init_fluct": 0.1}, {"e": 0.8}, {}).validate()
    sim = Simulation(p)
    meas = Measurements(sim, nslices=8, series_every=250, profile_every=500, average_from=0,
                        history_every=1500)
    sim.advance(4500)
    h = meas.history_arrays()
    assert list(h["step"]) == [1500, 3000, 4500] and list(h["samples"]) == [3, 3, 3]
    steps = np.array(meas.profile_steps)  # 0, 500, ..., 4500: the average's own samples
    for j, end in enumerate(h["step"]):
        inside = (steps > end - 1500) & (steps <= end)
        for k in ("nu", "u", "s", "T"):
            want = np.mean(np.array(meas.profiles[k])[inside], axis=0)
            np.testing.assert_allclose(h[k][j], want, rtol=1e-12, atol=1e-15)
        slips = M.slip_velocities(h["y"], h["u"][j], 6.0, 1.0)
        assert (h["slip_bottom"][j], h["slip_top"][j]) == slips
        assert h["nu_core"][j] == core_volume_fraction(h["nu"][j])
    assert core_volume_fraction(np.array([0.1, 0.5, 0.2, 0.6]), share=0.5) == 0.55


def test_steady_criterion_rejects_a_drifting_slip_or_core():
    """The temperature alone is steady; a slip that keeps rising (or a core that keeps
    compacting) by more than its bound between the window's halves keeps the run unsteady,
    and the same history held still passes; too short a history is never judged steady."""
    from taichi_shear import scenes
    from taichi_shear.observers import Measurements
    from taichi_shear.params import ContactParams

    sc = scenes.shear_cell(300, np.pi / 5, lx=8.0, lz=6.0, h=6.0, seed=2)

    def measurements(slip_rise, nu_rise, rows=40):
        m = Measurements(None, nslices=4, series_every=100, profile_every=100,
                         history_every=1000, scene=sc, contact=ContactParams())
        steps = np.arange(1, rows * 10 + 1) * 100
        m.series["step"], m.series["T"] = list(steps), list(np.full(len(steps), 1e-3))
        for j in range(rows):
            frac = j / (rows - 1)
            m.history["step"].append(1000 * (j + 1))
            m.history["slip_bottom"].append(0.1 + slip_rise * frac)
            m.history["slip_top"].append(0.1)
            m.history["nu_core"].append(0.5 + nu_rise * frac)
            m.history["T"].append(np.full(4, 1e-3))
        return m

    def steady(m):
        return m.steady_step(1000, 0.1, 0.03, -1, 0.5, slip_drift=0.02, nu_drift=0.01)

    assert steady(measurements(0.0, 0.0)) is not None
    # a steady rise of r over the 40 rows: halves of h rows each differ by h r / 39, and the
    # shortest window judged has 3 rows a half
    assert steady(measurements(0.5, 0.0)) is None  # 3 x 0.5 / 39 = 0.038 > 0.02 always
    assert steady(measurements(0.06, 0.0)) is not None  # 10 x 0.06 / 39 = 0.015 <= 0.02
    assert steady(measurements(0.0, 0.3)) is None  # 3 x 0.3 / 39 = 0.023 > 0.01 always
    assert steady(measurements(0.0, 0.0, rows=5)) is None  # 2 rows a half: not judged
    d = measurements(0.1, 0.0).profile_drifts(20000, 40000)
    assert abs(d["slip_bottom"] - 0.1 * 10 / 39) < 1e-12 and d["nu_core"] == 0.0
