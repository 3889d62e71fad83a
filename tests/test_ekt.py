"""EKT: closures against independent values, derivatives against finite differences, and the
boundary-value solver against the uniform simple-shear solution, symmetry and its own ODEs."""

import math
import os

import numpy as np
import pytest

from ekt import (
    NU_RCP,
    g0_cs,
    g0_paper,
    g0_torquato,
    l_star,
    radial_distribution,
    simple_shear,
    solve,
    sweep_e,
    table1,
)
from ekt.boundary import WallCondition, h_coefficient
from ekt.bvp import _Problem

NUS = np.array([0.05, 0.2, 0.35, 0.45, 0.5, 0.55, 0.6])


def test_g0_hand_values():
    # Carnahan-Starling at 0.3: (2 - 0.3) / (2 0.7^3)
    assert g0_cs(0.3)[0] == pytest.approx(1.7 / (2 * 0.343), rel=1e-14)
    # Torquato above freezing: g0_CS(0.49) (0.636 - 0.49) / (0.636 - 0.55)
    gf = 1.51 / (2 * 0.51**3)
    assert g0_torquato(0.55)[0] == pytest.approx(gf * 0.146 / 0.086, rel=1e-14)
    assert g0_torquato(0.3)[0] == g0_cs(0.3)[0]
    # the paper's g0 is CS below nu_m = 0.4 and continuous with a continuous slope at nu_m
    assert g0_paper(0.39)[0] == g0_cs(0.39)[0]
    lo, hi = g0_paper(0.4 - 1e-9), g0_paper(0.4 + 1e-9)
    assert lo[0] == pytest.approx(hi[0], rel=1e-7) and lo[1] == pytest.approx(hi[1], rel=1e-6)
    # the blend reaches the pure pole 2/(nu_rcp - nu) at nu_rcp
    nu = NU_RCP - 1e-6
    assert g0_paper(nu)[0] == pytest.approx(2 / (NU_RCP - nu), rel=1e-4)


@pytest.mark.parametrize("kind", ["paper", "cs", "torquato"])
def test_derivatives_against_finite_differences(kind):
    h = 1e-6
    for nu in NUS:
        if kind == "torquato" and abs(nu - 0.49) < 1e-3:
            continue
        g, dg = radial_distribution(nu, kind)
        fd = (radial_distribution(nu + h, kind)[0] - radial_distribution(nu - h, kind)[0]) / (2 * h)
        assert dg == pytest.approx(fd, rel=1e-6)
        for e in (0.5, 0.9):
            t = table1(nu, e, kind)
            fd1 = (table1(nu + h, e, kind)["f1"] - table1(nu - h, e, kind)["f1"]) / (2 * h)
            assert t["df1"] == pytest.approx(fd1, rel=1e-6)
            fdG = (table1(nu + h, e, kind)["G"] - table1(nu - h, e, kind)["G"]) / (2 * h)
            assert t["H"] == pytest.approx(fdG / t["G"], rel=1e-6)


def test_elastic_limit_matches_classical_dense_gas_transport():
    """At e = 1 Table I reduces to the classical dense-gas coefficients (Lun et al. 1984;
    Jenkins & Savage 1983), written here independently in terms of G = nu g0:
    p/T = nu (1 + 4G), viscosity (8/(5 sqrt pi)) nu G [1 + (pi/12)(1 + 5/(8G))^2],
    conductivity (4/sqrt pi) nu G [1 + (9 pi/32)(1 + 5/(12G))^2], no dissipation."""
    t = table1(NUS, 1.0, "cs")
    G = NUS * g0_cs(NUS)[0]
    np.testing.assert_allclose(t["f1"], NUS * (1 + 4 * G), rtol=1e-13)
    np.testing.assert_allclose(
        t["f2"], 8 / (5 * math.sqrt(math.pi)) * NUS * G * (1 + math.pi / 12 * (1 + 5 / (8 * G)) ** 2),
        rtol=1e-13)
    np.testing.assert_allclose(
        t["f4"], 4 / math.sqrt(math.pi) * NUS * G * (1 + 9 * math.pi / 32 * (1 + 5 / (12 * G)) ** 2),
        rtol=1e-13)
    assert np.all(t["f3"] == 0)
    assert np.allclose(t["N"], 0.0)  # N carries a factor (1 - e)


@pytest.mark.parametrize("e", [0.5, 0.7, 0.92])
def test_eq15_inverts_eq2(e):
    """g0 = (p/(nu T) - 1) / (2 nu (1 + e)) recovers g0 from p = f1 T."""
    for kind in ("paper", "torquato"):
        t = table1(NUS, e, kind)
        T = 0.01
        p = t["f1"] * T
        np.testing.assert_allclose((p / (NUS * T) - 1) / (2 * NUS * (1 + e)), t["g0"], rtol=1e-13)


