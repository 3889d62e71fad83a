"""The EKT figure (matplotlib, Agg): profiles of several solutions.  It lives in ``ekt`` so the
theory's command line draws it without importing the other packages; ``render.plots`` re-exports
it."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .files import save_figure  # noqa: E402


def plot_ekt(path: str, results) -> None:
    """Profiles of nu, u and T across the gap for a list of EKT results (one curve each)."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2), sharey=True)
    for r in results:
        if not r.success:
            continue
        label = f"e = {r.e:g} ({r.bc})"
        axes[0].plot(r.nu, r.y, label=label)
        axes[1].plot(r.u, r.y)
        axes[2].plot(r.T, r.y)
    axes[0].axvline(0.49, ls="--", c="0.6", lw=0.8)
    axes[0].set(xlabel=r"$\nu$", ylabel="y / d", title="volume fraction")
    axes[1].set(xlabel="u / V", title="velocity")
    axes[2].set(xlabel="T / V$^2$", title="temperature", xscale="log")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
