"""Shared by the figure scripts (examples/fig*.py): run or reuse the cases of the paper sweep,
read a finished run, solve EKT for it, and write CSV files.

A figure script names the sweep cases it needs; ``cases_for`` runs those not finished yet
(``taichi-shear sweep examples/paper/sweep.toml --only ...``: resumable, one per core) and
loads them.  ``--quick`` uses examples/paper/sweep_quick.toml instead: the same case names in a
small cell for a few d/V, which checks the pipeline in a minute but is far from the paper's
steady state.

Units: lengths in d, velocities in V, T in V^2, stresses in rho_p V^2 (docs/physics.md).
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass

import numpy as np

PAPER = os.path.dirname(os.path.abspath(__file__))
SWEEP_FILE = {False: os.path.join(PAPER, "sweep.toml"), True: os.path.join(PAPER, "sweep_quick.toml")}
DEFAULT_RESULTS = {False: os.path.join("results", "paper"),
                   True: os.path.join("results", "paper_quick")}
PI5, PI3 = math.pi / 5, math.pi / 3


def figure_parser(doc: str) -> argparse.ArgumentParser:
    """The options every figure script takes."""
    ap = argparse.ArgumentParser(description=doc,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help="the small, short version of every case (a pipeline check, minutes)")
    ap.add_argument("--results", default=None,
                    help="sweep results folder (default results/paper, or results/paper_quick)")
    ap.add_argument("--out", default=None, help="figure folder (default <results>/figures)")
    ap.add_argument("--jobs", type=int, default=None, help="DEM runs at a time (default: cores)")
    ap.add_argument("--no-run", action="store_true",
                    help="use only finished runs; never start the DEM")
    return ap


def folders(args) -> tuple[str, str]:
    """(results folder, figure folder) of parsed figure_parser arguments; the latter is made."""
    results = args.results or DEFAULT_RESULTS[args.quick]
    out = args.out or os.path.join(results, "figures")
    os.makedirs(out, exist_ok=True)
    return results, out


@dataclass
class Case:
    """One finished DEM run: its summary.json, time-averaged profiles and time series."""

    name: str
    summary: dict
    profile: dict
    series: dict

    @property
    def m(self) -> dict:
        return self.summary["measurements"]

    @property
    def e(self) -> float:
        return float(self.summary["params"]["contact"]["e"])

    @property
    def psi(self) -> float:
        return float(self.summary["params"]["scene"]["psi"])

    @property
    def h(self) -> float:
        return float(self.summary["scene"]["H"])

    @property
    def nu_nominal(self) -> float:
        """The cell's mean volume fraction over the accessible volume (0.45 / 0.44)."""
        return float(self.summary["scene"]["mean_volume_fraction"])

    @property
    def nu_measured(self) -> float:
        """The mean of the measured profile over 0 <= y <= H (excludes trapped spheres)."""
        return float(self.m["nu_mean_profile"])

    @property
    def steady(self) -> bool:
        return self.m.get("steady_step") is not None

    def wall(self, key: str) -> float:
        """Mean of the bottom and top wall values of ``key`` (p, s, slip, trapped)."""
        return 0.5 * (self.m[f"{key}_bottom"] + self.m[f"{key}_top"])

    def wall_err(self, key: str) -> float:
        return 0.5 * math.hypot(self.m.get(f"{key}_bottom_err", 0.0),
                                self.m.get(f"{key}_top_err", 0.0))

    @property
    def s_over_p(self) -> float:
        """Wall stress ratio (NaN while no stress has reached the walls)."""
        p = self.wall("p")
        return self.wall("s") / p if p > 0 else float("nan")

    def s_over_p_err(self) -> float:
        """Its error from the block errors of s and p (NaN as s_over_p)."""
        s, p = self.wall("s"), self.wall("p")
        if not (p > 0 and s > 0):
            return float("nan")
        return s / p * math.hypot(self.wall_err("s") / s, self.wall_err("p") / p)

    @property
    def T0(self) -> float:
        """Temperature of the two outer slices (the paper's wall temperature)."""
        return float(0.5 * (self.profile["T"][0] + self.profile["T"][-1]))

    @property
    def nu0(self) -> float:
        return float(0.5 * (self.profile["nu"][0] + self.profile["nu"][-1]))

    def slip_ratio(self) -> float:
        """u_w p / (T0^1/2 s): the measured h of Eq. (12), to set against Eq. (13) x Eq. (26)."""
        return self.wall("slip") * self.wall("p") / (math.sqrt(self.T0) * self.wall("s"))

    def label(self) -> str:
        return f"e = {self.e:g}" + ("" if self.steady else " (not steady)")


def dem_label(runs) -> str:
    """Legend text of a group of runs: whether the steady criterion held for all of them."""
    return "DEM, steady by the criterion" if all(r.steady for r in runs) else \
        "DEM (not all steady)"