def test_simple_shear_consistency():
    """Eqs. 22-25 agree with Eqs. 2, 3, 6 and 20 for the L they return."""
    for e in (0.5, 0.7, 0.9):
        ss = simple_shear(NUS, e)
        t = ss["table"]
        du = 1.0
        T = ss["T_over_du2"] * du**2
        s = t["f2"] * np.sqrt(T) * du
        p = t["f1"] * T
        np.testing.assert_allclose(s / p, ss["s_over_p"], rtol=1e-12)
        np.testing.assert_allclose(ss["s_over_du2"], s, rtol=1e-12)
        L20 = t["f3"] * T**1.5 / (s * du)  # Eq. (20)
        np.testing.assert_allclose(L20, ss["L"], rtol=1e-12)
        L6 = np.maximum(1.0, l_star(NUS, e) * du / np.sqrt(T))  # Eq. (6)
        np.testing.assert_allclose(L6, ss["L"], rtol=1e-12)
    assert np.any(simple_shear(NUS, 0.7)["L"] > 1) and np.any(simple_shear(NUS, 0.7)["L"] == 1)


def test_h_coefficient_reading_of_eq13():
    """h = (2/3)[1 + 5 F0 (1+B) sin^2 psi / (2 sqrt2 J0)] / c_psi + 5 F0 / (sqrt2 J0)."""
    nu0, e, psi = 0.3, 0.8, math.pi / 5
    t = table1(nu0, e)
    B = math.pi * (1 + 5 / (8 * t["G"])) / (12 * math.sqrt(2))
    c = 2 * (1 - math.cos(psi)) / math.sin(psi) ** 2
    want = (2 / 3) * (1 + 5 * t["F"] * (1 + B) * math.sin(psi) ** 2 / (2 * math.sqrt(2) * t["J"])) / c \
        + 5 * t["F"] / (math.sqrt(2) * t["J"])
    assert h_coefficient(nu0, e, psi) == pytest.approx(float(want), rel=1e-14)
    w = WallCondition("corrected")
    assert w.slip(nu0, 0.01, 0.3, 1.0, e, psi) == pytest.approx(
        float(want) * math.exp(7.3 - 8.6 * e) * 0.3 * 0.1, rel=1e-13)


@pytest.mark.parametrize("psi", [math.pi / 5, math.pi / 3])
@pytest.mark.parametrize("e", [0.5, 0.92])
def test_neutral_walls_give_the_uniform_simple_shear_solution(e, psi):
    r = solve(e, psi, 0.45, 18.0, bc="neutral")
    assert r.success
    ss = simple_shear(0.45, e)
    np.testing.assert_allclose(r.nu, 0.45, atol=1e-8)
    np.testing.assert_allclose(r.u, r.y / 18.0, atol=1e-8)
    np.testing.assert_allclose(r.T, ss["T_over_du2"] / 18.0**2, rtol=1e-8)
    assert r.s_over_p == pytest.approx(float(ss["s_over_p"]), rel=1e-8)
    assert np.abs(r.Q).max() < 1e-8 * r.p


def ode_residual(r):
    """Largest |y' - f(y)| of the returned spline (EKTResult.ode_residual)."""
    return r.ode_residual()


@pytest.mark.parametrize("bc", ["richman", "corrected"])
def test_full_gap_is_symmetric_and_agrees_with_half_gap(bc):
    full = solve(0.7, math.pi / 5, 0.45, 18.0, bc=bc)
    half = solve(0.7, math.pi / 5, 0.45, 18.0, bc=bc, half=True)
    assert full.success and half.success
    np.testing.assert_allclose(full.nu, full.nu[::-1], atol=1e-5)
    np.testing.assert_allclose(full.u + full.u[::-1], 1.0, atol=1e-5)
    np.testing.assert_allclose(full.Q, -full.Q[::-1], atol=1e-5 * np.abs(full.Q).max())
    assert half.p == pytest.approx(full.p, rel=1e-4) and half.s == pytest.approx(full.s, rel=1e-4)
    np.testing.assert_allclose(half.nu, full.nu, atol=1e-4)
    np.testing.assert_allclose(half.u, full.u, atol=1e-4)
    assert ode_residual(full) < 1e-3 and ode_residual(half) < 1e-3
    # the mean volume fraction is the one asked for
    assert np.trapezoid(full.nu, full.y) / 18.0 == pytest.approx(0.45, rel=1e-4)


GRID = [pytest.param(e, psi, nu, bc, marks=[pytest.mark.slow] if e == 0.5 and psi > 1 else [])
        for e in (0.5, 0.7, 0.98) for psi in (math.pi / 5, math.pi / 3)
        for nu in (0.3, 0.45, 0.55) for bc in ("richman", "corrected", "neutral")]
"""The hard-case grid; e = 0.5 at psi = pi/3 (its costliest solves, up to 16 s) is marked slow."""


@pytest.mark.parametrize("e, psi, nu, bc", GRID)
def test_converges_on_the_hard_case_grid(e, psi, nu, bc):
    r = solve(e, psi, nu, 18.0, bc=bc)
    assert r.success, r.message
    assert np.all(r.nu > 0) and np.all(r.nu < NU_RCP) and np.all(r.T > 0)
    assert ode_residual(r) < 1e-3
    assert 0 <= r.u_w < 0.5 and 0 < r.s_over_p < 1


