"""A Foxglove layout for a scenario's graph, built with the SDK's own layout model
(``foxglove.layouts``): the 3-D panel of the rig (``markers``, frame ``world``) beside
plots of θ with r, the torque commanded and applied, the motor voltages, and σ where the
switched controller runs. Topic names are the graph's, so a layout is for one namespace
(``aeropend layout --scenario NAME``); ``foxglove/breganon-pi-step.json`` is the π step's.

In Foxglove: *Layouts* → *Import from file*, then open the bag, or connect to a running
graph's bridge (``aeropend scenario NAME --live``).
"""

from __future__ import annotations

import foxglove.layouts as fl

#: the viz node's frame, in which the 3-D panel shows the rig
FRAME = 'world'


def _plot(title: str, series: list[tuple[str, str]]) -> fl.PlotPanel:
    return fl.PlotPanel(
        title=title,
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(value=path, label=label, timestamp_method='headerStamp')
                for path, label in series
            ],
            show_legend=True,
            legend_display='top',
            x_axis_val='timestamp',
        ),
    )


def scenario_layout(namespace: str, *, voltages: bool = True, switched: bool = False) -> fl.Layout:
    """The layout for a graph in ``namespace`` (e.g. ``/breganon_pi_step``)."""
    ns = namespace.rstrip('/')
    plots = [
        _plot(
            'θ and r [rad]',
            [
                (f'{ns}/encoder.position[0]', 'θ (encoder)'),
                (f'{ns}/reference.position[0]', 'r (reference)'),
            ],
        ),
        _plot(
            'torque [N m]',
            [
                (f'{ns}/torque_command.effort[0]', 'commanded'),
                (f'{ns}/applied_torque.effort[0]', 'applied'),
            ],
        ),
    ]
    if voltages:
        plots.append(
            _plot(
                'motor voltages [V]',
                [
                    (f'{ns}/motor_voltages.effort[0]', 'left'),
                    (f'{ns}/motor_voltages.effort[1]', 'right'),
                ],
            )
        )
    if switched:
        plots.append(
            fl.PlotPanel(
                title='σ (switching index)',
                config=fl.PlotConfig(
                    paths=[
                        fl.PlotSeries(
                            value=f'{ns}/switching_index.data',
                            label='σ',
                            line_interpolation='step',
                        )
                    ],
                    show_legend=True,
                    legend_display='top',
                    x_axis_val='timestamp',
                ),
            )
        )
    scene = fl.ThreeDeePanel(
        title='rig',
        config=fl.ThreeDeeConfig(
            follow_tf=FRAME,
            fixed_frame=FRAME,
            camera_state=fl.ThreeDeeCameraState(distance=1.6, phi=80.0, target=(0.0, 0.0, 0.0)),
            topics={f'{ns}/markers': fl.BaseRendererRosMarkerTopicSettings(visible=True)},
        ),
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction='row',
            items=[
                fl.SplitItem(proportion=1.2, content=scene),
                fl.SplitItem(
                    proportion=1.0,
                    content=fl.SplitContainer(
                        direction='column', items=[fl.SplitItem(content=p) for p in plots]
                    ),
                ),
            ],
        )
    )


def layout_json(scenario) -> str:
    """The layout of a scenario's graph, as the JSON file Foxglove imports."""
    return (
        scenario_layout(
            scenario.namespace,
            voltages=scenario.rig_has_voltages(),
            switched='switched' in scenario.controllers,
        ).to_json()
        + '\n'
    )