def load_case(folder: str) -> Case | None:
    """A finished run in ``folder`` (summary.json, profile.npz, timeseries.npz), or None."""
    from taichi_shear.folder import RunFolder

    if not os.path.isdir(folder):
        return None
    run = RunFolder(folder)
    profile, series = run.profile(), run.series()
    if run.summary is None or profile is None or series is None:
        return None
    return Case(os.path.basename(folder.rstrip("/")), run.summary, profile, series)


def cases_for(names: list[str], args) -> dict[str, Case]:
    """Run (unless --no-run) and load the sweep cases ``names``; exits naming what is missing."""
    results, _ = folders(args)
    if not args.no_run:
        from taichi_shear.sweep import run_sweep

        run_sweep(SWEEP_FILE[args.quick], args.jobs, only=names, results=results)
    got = {n: load_case(os.path.join(results, n)) for n in names}
    missing = [n for n, c in got.items() if c is None]
    if missing:
        raise SystemExit(f"not finished in {results}: {', '.join(missing)} (run: taichi-shear "
                         f"sweep {SWEEP_FILE[args.quick]} --only {','.join(missing)})")
    return got


def solve_ekt(case: Case, bc: str, nu_mean: float | None = None):
    """EKT for a run's e, psi and gap with boundary condition ``bc`` (richman, corrected,
    neutral) at ``nu_mean`` (default: the cell's nominal mean volume fraction)."""
    from ekt import solve

    return solve(case.e, case.psi, case.nu_nominal if nu_mean is None else nu_mean, case.h,
                 bc=bc)


def write_csv(path: str, columns: dict) -> None:
    """Columns of equal length (NaN-padded) as a CSV with a header row."""
    n = max(len(np.atleast_1d(v)) for v in columns.values())
    data = np.full((n, len(columns)), np.nan)
    for j, v in enumerate(columns.values()):
        v = np.atleast_1d(np.asarray(v, dtype=float))
        data[:len(v), j] = v
    np.savetxt(path, data, delimiter=",", header=",".join(columns), comments="", fmt="%.8g")


def pyplot():
    """matplotlib.pyplot on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, out: str, name: str) -> str:
    path = os.path.join(out, name)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    fig.clf()
    return path


LINES = ("--", "-", "-.")  # EKT line styles, one per e, as in the paper's figures


def profile_figure(plt, runs: dict, longs: dict, ekts: dict, key: str, label: str, scale: str,
                   titles: dict):
    """Two panels, one per EKT variant of ``titles`` ({bc: title}): the DEM profiles ``key`` of
    ``runs`` ({name: Case}, circles; their long runs ``longs`` {name: Case}, crosses) and the
    EKT solutions ``ekts`` ({name: {bc: EKTResult}}, lines)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.3), sharey=True, sharex=True)
    for a, (bc, title) in zip(axes, titles.items()):
        for k, (name, run) in enumerate(runs.items()):
            pr = run.profile
            a.errorbar(pr[key], pr["y"], xerr=pr[key + "_err"], fmt="o", ms=4, c=f"C{k}",
                       mfc="none", label=f"DEM {run.label()}")
            if name in longs:
                lp = longs[name].profile
                a.plot(lp[key], lp["y"], "x", c=f"C{k}", ms=5,
                       label=f"DEM e = {run.e:g}, {longs[name].summary['time']:.0f} d/V")
            r = ekts[name][bc]
            if r.success:
                a.plot(getattr(r, key), r.y, LINES[k % 3], c=f"C{k}", label=f"EKT e = {run.e:g}")
        a.set(title=title, xlabel=label, xscale=scale)
    axes[0].set(ylabel="y / d", ylim=(0, next(iter(runs.values())).h))
    axes[0].legend(fontsize=7)
    return fig


def profile_columns(runs: dict, longs: dict, ekts: dict) -> dict:
    """CSV columns of profile_figure's data: per e, y and nu, u, T of the DEM, of its long run
    and of each EKT variant interpolated to the DEM slices (NaN where EKT failed)."""
    cols = {}
    for name, run in runs.items():
        tag, y = f"e{run.e:g}", run.profile["y"]
        cols[f"y_{tag}"] = y
        for key in ("nu", "u", "T"):
            cols[f"{key}_dem_{tag}"] = run.profile[key]
            for bc, r in ekts[name].items():
                cols[f"{key}_{bc}_{tag}"] = np.interp(y, r.y, getattr(r, key)) if r.success \
                    else np.full(len(y), np.nan)
            if name in longs:
                cols[f"{key}_dem_long_{tag}"] = longs[name].profile[key]
    return cols


def psi_tag(psi: float) -> str:
    return "pi/5" if abs(psi - PI5) < 1e-9 else "pi/3" if abs(psi - PI3) < 1e-9 else f"{psi:.3f}"
