"""The paper's Figs. 5-10 (Vescovi et al. 2014, Sec. III) from our own Lees-Edwards DEM: the
simple-shear map beside the lines of EKT.

    python examples/simple_shear/figures.py                 # results/simple_shear (the map)
    python examples/simple_shear/figures.py --quick         # a 4-case map of 300 spheres
    python examples/simple_shear/figures.py --only fig07    # one figure

The map is ``taichi-shear sweep examples/simple_shear/sweep.toml`` (make_sweep.py explains its
choices); each case's summary.json holds the block-averaged measurements of
taichi_shear.homogeneous.  Writes into ``--out`` (default: <results>/figures):

* fig05.png  g0 against nu: DEM from the pressure (Eq. 2, filled), from the pair distribution at
  r -> 1+ and from the collision frequency (open); lines Eq. (18), Carnahan-Starling, Torquato;
* fig06.png  the correlation length f3 T^3/2 / (s u') against nu, lines Eq. (21);
* fig07.png, fig08.png, fig09.png  T/u'^2, p/u'^2 and s/p, lines Eqs. (22), (23), (25); panel
  (b) at e = 0.7 adds EKT with L = 1 (classic kinetic theory);
* fig10.png  p/T and s/(T^1/2 u') at e = 0.7 against f1 and f2 of Table I;
* table.csv, table.md  DEM against EKT at every point, with the homogeneity verdict;
* softness.png (with ``--soft DIR``)  the same points run hot, over the map's values.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import sys

import numpy as np

from ekt import table1
from ekt.closures import g0_cs, g0_paper, g0_torquato
from ekt.simple_shear import simple_shear

HERE = os.path.dirname(os.path.abspath(__file__))
FIGURES = ("fig05", "fig06", "fig07", "fig08", "fig09", "fig10")
MARKERS = {0.5: "v", 0.7: "o", 0.8: "s", 0.9: "*", 0.95: "D", 0.98: "^", 0.99: "<"}
NU_LINE = np.linspace(0.02, 0.63, 200)


def load(results: str) -> list[dict]:
    """One record per finished case: nu, e and the measurements of its summary.json."""
    rows = []
    for path in sorted(glob.glob(os.path.join(results, "*", "summary.json"))):
        with open(path) as fh:
            meta = json.load(fh)
        m = meta.get("measurements") or {}
        if "T" not in m:
            continue
        rows.append({"case": os.path.basename(os.path.dirname(path)),
                     "nu": float(m["nu"]), "e": float(m["e"]), "rate": float(m["shear_rate"]),
                     "strain": float(m["shear_rate"]) * float(meta["time"]),
                     "run_s": float(meta["timings"]["run_s"]),
                     "steps_per_s": float(meta["timings"]["steps_per_s"]), **m})
    return rows


def correlation_length(r: dict) -> tuple[float, float]:
    """L = f3 T^3/2 / (s u') with f3 of Table I (Eq. 18's g0) at the box's nu, and its error
    from the errors of T and s (taken as independent)."""
    f3 = float(table1(r["nu"], r["e"])["f3"])
    L = f3 * r["T"] ** 1.5 / (r["s"] * r["rate"])
    rel = math.hypot(1.5 * r["T_err"] / r["T"], r["s_err"] / r["s"])
    return L, L * rel


def theory(nu, e: float, unit_length: bool = False) -> dict:
    """EKT's simple shear (ekt.simple_shear, Eq. 18's g0); with ``unit_length`` L = 1."""
    if not unit_length:
        return simple_shear(nu, e)
    t = table1(nu, e)
    T_u2 = t["f2"] / t["f3"]
    return {"L": np.ones_like(T_u2), "T_over_du2": T_u2, "p_over_du2": t["f1"] * T_u2,
            "s_over_p": np.sqrt(t["f2"] * t["f3"]) / t["f1"]}


def by_e(rows: list[dict]) -> dict:
    out: dict = {}
    for r in rows:
        out.setdefault(r["e"], []).append(r)
    return {e: sorted(rs, key=lambda r: r["nu"]) for e, rs in sorted(out.items())}


def _points(ax, rs, key, e, err=None, **kw):
    nu = [r["nu"] for r in rs]
    val = [r[key] if err is None else err(r)[0] for r in rs]
    sd = [r.get(key + "_err", 0.0) if err is None else err(r)[1] for r in rs]
    face = kw.pop("face", None)
    ax.errorbar(nu, val, yerr=sd, fmt=MARKERS.get(e, "o"), ms=5, capsize=2,
                mfc=face if face is not None else f"C{list(MARKERS).index(e) % 10}",
                color=f"C{list(MARKERS).index(e) % 10}", ls="none", **kw)


def fig05(rows, out):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
    groups = by_e(rows)
    for ax, keep, title in ((axes[0], lambda e: e >= 0.98, "(a) e >= 0.98"),
                            (axes[1], lambda e: e < 0.98, "(b) 0.5 <= e <= 0.95")):
        for e, rs in groups.items():
            if not keep(e):
                continue
            _points(ax, rs, "g0_pressure", e, label=f"e = {e:g} (pressure)")
            _points(ax, rs, "g0_collisions", e, face="none", alpha=0.6)
        ax.plot(NU_LINE, g0_paper(NU_LINE)[0], "k-", label="Eq. (18)")
        ax.plot(NU_LINE, g0_cs(NU_LINE)[0], "k-.", label="Carnahan-Starling")
        ax.plot(NU_LINE, g0_torquato(NU_LINE)[0], "k:", label="Torquato")
        ax.set(yscale="log", ylim=(1, 300), xlabel=r"$\nu$", ylabel="$g_0$", title=title)
        ax.legend(fontsize=7)
    fig.suptitle("Fig. 5: g0 in simple shear (filled: from p by Eq. 2; open: from the "
                 "collision frequency)", fontsize=9)
    _save(fig, out, "fig05")


def fig06(rows, out):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.3))
    for e, rs in by_e(rows).items():
        _points(ax, rs, "L", e, err=correlation_length, label=f"e = {e:g}")
        ax.plot(NU_LINE, simple_shear(NU_LINE, e)["L"], color=f"C{list(MARKERS).index(e) % 10}")
    ax.set(xlabel=r"$\nu$", ylabel=r"$f_3 T^{3/2} / (s u')$", yscale="log",
           title="Fig. 6: correlation length (lines: Eq. 21)")
    ax.legend(fontsize=7)
    _save(fig, out, "fig06")


def _ratio_figure(rows, out, name, key, label, log=True):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
    groups = by_e(rows)
    for e, rs in groups.items():
        c = f"C{list(MARKERS).index(e) % 10}"
        _points(axes[0], rs, key, e, label=f"e = {e:g}")
        axes[0].plot(NU_LINE, theory(NU_LINE, e)[key], color=c)
    if 0.7 in groups:
        _points(axes[1], groups[0.7], key, 0.7, label="DEM, e = 0.7")
        axes[1].plot(NU_LINE, theory(NU_LINE, 0.7)[key], "C1-", label="EKT (Eq. 21's L)")
        axes[1].plot(NU_LINE, theory(NU_LINE, 0.7, True)[key], "C1:", label="L = 1")
    for ax, title in ((axes[0], "(a)"), (axes[1], "(b) e = 0.7")):
        ax.set(xlabel=r"$\nu$", ylabel=label, title=title)
        if log:
            ax.set_yscale("log")
        ax.legend(fontsize=7)
    fig.suptitle(f"Fig. {int(name[3:])}: {label} in simple shear", fontsize=9)
    _save(fig, out, name)


def fig10(rows, out):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
    for e, rs in by_e(rows).items():
        if e != 0.7:
            continue
        t = table1(NU_LINE, e)
        _points(axes[0], rs, "p_over_T", e, label="DEM, e = 0.7")
        axes[0].plot(NU_LINE, t["f1"], "k-", label="$f_1$")
        _points(axes[1], rs, "s_over_sqrtT_du", e, label="DEM, e = 0.7")
        axes[1].plot(NU_LINE, t["f2"], "k-", label="$f_2$")
    axes[0].set(xlabel=r"$\nu$", ylabel="p / T", yscale="log", title="(a)")
    axes[1].set(xlabel=r"$\nu$", ylabel=r"$s / (T^{1/2} u')$", yscale="log", title="(b)")
    for ax in axes:
        ax.legend(fontsize=7)
    fig.suptitle("Fig. 10: the closures f1 and f2 of Table I against simple shear", fontsize=9)
    _save(fig, out, "fig10")


def _save(fig, out, name):
    from ekt.files import save_figure

    save_figure(fig, os.path.join(out, name + ".png"))
    import matplotlib.pyplot as plt

    plt.close(fig)


COLUMNS = (("T_over_du2", "T/u'^2"), ("p_over_du2", "p/u'^2"), ("s_over_p", "s/p"))


def table(rows) -> list[dict]:
    """DEM against EKT at every point: the three ratios (Eqs. 22, 23, 25), L, p/T against f1,
    s/(T^1/2 u') against f2, the g0 estimates against Eq. (18) and the homogeneity verdict."""
    out = []
    for r in sorted(rows, key=lambda r: (r["e"], r["nu"])):
        th = theory(r["nu"], r["e"])
        t1 = table1(r["nu"], r["e"])
        L, L_err = correlation_length(r)
        row = {"case": r["case"], "nu": r["nu"], "e": r["e"], "shear_rate": r["rate"]}
        for key, _ in COLUMNS:
            row[key], row[key + "_err"] = r[key], r[key + "_err"]
            row[key + "_ekt"] = float(th[key])
        row.update(L=L, L_err=L_err, L_ekt=float(th["L"]),
                   p_over_T=r["p_over_T"], p_over_T_err=r["p_over_T_err"], f1=float(t1["f1"]),
                   s_over_sqrtT_du=r["s_over_sqrtT_du"],
                   s_over_sqrtT_du_err=r["s_over_sqrtT_du_err"], f2=float(t1["f2"]),
                   g0_pressure=r["g0_pressure"], g0_pressure_err=r["g0_pressure_err"],
                   g0_contact=r.get("g0_contact", float("nan")),
                   g0_collisions=r["g0_collisions"], g0_eq18=float(t1["g0"]),
                   energy_balance=r["energy_balance"],
                   energy_balance_err=r["energy_balance_err"],
                   tc_collision_frequency=r["t_c_times_collision_frequency"],
                   strain=r["strain"], run_s=r["run_s"], steps_per_s=r["steps_per_s"],
                   homogeneous=bool(r.get("homogeneous", True)),
                   inhomogeneity=r.get("inhomogeneity", ""))
        out.append(row)
    return out


def write_table(rows: list[dict], out: str) -> None:
    import csv

    with open(os.path.join(out, "table.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = ["| nu | e | T/u'^2 DEM | EKT | p/u'^2 DEM | EKT | s/p DEM | EKT | L DEM | EKT | "
             "g0 (p) | g0 (r->1+) | g0 (coll.) | Eq. 18 | s u'/Gamma | t_c f | strain | "
             "run (s) | homogeneous |",
             "|" + "---|" * 19]

    def pm(v, e):
        return f"{v:.3g} ± {e:.2g}"

    for r in rows:
        lines.append(
            f"| {r['nu']:.2f} | {r['e']:.2f} | {pm(r['T_over_du2'], r['T_over_du2_err'])} | "
            f"{r['T_over_du2_ekt']:.3g} | {pm(r['p_over_du2'], r['p_over_du2_err'])} | "
            f"{r['p_over_du2_ekt']:.3g} | {pm(r['s_over_p'], r['s_over_p_err'])} | "
            f"{r['s_over_p_ekt']:.3g} | {pm(r['L'], r['L_err'])} | {r['L_ekt']:.3g} | "
            f"{pm(r['g0_pressure'], r['g0_pressure_err'])} | {r['g0_contact']:.3g} | "
            f"{r['g0_collisions']:.3g} | {r['g0_eq18']:.3g} | "
            f"{pm(r['energy_balance'], r['energy_balance_err'])} | "
            f"{r['tc_collision_frequency']:.2g} | {r['strain']:.3g} | {r['run_s']:.0f} | "
            f"{'yes' if r['homogeneous'] else 'no: ' + r['inhomogeneity']} |")
    with open(os.path.join(out, "table.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")


def softness(rows, soft_rows, out):
    """The same (nu, e) points run hot (a velocity scale of 1 V everywhere, so t_c f reaches 3)
    against the map: each ratio's hot value over the map's, against the hot run's t_c f."""
    import matplotlib.pyplot as plt

    ref = {(r["nu"], r["e"]): r for r in rows}
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for ax, (key, label) in zip(axes, COLUMNS):
        for e in sorted({r["e"] for r in soft_rows}):
            pts = [(r["t_c_times_collision_frequency"], r[key] / ref[(r["nu"], r["e"])][key])
                   for r in soft_rows if r["e"] == e and (r["nu"], r["e"]) in ref]
            if pts:
                x, y = zip(*sorted(pts))
                ax.plot(x, y, MARKERS.get(e, "o") + "-", ms=4, label=f"e = {e:g}")
        ax.axhline(1.0, c="0.5", lw=0.8)
        ax.set(xscale="log", xlabel="$t_c f$ of the hot run", ylabel=f"{label}: hot / map",
               title=label)
        ax.legend(fontsize=7)
    fig.suptitle("Softness: the same points with spheres 1 V fast (t_c f up to 3) over the map "
                 "(t_c f <= 0.1)", fontsize=9)
    _save(fig, out, "softness")


def run_quick(results: str) -> None:
    """The quick map: examples/simple_shear/sweep_quick.toml through the sweep tool."""
    from taichi_shear.sweep import run_sweep

    records = run_sweep(os.path.join(HERE, "sweep_quick.toml"), results=results, jobs=2)
    failed = [r["name"] for r in records if r.get("state") != "done"]
    if failed:
        raise SystemExit(f"the quick sweep did not finish: {failed}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", default=None, help="the map's results folder")
    ap.add_argument("--quick", action="store_true", help="run and plot the 4-case quick map")
    ap.add_argument("--only", choices=FIGURES, action="append", help="only these figures")
    ap.add_argument("--out", default=None, help="default: <results>/figures")
    ap.add_argument("--soft", default=None,
                    help="a second results folder of the same points run hot (softness.png)")
    args = ap.parse_args(argv)
    results = args.results or os.path.join("results", "simple_shear" + ("_quick" if args.quick
                                                                         else ""))
    if args.quick:
        run_quick(results)
    rows = load(results)
    if not rows:
        print(f"no finished simple-shear cases under {results}", file=sys.stderr)
        return 1
    out = args.out or os.path.join(results, "figures")
    os.makedirs(out, exist_ok=True)
    makers = {"fig05": fig05, "fig06": fig06, "fig10": fig10,
              "fig07": lambda r, o: _ratio_figure(r, o, "fig07", "T_over_du2", "T / u'$^2$"),
              "fig08": lambda r, o: _ratio_figure(r, o, "fig08", "p_over_du2", "p / u'$^2$"),
              "fig09": lambda r, o: _ratio_figure(r, o, "fig09", "s_over_p", "s / p",
                                                  log=False)}
    for name in args.only or FIGURES:
        makers[name](rows, out)
    if args.soft:
        softness(rows, load(args.soft), out)
    tab = table(rows)
    write_table(tab, out)
    worst = max(abs(r["s_over_p"] / r["s_over_p_ekt"] - 1) for r in tab)
    print(f"{len(rows)} cases; figures and table in {out}; largest |s/p DEM / EKT - 1| = "
          f"{worst:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