def test_failure_is_reported_not_hidden():
    r = solve(0.7, math.pi / 5, 0.45, 18.0, bc="corrected", max_nodes=5)
    assert not r.success and r.message and np.all(np.isnan(r.nu))
    with pytest.raises(ValueError, match="nu_mean"):
        solve(0.7, math.pi / 5, 0.7)
    with pytest.raises(ValueError, match="e = 1.0"):
        solve(1.0, math.pi / 5, 0.45)


def test_sweep_of_e_and_stress_ratio_trends():
    es = [0.98, 0.92, 0.8, 0.7, 0.6, 0.5]
    small = sweep_e(es, math.pi / 5, 0.45, bc="corrected")
    large = sweep_e(es, math.pi / 3, 0.44, bc="neutral")
    assert all(r.success for r in small + large)
    sp_small = [r.s_over_p for r in small]
    sp_large = [r.s_over_p for r in large]
    # neutral walls: s/p decreases with e; Eq. (26) walls: a maximum inside the range
    assert np.all(np.diff(sp_large) > 0)  # e decreasing along the sweep
    k = int(np.argmax(sp_small))
    assert 0 < k < len(es) - 1
    # Eq. (26) gives a slip approaching perfect slip (0.5) at e = 0.5
    assert small[-1].u_w > 0.35


def test_ekt_imports_without_taichi():
    import subprocess
    import sys

    code = "import sys, ekt; ekt.solve(0.7, 0.6283, 0.45); sys.exit('taichi' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_the_dem_imports_no_solver():
    """A DEM run reads ekt's closures and writers, never its solver: SciPy's integrate (over a
    second of imports) is loaded only when a solve is asked for."""
    import subprocess
    import sys

    code = ("import sys, ekt, taichi_shear.cli, taichi_shear.params; "
            "sys.exit(10 * ('scipy.integrate' in sys.modules) + ('ekt.bvp' in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
    code = "import sys; from ekt import solve; sys.exit('scipy.integrate' not in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_problem_scales_are_the_simple_shear_ones():
    prob = _Problem(0.7, math.pi / 5, 0.45, 18.0, WallCondition("neutral"), "paper", 0.0, False)
    ss = simple_shear(0.45, 0.7)
    assert prob.T0 == pytest.approx(float(ss["T_over_du2"]) / 324)


def test_cli_writes_profiles_and_figure(tmp_path):
    import json
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "ekt", "--sweep", "0.7,0.92", "--psi", "pi/5",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = json.loads((tmp_path / "ekt_summary.json").read_text())
    assert [row["e"] for row in rows] == [0.92, 0.7] and all(row["success"] for row in rows)
    data = np.genfromtxt(tmp_path / "ekt_e0.7_corrected.csv", delimiter=",", names=True,
                         skip_header=1)
    assert len(data) == 201 and data["y"][-1] == pytest.approx(18.0)
    assert (tmp_path / "ekt_profiles.png").stat().st_size > 0
    where = tmp_path / "elsewhere"
    where.mkdir()
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    bad = subprocess.run([sys.executable, "-m", "ekt", "--e", "1.5"], capture_output=True,
                         text=True, timeout=300, cwd=where,
                         env={**os.environ, "PYTHONPATH": repo})
    assert bad.returncode == 2 and "(0, 1)" in bad.stderr
    assert not any(where.iterdir())  # refused before its output folder was made


def test_status_is_an_enum_with_messages_and_extra_holds_plain_data():
    from ekt.bvp import MESSAGES, Status

    ok = solve(0.7, math.pi / 5, 0.45, 18.0, bc="corrected")
    assert ok.status is Status.CONVERGED and ok.message == MESSAGES[Status.CONVERGED]
    assert all(isinstance(v, (int, float, str)) for v in ok.extra.values())
    bad = solve(0.7, math.pi / 5, 0.45, 18.0, bc="corrected", max_nodes=5)
    assert bad.status is Status.NOT_CONVERGED and not bad.success
    assert bad.message.startswith(MESSAGES[Status.NOT_CONVERGED])
    assert "solve_bvp" in bad.message  # scipy's own reason is kept
    assert math.isnan(bad.ode_residual())


@pytest.mark.parametrize("H", [float("nan"), float("inf"), -1.0, 0.0])
def test_a_gap_that_is_not_a_positive_number_is_refused(H):
    with pytest.raises(ValueError, match="H = "):
        solve(0.7, math.pi / 5, 0.45, H)


def test_the_e_continuation_never_hands_back_another_e():
    from ekt.boundary import WallCondition
    from ekt.bvp import _continue_e, _Problem

    wall = WallCondition("corrected", 7.3, 8.6)
    target = _Problem(0.5, math.pi / 5, 0.45, 18.0, wall, "paper", 0.0, False)
    sol, steps = _continue_e(0.5, math.pi / 5, 0.45, 18.0, wall, "paper", 0.0, False, 1e-6,
                             101, 20000, target, max_steps=3)
    assert sol is None and steps <= 3  # 0.9 -> 0.5 takes more than 3 steps: no solution
    sol, _ = _continue_e(0.5, math.pi / 5, 0.45, 18.0, wall, "paper", 0.0, False, 1e-6, 101,
                         20000, target)
    assert sol is not None and sol.success
