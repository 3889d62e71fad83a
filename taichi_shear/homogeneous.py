"""Measurements of homogeneous simple shear (the ``simple_shear`` scene, a Lees-Edwards box).

:class:`ShearBoxMeasurements` is the read-only observer a simple-shear run carries in place of the
shear cell's :class:`taichi_shear.observers.Measurements`, with the same interface (the job, the
checkpoints and ``live.json`` use either).  Every ``series_every`` steps it records, over the
whole box of volume V:

* T: the granular temperature about the measured mean velocity of ``nslices`` slices along y
  (as in the shear cell), and ``T_imposed`` about the imposed profile u = shear_rate (y - L/2);
* the stress tensor P (compressive positive, rho_p V^2): kinetic part sum_i m w_i w_i / V (w
  about the slices' mean velocity) plus contact part sum_c r_c f_c / V; p = tr(P)/3 and the
  shear stress s = -P_xy;
* the contacts now, the collision frequency they imply, f = 2 <contacts> / (N t_c) per sphere
  (exact for binary collisions: a linear spring-dashpot contact lasts t_c whatever the impact
  speed), and the dashpots' dissipation rate Gamma = sum_c gamma_n v_n^2 / V.

Every ``profile_every`` steps from ``average_from`` on it samples the slices' nu, u and T along y,
the pair-distance histogram near contact, and a clustering measure (the variance over the mean
of the counts in cubic cells).  :meth:`ShearBoxMeasurements.results` gives block-averaged means
and errors of the ratios the paper's Figs. 5-10 plot, three estimates of g0 (from the pressure
by the paper's Eq. (2), from the pair distribution at r -> 1+, and from the collision
frequency by Enskog's 24 nu g0 sqrt(T/pi)), the energy balance s shear_rate = Gamma and a
homogeneity verdict.
"""

from __future__ import annotations

import math

import numpy as np

from . import measure as M
from .contact import PAIR_REDUCED_MASS
from .contact import contact_time as _contact_time
from .snapshot import Snapshot
from .units import SPHERE_MASS, SPHERE_VOLUME

SERIES = ("step", "time", "T", "T_imposed", "p", "s", "P_xx", "P_yy", "P_zz", "P_xy",
          "p_contact", "s_contact", "contacts", "dissipation")
PROFILE_FIELDS = ("nu", "u", "T")
G_EDGES = np.linspace(1.0, 1.05, 11)
"""Shells (d) of the pair-distance histogram near contact: 10 of 0.005 d."""
G_FIT_BINS = 6
"""Shells of G_EDGES the contact value is extrapolated from (r < 1.03 d)."""
DENSITY_BAND = 3.0
"""A slice-density spread (rms over the slices of nu_slice - nu, averaged over the profile
samples) above this many times an ideal gas's is reported as shear banding."""
VELOCITY_BAND = 0.1
"""A mean velocity profile whose rms departure from the imposed one exceeds this fraction of the
image speed U = shear_rate L is reported as inhomogeneous shear."""
CLUSTER_BAND = 2.0
"""A cell-count variance ratio above this (an ideal gas: 1; a dense liquid: well below) is
reported as clustering."""


