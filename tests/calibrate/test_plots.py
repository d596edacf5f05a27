"""fit.png as a user reads it: the legend covers no data, the title carries units and is not
clipped, and a figure of data that cannot determine the parameters says so (issue 17, item 14)."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jaxregolith.calibrate import fit, predict, synthetic_curves  # noqa: E402
from jaxregolith.calibrate.plots import fit_figure  # noqa: E402


@pytest.fixture(scope="module")
def three(noisy3):
    return fit(noisy3)


@pytest.fixture(scope="module")
def single(soil):
    return fit(synthetic_curves(soil, [30.0], noise_Nm=0.02, seed=3))


def _texts(fig):
    """Titles, axis labels and legend entries (not tick labels, which may lie off-axis unused)."""
    wanted = {fig.get_suptitle()}
    for ax in fig.axes:
        wanted |= {ax.get_title(loc) for loc in ("left", "center", "right")}
        wanted |= {ax.get_xlabel(), ax.get_ylabel()}
    for lg in list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]:
        wanted |= {t.get_text() for t in lg.get_texts()}
    wanted.discard("")
    return [t for t in fig.findobj(matplotlib.text.Text) if t.get_visible() and t.get_text() in wanted]


def test_legend_covers_no_data_point(three):
    fig = fit_figure(three, predict(three, gravity="moon", n_points=41))
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    boxes = [lg.get_window_extent(renderer) for lg in legends]
    ax_fit = fig.axes[0]
    pts = np.concatenate([ln.get_xydata() for ln in ax_fit.get_lines()])
    disp = ax_fit.transData.transform(pts)
    for box in boxes:
        inside = (disp[:, 0] > box.x0) & (disp[:, 0] < box.x1) & (disp[:, 1] > box.y0) & (disp[:, 1] < box.y1)
        assert not inside.any(), f"{inside.sum()} data/fit points under a legend"


def test_title_names_units(three):
    fig = fit_figure(three)
    title = fig.get_suptitle()
    for unit in ("Pa", "deg", "kg/m^3"):
        assert unit in title, title


@pytest.mark.parametrize("which", ["three", "single"])
def test_no_text_is_clipped(which, request):
    fig = fit_figure(request.getfixturevalue(which))
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    fb = fig.bbox
    for t in _texts(fig):
        bb = t.get_window_extent(renderer)
        assert fb.x0 - 1 <= bb.x0 and bb.x1 <= fb.x1 + 1 and fb.y0 - 1 <= bb.y0 and bb.y1 <= fb.y1 + 1, (
            f"clipped: {t.get_text()[:60]!r}")


def test_single_curve_figure_shows_the_identifiability_warning(single, three):
    assert not single.identifiable
    assert any("NOT IDENTIFIABLE" in t.get_text() for t in _texts(fit_figure(single)))
    assert not any("NOT IDENTIFIABLE" in t.get_text() for t in _texts(fit_figure(three)))
