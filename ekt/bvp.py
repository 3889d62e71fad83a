"""The plane-shear boundary-value problem of EKT (Vescovi et al. 2014, Eqs. 8-11).

Unknowns: the mean velocity u, volume fraction nu, fluctuating-energy flux Q and partial mass
hold-up m (m' = nu), with the pressure p and shear stress s as parameters.  T is algebraic,
T = p / f1(nu).  With Eq. (5) and p' = 0, Eq. (9) reads nu' = Q / (T^(3/2) (f4 f1'/f1 - f5));
Eq. (8) u' = (s/p) (f1/f2) T^(1/2); Eq. (10) Q' = p T^(1/2) [(f1/f2)(s/p)^2 - f3/(L f1)],
L = max(1, L* (s/p) f1/f2) (Eq. 6 with u'/T^(1/2) = (s/p) f1/f2).

Boundary conditions: m(0) = 0, m(H) = nu_mean H, u(0) = u_w, u(H) = 1 - u_w, Q(0) = Q_w,
Q(H) = -Q_w (the wall values from :mod:`ekt.boundary`).  On half the gap (symmetry):
u(H/2) = 1/2, Q(H/2) = 0, m(H/2) = nu_mean H / 2.

How it is made robust, without hand tuning:

* scaled unknowns: Q / (p0 T0^(1/2)) and the parameters as ln(p/p0), ln(s/s0), where p0, s0, T0
  come from the simple-shear solution at nu_mean with u' = 1/H;
* the start is that simple-shear solution, which is exact for neutral walls;
* continuation in the strength lam of the wall conditions (u_w -> lam u_w, Q_w -> lam Q_w) from
  lam = 0 to 1, with adaptive steps, then, if that fails, continuation in e from e = 0.9;
* nu is kept below random close packing when the closures are evaluated (clipped to
  [NU_MIN, NU_RCP - NU_GAP]); a converged profile that touches the clip is rejected;
* an optional smooth form of the max() in L (``smooth`` = its width).

A failure returns a result with ``success = False`` and a message; a returned profile is checked
(solver status, residuals, boundary conditions, mass, nu range) before it is called a success.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from scipy.integrate import solve_bvp

from .boundary import WallCondition
from .closures import NU_RCP, l_star_of, smooth_max1, table1
from .simple_shear import simple_shear

NU_MIN = 1e-3
NU_GAP = 2e-3
"""nu is clipped to [NU_MIN, NU_RCP - NU_GAP] inside the closures (the pole of g0 at NU_RCP)."""
E_START = 0.9
"""Restitution from which the e-continuation starts when a direct solve fails."""


class Status(IntEnum):
    """Why a solve ended (``EKTResult.status``); :data:`MESSAGES` gives each its text, and
    ``EKTResult.message`` adds the particulars (scipy's own reason where it failed)."""

    CONVERGED = 0
    NOT_CONVERGED = 1      # solve_bvp (and every continuation) failed
    CLIPPED = 2            # the profile reached the volume-fraction clip
    BOUNDARY = 3           # a returned profile misses its boundary conditions
    BAD_PRESSURE = 4       # non-positive or non-finite pressure


MESSAGES = {
    Status.CONVERGED: "converged",
    Status.NOT_CONVERGED: "the boundary-value solver did not converge",
    Status.CLIPPED: "the volume fraction reached the clip below random close packing",
    Status.BOUNDARY: "the boundary conditions are not met",
    Status.BAD_PRESSURE: "the pressure is not positive",
}


@dataclass
class EKTResult:
    """Profiles across the full gap and the constant stresses of one plane-shear solution.

    y (d), nu, u (V), T (V^2), Q (rho_p V^3); p, s (rho_p V^2); u_w: slip at the resting wall,
    Q_w: energy flux from it; success, status (a :class:`Status`) and message as in scipy's
    solvers; residual: solve_bvp's largest rms residual; steps: solves tried; extra: plain data
    (floats, strings) only.  The solver's spline is kept privately for warm starts (``guess``)
    and for :meth:`ode_residual`."""

    y: np.ndarray
    nu: np.ndarray
    u: np.ndarray
    T: np.ndarray
    Q: np.ndarray
    p: float
    s: float
    u_w: float
    Q_w: float
    success: bool
    status: int
    message: str
    e: float
    psi: float
    nu_mean: float
    H: float
    bc: str
    g0: str
    half: bool
    residual: float = np.nan
    steps: int = 0
    extra: dict = field(default_factory=dict)
    _sol: object = field(default=None, repr=False, compare=False)
    _problem: object = field(default=None, repr=False, compare=False)

    @property
    def s_over_p(self) -> float:
        return self.s / self.p

    def ode_residual(self, points: int = 1000) -> float:
        """Largest |y' - f(y)| of the returned spline at ``points`` points, relative to the
        solution's scale: an independent check of the equations the solver claims to solve
        (nan for a failed solve)."""
        if self._sol is None:
            return float("nan")
        sol, prob = self._sol, self._problem
        x = np.linspace(0, prob.length, points)
        d = sol.sol(x, 1)
        f = prob.rhs(x, sol.sol(x), sol.p)
        scale = np.abs(sol.y).max(axis=1, keepdims=True) / prob.length + 1e-12
        return float(np.max(np.abs(d - f) / scale))


class _Problem:
    """Right-hand side and boundary residuals in scaled unknowns."""

    def __init__(self, e, psi, nu_mean, H, wall: WallCondition, g0, smooth, half):
        self.e, self.psi, self.nu_mean, self.H = e, psi, nu_mean, H
        self.wall, self.g0, self.smooth, self.half = wall, g0, smooth, half
        self.length = H / 2.0 if half else H
        du = 1.0 / H
        ss = simple_shear(nu_mean, e, g0, smooth)
        self.p0 = float(ss["p_over_du2"] * du**2)
        self.s0 = float(ss["s_over_du2"] * du**2)
        self.T0 = float(ss["T_over_du2"] * du**2)
        self.q_scale = self.p0 * np.sqrt(self.T0)
        self.lam = 1.0

    def stresses(self, P):
        return self.p0 * np.exp(P[0]), self.s0 * np.exp(P[1])

    def closures(self, nu):
        nu = np.clip(nu, NU_MIN, NU_RCP - NU_GAP)
        return nu, table1(nu, self.e, self.g0)

    def rhs(self, x, Y, P):
        _, nu, q, _ = Y
        p, s = self.stresses(P)
        nu_c, t = self.closures(nu)
        T = p / t["f1"]
        sq = np.sqrt(T)
        sp = s / p
        L = smooth_max1(l_star_of(t, self.e) * sp * t["f1"] / t["f2"], self.smooth)
        du = sp * t["f1"] / t["f2"] * sq
        dnu = q * self.q_scale / (T * sq * (t["f4"] * t["df1"] / t["f1"] - t["f5"]))
        dq = p * sq * ((t["f1"] / t["f2"]) * sp**2 - t["f3"] / (L * t["f1"])) / self.q_scale
        return np.vstack([du, dnu, dq, nu])

    def wall_values(self, nu0, p, s):
        """(u_w, Q_w) at a wall whose volume fraction is nu0, scaled by the strength lam."""
        nu_c, t = self.closures(np.array([nu0]))
        T0 = p / t["f1"][0]
        u_w = float(np.ravel(self.wall.slip(nu_c, T0, s, p, self.e, self.psi, self.g0))[0])
        Q_w = float(np.ravel(self.wall.flux(nu_c, T0, s, p, u_w, self.e, self.psi))[0])
        return self.lam * u_w, self.lam * Q_w

    def bc(self, ya, yb, P):
        p, s = self.stresses(P)
        u_w, Q_w = self.wall_values(ya[1], p, s)
        res = [ya[3], ya[0] - u_w, ya[2] - Q_w / self.q_scale]
        if self.half:
            res += [yb[3] - self.nu_mean * self.length, yb[0] - 0.5, yb[2]]
        else:
            u_wt, Q_wt = self.wall_values(yb[1], p, s)
            res += [yb[3] - self.nu_mean * self.length, yb[0] - (1.0 - u_wt),
                    yb[2] + Q_wt / self.q_scale]
        return np.array(res)

    def uniform_guess(self, n):
        x = np.linspace(0.0, self.length, n)
        Y = np.vstack([x / self.H, np.full(n, self.nu_mean), np.zeros(n), self.nu_mean * x])
        return x, Y, np.zeros(2)


def _solve_once(prob: _Problem, x, Y, P, tol, max_nodes):
    try:
        with np.errstate(all="ignore"):  # trial Newton steps may overflow; they are rejected
            return solve_bvp(prob.rhs, prob.bc, x, Y, p=P, tol=tol, max_nodes=max_nodes)
    except (ValueError, FloatingPointError, np.linalg.LinAlgError, ZeroDivisionError):
        return None


def _continue_lambda(prob: _Problem, x, Y, P, tol, max_nodes, lam_from=0.0, max_steps=60):
    """Raise the wall strength from lam_from to 1; returns (solution or None, steps taken).
    scipy's reason for the last failed solve is kept in ``prob.last_failure``."""
    lam, step, steps, sol = lam_from, 0.25, 0, None
    if lam_from >= 1.0:
        prob.lam = 1.0
        sol = _solve_once(prob, x, Y, P, tol, max_nodes)
        _note_failure(prob, sol)
        return (sol if sol is not None and sol.success else None), 1
    while lam < 1.0 and steps < max_steps:
        trial = min(1.0, lam + step)
        prob.lam = trial
        cand = _solve_once(prob, x, Y, P, tol, max_nodes)
        steps += 1
        if cand is not None and cand.success:
            sol, lam = cand, trial
            x, Y, P = cand.x, cand.y, cand.p
            step = min(0.5, step * 1.5)
        else:
            _note_failure(prob, cand)
            step *= 0.5
            if step < 1e-3:
                return None, steps
    return (sol if lam >= 1.0 else None), steps


def _note_failure(prob: _Problem, cand) -> None:
    if cand is None:
        prob.last_failure = "solve_bvp raised an error (overflow or a singular Jacobian)"
    elif not cand.success:
        prob.last_failure = f"solve_bvp: {cand.message}"


def _check(prob: _Problem, sol, tol) -> tuple[Status, str, float]:
    """Is this a solution we can hand out?  (status, message, residual)."""
    if sol is None or not sol.success:
        why = getattr(prob, "last_failure", None) or (sol.message if sol is not None else
                                                      "no solve succeeded")
        return Status.NOT_CONVERGED, f"{MESSAGES[Status.NOT_CONVERGED]} ({why})", np.nan
    resid = float(np.max(sol.rms_residuals))
    nu = sol.y[1]
    if np.any(nu <= NU_MIN) or np.any(nu >= NU_RCP - NU_GAP):
        return (Status.CLIPPED, f"{MESSAGES[Status.CLIPPED]} [{NU_MIN}, {NU_RCP - NU_GAP}]",
                resid)
    bc = prob.bc(sol.y[:, 0], sol.y[:, -1], sol.p)
    if np.max(np.abs(bc)) > 1e-6:
        return (Status.BOUNDARY, f"{MESSAGES[Status.BOUNDARY]} (max residual "
                f"{np.max(np.abs(bc)):.2g})", resid)
    p, _ = prob.stresses(sol.p)
    if not np.isfinite(p) or p <= 0:
        return Status.BAD_PRESSURE, MESSAGES[Status.BAD_PRESSURE], resid
    return Status.CONVERGED, MESSAGES[Status.CONVERGED], resid


def _result(prob: _Problem, sol, status: Status, msg, resid, steps, n_out=201) -> EKTResult:
    ok = status == Status.CONVERGED
    H = prob.H
    common = dict(e=prob.e, psi=prob.psi, nu_mean=prob.nu_mean, H=H, bc=prob.wall.kind,
                  g0=prob.g0, half=prob.half, residual=resid, steps=steps)
    if sol is None:
        empty = np.full(n_out, np.nan)
        return EKTResult(np.linspace(0, H, n_out), empty, empty, empty, empty, np.nan, np.nan,
                         np.nan, np.nan, False, status, msg, **common)
    p, s = prob.stresses(sol.p)
    if prob.half:
        yh = np.linspace(0.0, H / 2.0, (n_out + 1) // 2)
        Yh = sol.sol(yh)
        y = np.concatenate([yh, H - yh[-2::-1]])
        Y = np.hstack([Yh, np.vstack([1.0 - Yh[0, -2::-1], Yh[1, -2::-1], -Yh[2, -2::-1],
                                      prob.nu_mean * H - Yh[3, -2::-1]])])
    else:
        y = np.linspace(0.0, H, n_out)
        Y = sol.sol(y)
    nu = Y[1]
    _, t = prob.closures(nu)
    T = p / t["f1"]
    u_w, Q_w = prob.wall_values(sol.y[1, 0], p, s)
    return EKTResult(y, nu, Y[0], T, Y[2] * prob.q_scale, float(p), float(s), u_w, Q_w, ok,
                     status, msg, **common, _sol=sol, _problem=prob)


def solve(e: float, psi: float, nu_mean: float, H: float = 18.0, bc: str = "richman",
          g0: str = "paper", half: bool = False, smooth: float = 0.0, a: float = 7.3,
          b: float = 8.6, tol: float = 1e-6, nodes: int = 101, max_nodes: int = 20000,
          guess: EKTResult | None = None) -> EKTResult:
    """Solve the plane-shear problem for one case.

    e: restitution in (0, 1); psi: bumpiness (rad); nu_mean: mean volume fraction; H: gap (d);
    bc: "richman", "corrected" or "neutral"; g0: "paper", "cs" or "torquato"; half: solve on
    half the gap using the symmetry; smooth: width of the smooth max in L (0: the exact max);
    a, b: the coefficients of Eq. (26); guess: a previous result to start from.
    """
    if not 0.0 < e < 1.0:
        raise ValueError(f"e = {e} is outside the allowed range (0, 1)")
    if not 0.0 < psi < np.pi / 2:
        raise ValueError(f"psi = {psi} is outside the allowed range (0, pi/2)")
    if not 0.0 < nu_mean < NU_RCP - NU_GAP:
        raise ValueError(f"nu_mean = {nu_mean} is outside the allowed range (0, {NU_RCP - NU_GAP})")
    for name, value in (("e", e), ("psi", psi), ("nu_mean", nu_mean), ("H", H)):
        if not np.isfinite(value):
            raise ValueError(f"{name} = {value} must be a finite number")
    if H <= 0:
        raise ValueError(f"H = {H} is outside the allowed range (0, inf) d")
    wall = WallCondition(bc, a, b)
    prob = _Problem(e, psi, nu_mean, H, wall, g0, smooth, half)
    sol, steps = None, 0
    if guess is not None and guess.success and guess._sol is not None and guess.half == half \
            and guess.H == H:
        g = guess._sol
        gp = guess._problem
        P = np.array([np.log(guess.p / prob.p0), np.log(guess.s / prob.s0)])
        Y = g.y.copy()
        Y[2] *= gp.q_scale / prob.q_scale
        sol, steps = _continue_lambda(prob, g.x, Y, P, tol, max_nodes, lam_from=1.0)
    if sol is None:
        x, Y, P = prob.uniform_guess(nodes)
        sol, k = _continue_lambda(prob, x, Y, P, tol, max_nodes)
        steps += k
    if sol is None and abs(e - E_START) > 1e-12:
        first_failure = getattr(prob, "last_failure", None)
        sol, k = _continue_e(e, psi, nu_mean, H, wall, g0, smooth, half, tol, nodes, max_nodes,
                             prob)
        steps += k
        if sol is None and first_failure:
            prob.last_failure = first_failure + "; the continuation in e failed too"
    prob.lam = 1.0  # every path above ends at full-strength wall conditions
    status, msg, resid = _check(prob, sol, tol)
    return _result(prob, sol, status, msg, resid, steps)


def _continue_e(e, psi, nu_mean, H, wall, g0, smooth, half, tol, nodes, max_nodes, target,
                max_steps: int = 200):
    """Solve at E_START, then walk e to the target, each solve starting from the last.
    Returns (solution at exactly e, steps), or (None, steps) if it did not get there: a
    solution for another e is never handed back."""
    prob = _Problem(E_START, psi, nu_mean, H, wall, g0, smooth, half)
    x, Y, P = prob.uniform_guess(nodes)
    sol, steps = _continue_lambda(prob, x, Y, P, tol, max_nodes)
    if sol is None:
        return None, steps
    cur, de = E_START, 0.05
    while abs(cur - e) > 1e-12 and steps < max_steps:
        trial = cur + np.sign(e - cur) * min(de, abs(e - cur))
        nxt = _Problem(trial, psi, nu_mean, H, wall, g0, smooth, half)
        Yt = sol.y.copy()
        Yt[2] *= prob.q_scale / nxt.q_scale
        Pt = np.array([np.log(prob.p0 * np.exp(sol.p[0]) / nxt.p0),
                       np.log(prob.s0 * np.exp(sol.p[1]) / nxt.s0)])
        cand = _solve_once(nxt, sol.x, Yt, Pt, tol, max_nodes)
        steps += 1
        if cand is not None and cand.success:
            sol, prob, cur = cand, nxt, trial
            de = min(0.1, de * 1.5)
        else:
            de *= 0.5
            if de < 1e-3:
                return None, steps
    if abs(cur - e) > 1e-12:
        return None, steps  # ran out of steps short of e
    return sol, steps


def sweep_e(es, psi: float, nu_mean: float, **kwargs) -> list[EKTResult]:
    """Solve for each e in ``es`` in turn, each starting from the previous solution."""
    out, prev = [], None
    for e in es:
        r = solve(e, psi, nu_mean, guess=prev, **kwargs)
        out.append(r)
        prev = r if r.success else prev
    return out