class ShearBoxMeasurements:
    """Series and profiles of a simple-shear run (see module doc).

    sim: the Simulation it observes (attached every ``series_every`` steps), or None to measure
    snapshots handed to :meth:`sample` (then give ``scene``, ``contact``, a ContactParams, and
    ``dt``).  nslices: slices along y; blocks: number of blocks of the block averages; the
    other arguments as for :class:`taichi_shear.observers.Measurements` (trap_depth is unused:
    a box has no walls).
    """

    def __init__(self, sim, nslices: int = 20, series_every: int = 500,
                 profile_every: int = 2000, average_from: int = 0, trap_depth: float = 0.0,
                 blocks: int = 10, *, scene=None, contact=None, dt: float | None = None):
        if profile_every % series_every:
            raise ValueError(f"profile_every = {profile_every} must be a multiple of "
                             f"series_every = {series_every}")
        sc = sim.scene if sim is not None else scene
        contact = sim.params.contact if sim is not None else contact
        self.scene, self.dt = sc, (sim.dt if sim is not None else float(dt))
        self.space = sc.space
        self.side = sc.box[1]
        edges = M.slice_edges(self.side, nslices)
        self.y = 0.5 * (edges[1:] + edges[:-1])  # slice centres (d)
        self.volume = float(np.prod(sc.box))
        self.n_flow = sc.n_flow
        self.nu = self.n_flow * SPHERE_VOLUME / self.volume
        self.rate = sc.shear_rate
        self.e = contact.e
        self.kn = contact.kn
        self.gamma_pp, self.gamma_wall = contact.damping()
        self.t_c = _contact_time(self.kn, self.gamma_pp, PAIR_REDUCED_MASS)
        self.nslices, self.series_every, self.profile_every = nslices, series_every, profile_every
        self.average_from, self.blocks = average_from, blocks
        self.series = {k: [] for k in SERIES}
        self.profiles = {k: [] for k in PROFILE_FIELDS}
        self.g_counts: list[np.ndarray] = []
        self.clustering: list[float] = []
        self.profile_steps: list[int] = []
        if sim is not None:
            sim.attach(series_every, self)

    # ------------------------------------------------------------------ sampling
    def profile_due(self, step: int) -> bool:
        """Whether ``step`` takes a profile sample (every profile_every from average_from on)."""
        return step % self.profile_every == 0 and step >= self.average_from

    def __call__(self, sim) -> None:
        self.sample(sim.snapshot(pairs=True, acc=False))

    def _slices(self, x: np.ndarray, v: np.ndarray, space) -> M.SliceFields:
        """The slices' fields along y, the spheres straddling a y face counted in both."""
        xa, va, _ = M.y_images(x, v, space, 0.5)
        return M.slice_fields(xa, va, self.side, space.lengths[0], space.lengths[2],
                              self.nslices)

    def sample(self, snap: Snapshot) -> None:
        """Take one sample from a snapshot (it must carry the neighbour list's pairs: a sliding
        box's contacts are found from them)."""
        if snap.pairs is None:
            raise ValueError("a simple-shear sample needs the snapshot's listed pairs")
        space = self.space.at_step(snap.step, self.dt)
        x, v = snap.flowing()
        sl = self._slices(x, v, space)
        k = np.clip(np.floor(x[:, 1] / self.side * self.nslices).astype(int), 0,
                    self.nslices - 1)
        w = v - sl.u[k]
        kinetic = SPHERE_MASS * np.einsum("ia,ib->ab", w, w) / self.volume
        r, f, _, _, power = M.contact_list(snap.x, snap.v, self.n_flow, space.lengths, True,
                                           self.kn, self.gamma_pp, self.gamma_wall,
                                           pairs=snap.pairs, space=space, dissipation=True)
        contact = np.einsum("ma,mb->ab", r, f) / self.volume
        P = kinetic + contact
        wi = v.copy()
        wi[:, 0] -= self.rate * (x[:, 1] - space.y_lo - 0.5 * self.side)
        row = {"step": snap.step, "time": snap.time,
               "T": float(np.einsum("ia,ia->", w, w) / (3.0 * len(x))),
               "T_imposed": float(np.einsum("ia,ia->", wi, wi) / (3.0 * len(x))),
               "p": float(np.trace(P) / 3.0), "s": float(-P[0, 1]),
               "P_xx": float(P[0, 0]), "P_yy": float(P[1, 1]), "P_zz": float(P[2, 2]),
               "P_xy": float(P[0, 1]), "p_contact": float(np.trace(contact) / 3.0),
               "s_contact": float(-contact[0, 1]), "contacts": int(len(r)),
               "dissipation": float(power.sum() / self.volume)}
        for key in SERIES:
            self.series[key].append(row[key])
        if self.profile_due(snap.step):
            self._sample_profile(snap.step, x, space, sl)

    def _sample_profile(self, step: int, x: np.ndarray, space, sl: M.SliceFields) -> None:
        for key, val in (("nu", sl.nu), ("u", sl.u[:, 0]), ("T", sl.T)):
            self.profiles[key].append(val)
        self.g_counts.append(M.pair_distance_counts(x, space, G_EDGES))
        self.clustering.append(M.cell_variance_ratio(x, self.side))
        self.profile_steps.append(int(step))

    # ------------------------------------------------------------------ results
    def series_arrays(self) -> dict:
        return {k: np.asarray(v) for k, v in self.series.items()}

    def steady_step(self, window_steps: int, tol: float = 0.1, drift: float | None = None,
                    after_step: int = -1, fraction: float = 0.0) -> int | None:
        """First step at which T meets the steady criterion (M.steady_index: every sample within
        ``tol`` of the window's mean, the halves' means within ``drift``) and p meets its drift
        part over the same window of ``window_steps`` steps, or None; arguments as in
        Measurements.steady_step.  The pressure is not held to the band: a snapshot's contact
        stress is that of the few contacts of the moment, far noisier than T."""
        s = self.series_arrays()
        w = max(2, window_steps // self.series_every)
        if len(s["T"]) < w:
            return None
        k = int(np.searchsorted(s["step"], after_step, side="right"))
        while True:  # both must hold over the window ending at the same sample; k only grows
            ks = [M.steady_index(s["T"], w, tol, drift, k, fraction),
                  M.steady_index(s["p"], w, math.inf, drift, k, fraction)]
            if None in ks:
                return None
            if ks[0] == ks[1]:
                return int(s["step"][ks[0]])
            k = max(ks)

    def _blocks(self, arrays: dict) -> dict:
        """Block means (n_blocks,) of each averaged series (samples from average_from on)."""
        nb = self.blocks
        n = len(next(iter(arrays.values())))
        if n < nb:
            return {}
        usable = (n // nb) * nb
        return {k: np.asarray(a, float)[n - usable:].reshape(nb, -1).mean(axis=1)
                for k, a in arrays.items()}

    def results(self) -> dict:
        """Block-averaged means and standard errors (``name`` and ``name_err``) of T, p, s, the
        stress components and the ratios of Figs. 5-10, the three g0 estimates, the energy
        balance, the profiles along y and the homogeneity verdict."""
        s = self.series_arrays()
        out: dict = {"series": s, "samples": len(self.profile_steps), "nu": self.nu,
                     "shear_rate": self.rate, "e": self.e}
        prof = {"y": self.y}
        if self.profile_steps:
            for k in PROFILE_FIELDS:
                mean, err = M.block_average(np.array(self.profiles[k]), self.blocks)
                prof[k], prof[k + "_err"] = mean, err
            out.update(self._homogeneity())
        out["profile"] = prof
        avg = s["step"] >= self.average_from if len(s["step"]) else np.zeros(0, bool)
        if avg.sum() >= self.blocks:
            out.update(self._averages({k: s[k][avg] for k in SERIES if k not in ("step", "time")}))
        if len(self.g_counts) >= 2:
            out.update(self._contact_g0())
        return out

    def _averages(self, series: dict) -> dict:
        """Means and block errors of the series and of the ratios computed per block."""
        rate, nu, e = self.rate, self.nu, self.e
        derived = {
            "T_over_du2": lambda b: b["T"] / rate**2,
            "p_over_du2": lambda b: b["p"] / rate**2,
            "s_over_du2": lambda b: b["s"] / rate**2,
            "s_over_p": lambda b: b["s"] / b["p"],
            "p_over_T": lambda b: b["p"] / b["T"],
            "s_over_sqrtT_du": lambda b: b["s"] / (np.sqrt(b["T"]) * rate),
            "g0_pressure": lambda b: (b["p"] / (nu * b["T"]) - 1.0) / (2.0 * (1.0 + e) * nu),
            "collision_frequency": lambda b: 2.0 * b["contacts"] / (self.n_flow * self.t_c),
            "g0_collisions": lambda b: (2.0 * b["contacts"] / (self.n_flow * self.t_c))
            / (24.0 * nu * np.sqrt(b["T"] / math.pi)),
            "energy_balance": lambda b: b["s"] * rate / b["dissipation"],
            "normal_stress_difference": lambda b: (b["P_xx"] - b["P_yy"]) / b["p"],
        }
        out = {}
        blocks = self._blocks(series)
        means = {k: float(np.mean(v)) for k, v in series.items()}
        nb = self.blocks
        for k in series:
            out[k], out[k + "_err"] = means[k], float(np.std(blocks[k], ddof=1) / math.sqrt(nb))
        for k, fn in derived.items():
            out[k] = float(fn(means))
            # a block with no collision (a dilute gas, a short block) has no dissipation: its
            # energy balance is inf and the ratio's block error nan, which is what it is
            with np.errstate(divide="ignore", invalid="ignore"):
                out[k + "_err"] = float(np.std(fn(blocks), ddof=1) / math.sqrt(nb))
        out["t_c_times_collision_frequency"] = out["collision_frequency"] * self.t_c
        return out

    def _contact_g0(self) -> dict:
        """g(r -> 1+) from the mean histogram; its error from ``blocks`` blocks of the profile
        samples (from as many as there are samples, if fewer)."""
        counts = np.array(self.g_counts, float)
        nb = min(self.blocks, len(counts))
        usable = (len(counts) // nb) * nb
        blocks = counts[len(counts) - usable:].reshape(nb, -1, counts.shape[1]).mean(1)
        g = [M.contact_value(G_EDGES, b, self.n_flow, self.volume, G_FIT_BINS) for b in blocks]
        return {"g0_contact": M.contact_value(G_EDGES, counts.mean(0), self.n_flow,
                                              self.volume, G_FIT_BINS),
                "g0_contact_err": float(np.std(g, ddof=1) / math.sqrt(nb))}

    def _homogeneity(self) -> dict:
        """Shear banding, a bent velocity profile and clustering, each against its bound."""
        nu = np.array(self.profiles["nu"])
        u = np.array(self.profiles["u"])
        # an ideal gas's slice counts are Poisson: sd(nu_slice) = nu sqrt(slices / N)
        ideal = self.nu * math.sqrt(self.nslices / self.n_flow)
        band = float(np.mean(np.sqrt(np.mean((nu - nu.mean(axis=1, keepdims=True)) ** 2, 1))))
        imposed = self.rate * (self.y - 0.5 * self.side)
        bend = float(np.sqrt(np.mean((u.mean(axis=0) - imposed) ** 2)) / (self.rate * self.side))
        cluster = float(np.mean(self.clustering))
        notes = []
        if band > DENSITY_BAND * ideal:
            notes.append(f"shear banding: slice density spread {band / ideal:.2f}x an ideal "
                         f"gas's (bound {DENSITY_BAND:g}x)")
        if bend > VELOCITY_BAND:
            notes.append(f"velocity profile off the imposed one by {bend:.3f} U (bound "
                         f"{VELOCITY_BAND:g} U)")
        if cluster > CLUSTER_BAND:
            notes.append(f"clustering: cell-count variance ratio {cluster:.2f} (bound "
                         f"{CLUSTER_BAND:g})")
        return {"density_spread_over_ideal": band / ideal, "velocity_departure": bend,
                "clustering": cluster, "homogeneous": not notes,
                "inhomogeneity": "; ".join(notes)}

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict:
        st = {f"series_{k}": np.asarray(v) for k, v in self.series.items()}
        for k, v in self.profiles.items():
            st[f"profile_{k}"] = np.asarray(v).reshape(-1, self.nslices)
        st["g_counts"] = np.asarray(self.g_counts, dtype=np.int64).reshape(-1, len(G_EDGES) - 1)
        st["clustering"] = np.asarray(self.clustering, dtype=float)
        st["profile_steps"] = np.asarray(self.profile_steps, dtype=np.int64)
        return st

    def load_state(self, st: dict) -> None:
        self.series = {k: list(st[f"series_{k}"]) for k in SERIES}
        self.profiles = {k: list(st[f"profile_{k}"]) for k in PROFILE_FIELDS}
        self.g_counts = list(np.asarray(st["g_counts"]))
        self.clustering = [float(c) for c in st["clustering"]]
        self.profile_steps = [int(s) for s in st["profile_steps"]]
