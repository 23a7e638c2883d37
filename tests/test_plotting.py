"""plotting.slider_figure: the figure of an interactive demo is an ordinary output that follows its
sliders."""
import ipywidgets as widgets
import matplotlib
import matplotlib.pyplot as plt
import pytest

from lgp_minimal.teaching.plotting import slider_figure

matplotlib.use("Agg")


def test_the_figure_is_redrawn_with_the_sliders_values(monkeypatch):
    calls, updates, shown = [], [], []

    class Handle:
        def update(self, fig):
            updates.append(fig.axes[0].get_title())

    def display(obj, display_id=False):
        shown.append(obj)
        return Handle() if display_id else None

    monkeypatch.setattr("IPython.display.display", display)

    def draw(a, b):
        calls.append((a, b))
        fig, ax = plt.subplots()
        ax.set_title(f"{a} {b}")
        return fig

    sliders = dict(a=widgets.IntSlider(1, 0, 10), b=widgets.FloatSlider(0.5, min=0, max=1))
    slider_figure(draw, sliders)
    assert isinstance(shown[0], widgets.VBox) and shown[1].axes[0].get_title() == "1 0.5"
    sliders["a"].value = 7
    sliders["b"].value = 0.25
    assert calls == [(1, 0.5), (7, 0.5), (7, 0.25)]
    assert updates == ["7 0.5", "7 0.25"]              # each move redraws the displayed figure
    assert not plt.get_fignums(), "the figures are shown through the handle only, not left open"


def test_draw_must_return_a_figure():
    with pytest.raises(TypeError, match="must return a matplotlib figure"):
        slider_figure(lambda a: None, dict(a=widgets.IntSlider(1)))
    with pytest.raises(ValueError, match="at least one slider"):
        slider_figure(lambda: None, {})


def test_animation_html_needs_nothing_from_the_internet():
    from matplotlib import animation

    from lgp_minimal.teaching.plotting import animation_html

    fig, ax = plt.subplots()
    image = ax.imshow([[0, 1], [1, 0]])
    anim = animation.FuncAnimation(fig, lambda k: [image], frames=3)
    page = animation_html(anim)
    plt.close(fig)
    assert "http" not in page.replace("http-equiv", "") and '<i class="fa' not in page
    assert page.count("<button") == 9 and "\u25b6" in page             # the buttons, with characters


def test_a_latent_scatter_has_its_colour_bar_and_axis_names():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from lgp_minimal.teaching.plotting import latent_scatter3d
    fig = plt.figure()
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    latent_scatter3d(ax, np.random.default_rng(0).normal(size=(20, 3)), np.linspace(-3, 3, 20), "angle", "t")
    assert ax.get_xlabel() == "z1" and ax.get_zlabel() == "z3"
    assert [a.get_ylabel() for a in fig.axes[1:]] == ["angle (rad)"]           # the colour bar
    with pytest.raises(ValueError, match="by must be one of"):
        latent_scatter3d(ax, np.zeros((2, 3)), np.zeros(2), "speed", "t")
    plt.close(fig)


def test_reconstruction_grid_draws_a_row_per_model_and_its_differences():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from lgp_minimal.teaching.plotting import reconstruction_grid
    obs = np.random.default_rng(0).random((3, 6, 8, 8))
    fig = reconstruction_grid(obs, {"AE": obs, "VAE": 0 * obs}, "t", frames=(0, 1), differences=True)
    axes = np.array(fig.axes).reshape(5, 6)                # observation, AE, difference, VAE, difference
    assert [ax.get_ylabel() for ax in axes[:, 0]] == ["observation", "AE", "difference", "VAE", "difference"]
    assert np.allclose(axes[2, 0].images[0].get_array(), 0)           # a perfect reconstruction differs nowhere
    assert np.allclose(axes[4, 1].images[0].get_array(), -obs[0, 3:6].mean(0))   # frame i_{t-1}, blank model
    plt.close(fig)
