"""The figures say what they show without the README: legends outside the data, truth in the legend, the shown
span and protocol in the title, integer counts, the sign convention, per-leg colours, uncrossed graphs."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest

from ncd_ros.evaluation import plots
from ncd_ros.evaluation.evaluation import evaluate
from ncd_ros.gait.model import Transition
from ncd_ros.gait.training import GaitNCD


@pytest.fixture()
def figures(monkeypatch) -> list[plt.Figure]:
    """The figures the plot functions would write, kept open for inspection instead."""
    kept: list[plt.Figure] = []
    monkeypatch.setattr(plots, "_save", lambda figure, _path: kept.append(figure))
    yield kept
    for figure in kept:
        plt.close(figure)


@pytest.fixture(scope="module")
def per_leg_model(dev_recordings):
    """A model with one channel per leg (the 2-mode preset), like the synthetic walk's."""
    return GaitNCD(preset="2-mode").fit(dev_recordings[0].window(5, 20)).model_


def _outside(axis: plt.Axes, legend) -> bool:
    figure = axis.figure
    figure.canvas.draw()
    return legend.get_window_extent().x0 >= axis.get_window_extent().x1


def test_the_segmentation_figure_names_its_span_and_keeps_legends_off_the_data(dev_model, dev_recordings, figures):
    result = evaluate(dev_model, dev_recordings[0], start=25.0)
    plots.plot_segmentation(dev_model, result, "unused.png", title="Protocol A")
    [figure] = figures
    axes = figure.axes
    assert "Protocol A" in figure._suptitle.get_text()
    assert "25.0-33.0 s of the recording" in figure._suptitle.get_text()
    assert _outside(axes[0], axes[0].get_legend()) and _outside(axes[-1], axes[-1].get_legend())
    event_labels = [text.get_text() for text in axes[-1].get_legend().get_texts()]
    assert "true heel strike (contact)" in event_labels and "emitted toe off (^)" in event_labels


def test_per_leg_channels_colour_each_leg_by_its_own_modes(per_leg_model, dev_recordings, figures):
    result = evaluate(per_leg_model, dev_recordings[0], start=25.0)
    plots.plot_segmentation(per_leg_model, result, "unused.png")
    titles = [axis.get_legend().get_title().get_text() for axis in figures[0].axes if axis.get_legend()]
    assert titles[:2] == ["mode (left)", "mode (right)"]
    left_labels = [text.get_text() for text in figures[0].axes[0].get_legend().get_texts()]
    assert left_labels == [per_leg_model.channels[0].mode_name(m) for m in range(per_leg_model.channels[0].n_modes)]


def test_channel_modes_undo_the_combined_mode_id(per_leg_model):
    split = np.array([[0, 1], [1, 0], [1, 1]])
    combined = np.append(per_leg_model.mode_ids(split), 255)
    np.testing.assert_array_equal(plots.channel_modes(per_leg_model, combined), [*split, [-1, -1]])


def test_offset_histograms_count_in_integers_with_title_n_and_sign(dev_model, dev_recordings, figures):
    result = evaluate(dev_model, dev_recordings[1], start=0.0)
    plots.plot_offsets(result, "unused.png", title="Protocol B")
    [figure] = figures
    title = figure._suptitle.get_text()
    assert title.startswith("Protocol B") and "n = 176 matched events" in title
    for axis in figure.axes:
        ticks = axis.get_yticks()
        assert np.allclose(ticks, np.round(ticks))
        assert "< 0: early" in axis.get_xlabel()
        assert "matched of 44 true" in axis.get_title()


def _transition(source: int, target: int, count: int = 10) -> Transition:
    return Transition(channel=0, source=source, target=target, event="", offset_s=0.0, count=count)


@pytest.mark.parametrize("edges", [
    [(0, 3), (3, 1), (1, 4), (4, 2), (2, 0)],  # a cycle whose numbering zigzags: crossed on a plain circle
    [(0, 2), (2, 1), (1, 2), (2, 3), (3, 0)],  # a mode visited twice per stride (the 500 Hz left leg)
    [(0, 1), (1, 2), (2, 3), (2, 7), (3, 7), (7, 4), (7, 8), (4, 8), (8, 9), (9, 5), (5, 6), (6, 0)],
])
def test_the_transition_graph_is_laid_out_without_crossing_edges(edges):
    transitions = [_transition(a, b) for a, b in edges]
    n_modes = 1 + max(max(edge) for edge in edges)
    order = plots.cycle_order(n_modes, transitions)
    assert sorted(order) == list(range(n_modes))
    assert plots._crossings(order, set(edges))[0] == 0
