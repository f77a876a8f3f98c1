"""The scenario figure (``plot_bag``, what a run writes as figure.png): every axis label is
drawn inside the figure (issue 24: the torque label was clipped at the left edge once the
torque went negative and its tick labels grew wider than the other panels')."""

import dataclasses

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

from aeropend_bringup.bagtools import analysis  # noqa: E402
from aeropend_bringup.scenario import load_scenario, run  # noqa: E402


def test_no_axis_label_is_clipped(tmp_path, ros_domain, monkeypatch):
    sc = dataclasses.replace(load_scenario('breganon-pi-step'), duration=3.5)
    bag = run(sc, tmp_path / 'run', in_process=True, log=lambda *_: None)
    figures = []
    monkeypatch.setattr(plt, 'close', figures.append)  # (kept open to measure)
    analysis.plot_bag(bag, tmp_path / 'figure.png')
    (fig,) = figures
    renderer = fig.canvas.get_renderer()
    width, height = fig.bbox.width, fig.bbox.height
    labels = [a.yaxis.label for a in fig.axes] + [fig.axes[-1].xaxis.label]
    assert 'torque [N·m]' in [label.get_text() for label in labels]
    torque = [a for a in fig.axes if a.get_ylabel().startswith('torque')][0]
    assert min(torque.get_ylim()) < -0.1  # (the case that clipped: negative torques)
    for label in labels:
        box = label.get_window_extent(renderer)
        assert box.x0 >= 0 and box.x1 <= width and box.y0 >= 0 and box.y1 <= height, (
            label.get_text(),
            box,
        )
    monkeypatch.undo()
    plt.close(fig)
