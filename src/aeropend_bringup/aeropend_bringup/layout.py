"""A Foxglove layout for a scenario's graph, built with the SDK's own layout model.

With ``foxglove.layouts``: the 3-D panel of the rig (``markers``, frame ``world``, seen along
the pivot axis), a Parameters panel and a Publish panel for the reference (live, through
the bridge), beside plots of θ with r, the torque commanded and applied, the motor
voltages, and σ where the switched controller runs. Topic names are the graph's, so a
layout is for one namespace (``aeropend layout --scenario NAME``);
``foxglove/breganon-pi-step.json`` is the π step's. The file is the exported layout data
the apps import (:mod:`.layout_data`).

In Foxglove or Lichtblick: *Layouts* → *Import from file*, then open the bag, or connect
to a running graph's bridge (``aeropend scenario NAME --live``).
"""

from __future__ import annotations

import json

import foxglove.layouts as fl

from .layout_data import layout_data

#: the viz node's frame, in which the 3-D panel shows the rig
FRAME = 'world'
#: the camera on the pivot axis (drawing.py: the axis is +y, x to the right, z up): the 3-D
#: panel's spherical angles are taken about z (phi from +z, thetaOffset about it, 0 = the
#: camera on -y looking along +y), so phi 90 and thetaOffset 0 is a side view of the swing
#: plane, as the GIF draws it (the panel's default thetaOffset, 45, is not)
CAMERA = fl.ThreeDeeCameraState(
    distance=1.8,
    perspective=True,
    phi=90.0,
    theta_offset=0.0,
    target=(0.0, 0.0, 0.0),
    target_offset=(0.0, 0.0, 0.0),
    target_orientation=(0.0, 0.0, 0.0, 1.0),
    fovy=45.0,
    near=0.01,
    far=100.0,
)
#: what the Publish panel sends on ``reference``: the pivot's angle [rad] (its stamp is
#: the bridge's to set: the app sends what it is given)
REFERENCE_VALUE = {'name': ['pivot'], 'position': [1.0], 'velocity': [], 'effort': []}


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
    """Build the layout for a graph in ``namespace`` (e.g. ``/breganon_pi_step``).

    Parameters
    ----------
    namespace : str
        The graph's namespace; every topic of the layout is under it.
    voltages : bool
        Plot the motor voltages (a rig with a voltage model).
    switched : bool
        Plot σ, the switched controller's index.

    Returns
    -------
    foxglove.layouts.Layout
    """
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
            camera_state=CAMERA,
            topics={f'{ns}/markers': fl.BaseRendererRosMarkerTopicSettings(visible=True)},
        ),
    )
    controls = fl.SplitContainer(
        direction='row',
        items=[
            fl.SplitItem(content=fl.ParametersPanel(title='parameters')),
            fl.SplitItem(
                content=fl.PublishPanel(
                    title='reference',
                    config=fl.PublishConfig(
                        topic_name=f'{ns}/reference',
                        datatype='sensor_msgs/msg/JointState',
                        button_text='publish r',
                        advanced_view=True,
                        value=json.dumps(REFERENCE_VALUE),
                    ),
                )
            ),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction='row',
            items=[
                fl.SplitItem(
                    proportion=1.2,
                    content=fl.SplitContainer(
                        direction='column',
                        items=[
                            fl.SplitItem(proportion=2.0, content=scene),
                            fl.SplitItem(proportion=1.0, content=controls),
                        ],
                    ),
                ),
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
    """Return the layout of a scenario's graph, as the JSON file the apps import."""
    layout = scenario_layout(
        scenario.namespace,
        voltages=scenario.rig_has_voltages(),
        switched='switched' in scenario.controllers,
    )
    return json.dumps(layout_data(layout), indent=2, ensure_ascii=False) + '\n'
