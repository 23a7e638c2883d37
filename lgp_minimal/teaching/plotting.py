"""Figure helpers shared by the chapters. Plotting only: nothing here computes a model quantity."""
from __future__ import annotations

import numpy as np


def _np(t):
    return t.detach().cpu().numpy() if hasattr(t, "detach") else np.asarray(t)


def reconstruction_grid(observations, reconstructions: dict, title: str, frames=(0,), differences: bool = False,
                        size: float = 1.8):
    """A figure of two-frame observations (n, 6, H, W) in the first row and, below, each model's
    reconstructions of them (``reconstructions``: {name: (n, 6, H, W)}); ``frames`` says which of
    the two frames to show per observation (0: i_t, 1: i_{t-1}). With ``differences`` a row under
    each model shows the mean colour difference to the observation: the rods are darker than the
    background, so a rod missing from the reconstruction is brighter there (red) and one drawn where
    none is darker (blue)."""
    import matplotlib.pyplot as plt

    obs = _np(observations)
    rows = [("observation", obs, False)]
    for name, images in reconstructions.items():
        rows.append((name, _np(images), False))
        if differences:
            rows.append(("difference", _np(images) - obs, True))
    n, k = obs.shape[0], len(frames)
    fig, axes = plt.subplots(len(rows), n * k, figsize=(size * n * k, size * len(rows)), squeeze=False,
                             layout="constrained")                  # the title clear of the top row
    for r, (label, images, is_difference) in enumerate(rows):
        for i in range(n):
            for j, f in enumerate(frames):
                ax, frame = axes[r, k * i + j], images[i, 3 * f:3 * f + 3]
                if is_difference:
                    ax.imshow(frame.mean(0), cmap="RdBu_r", vmin=-0.5, vmax=0.5)
                else:
                    ax.imshow(frame.transpose(1, 2, 0).clip(0, 1))
                if r == 0 and k > 1:
                    ax.set_title(["i_t", "i_{t-1}"][f], fontsize=8)
        axes[r, 0].set_ylabel(label, fontsize=8)
    for ax in axes.ravel():
        ax.set_xticks([]), ax.set_yticks([])
    fig.suptitle(title)
    return fig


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


COLOURINGS = {"angle": ("hsv", "angle (rad)"), "velocity": ("coolwarm", "angular velocity (rad/s)")}


def latent_scatter3d(ax, points, colour, by: str, title: str, axis_names=("z1", "z2", "z3"), fontsize: int = 9):
    """A 3-D scatter of the first three coordinates of ``points`` (N, >= 3) coloured by ``colour``
    (N,), what it is given by ``by`` (a key of :data:`COLOURINGS`: its colour map and the colour
    bar's label), with the axes named (``axis_names``; tick labels left out: a learned latent
    space has no units) and a colour bar. Returns the scatter."""
    if by not in COLOURINGS:
        raise ValueError(f"by must be one of {list(COLOURINGS)}, got {by!r}")
    cmap, label = COLOURINGS[by]
    points = _np(points)
    drawn = ax.scatter(points[:, 0], points[:, 1], points[:, 2], c=_np(colour), cmap=cmap, s=3)
    ax.set_title(title, fontsize=fontsize)
    ax.set_xticklabels([]), ax.set_yticklabels([]), ax.set_zticklabels([])
    for set_label, name in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), axis_names):
        set_label(name, fontsize=fontsize - 1, labelpad=-10)
    bar = ax.figure.colorbar(drawn, ax=ax, shrink=0.55, pad=0.08)
    bar.set_label(label, fontsize=fontsize - 1)
    bar.ax.tick_params(labelsize=fontsize - 2)
    return drawn


def slider_figure(draw, sliders: dict, columns: int = 3):
    """Sliders above one figure that follows them.

    ``draw(**values)`` returns a matplotlib figure for the sliders' current values (``sliders``:
    name -> ipywidgets slider). The figure is displayed as an ordinary output, so a page built
    without a live kernel shows it at the sliders' start values, and in a live notebook it is
    redrawn in place whenever a slider moves. Returns the figure's display handle.
    """
    import ipywidgets as widgets
    import matplotlib.pyplot as plt
    from IPython.display import display

    if not sliders:
        raise ValueError("slider_figure needs at least one slider")

    def render():
        fig = draw(**{name: s.value for name, s in sliders.items()})
        if fig is None or not hasattr(fig, "savefig"):
            raise TypeError(f"draw must return a matplotlib figure, got {type(fig).__name__}")
        plt.close(fig)                               # shown through the display handle only
        return fig

    row = list(sliders.values())
    display(widgets.VBox([widgets.HBox(row[i:i + columns]) for i in range(0, len(row), columns)]))
    handle = display(render(), display_id=True)
    for s in row:
        s.observe(lambda change: handle.update(render()), names="value")
    return handle


# the icons of matplotlib's animation buttons as characters (ASCII and two triangles, which every
# font has), instead of an icon font from a CDN
_ANIMATION_ICONS = {"fa fa-minus": "\u2212", "fa fa-plus": "+", "fa fa-fast-backward": "|\u25c0\u25c0",
                    "fa fa-step-backward": "|\u25c0", "fa fa-play fa-flip-horizontal": "\u25c0",
                    "fa fa-pause": "||", "fa fa-play": "\u25b6", "fa fa-step-forward": "\u25b6|",
                    "fa fa-fast-forward": "\u25b6\u25b6|"}   # characters every font has


def animation_html(anim) -> str:
    """A matplotlib animation as self-contained HTML (``anim.to_jshtml()``) that needs nothing from
    the internet: its buttons show characters instead of the icon font it would load from a CDN."""
    import re

    page = re.sub(r'<link rel="stylesheet"\s+href="https?://[^"]*font-awesome[^"]*">', "", anim.to_jshtml())
    for icon, text in _ANIMATION_ICONS.items():
        page = page.replace(f'<i class="{icon}"></i>', f'<span style="font-size: 1.1em">{text}</span>')
    if "https://" in page or '<i class="fa' in page:
        raise RuntimeError("matplotlib's animation HTML changed; update lgp_minimal.teaching.plotting.animation_html")
    return page
