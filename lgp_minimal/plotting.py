"""Figure helpers shared by the chapters. Plotting only: nothing here computes a model quantity."""
from __future__ import annotations

import numpy as np


def _np(t):
    return t.detach().cpu().numpy() if hasattr(t, "detach") else np.asarray(t)


def plot_gp_1d(ax, x, mean, var, samples=None, data=None, title: str | None = None,
               color: str = "C0"):
    """Mean, the 95% band mean +- 2 std, optional samples (S, M) and data (x, y) of a 1-D GP.

    The thesis's Figs. 3.4-3.7 style: blue mean, gray band, black data dots.
    """
    x, mean, std = _np(x).ravel(), _np(mean).ravel(), np.sqrt(np.clip(_np(var).ravel(), 0, None))
    ax.fill_between(x, mean - 2 * std, mean + 2 * std, color="0.85", label="95% interval of f")
    if samples is not None:
        for s in _np(samples).reshape(-1, x.size):
            ax.plot(x, s, lw=1, alpha=0.8)
    ax.plot(x, mean, color=color, lw=2, label="mean")
    if data is not None:
        ax.plot(_np(data[0]).ravel(), _np(data[1]).ravel(), "k.", ms=10, label="data")
    if title:
        ax.set_title(title, fontsize=10)
    ax.set_xlabel("x")
    return ax
