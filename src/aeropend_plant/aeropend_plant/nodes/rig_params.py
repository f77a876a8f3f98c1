"""Rig parameters on a ROS node, read-only (physics does not change mid-run).

``rig.name`` picks a shipped rig whose values are the defaults of ``rig.<key>``; a
``--params-file`` (for instance a shipped rig file, or a copy with measured values)
overrides any of them.
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from aeropend_msgs_util.runtime.params import ParameterError, accept_integers

from ..rig import Rig, RigError, builtin_rig_names, rig_defaults, rig_from_params

DEFAULT_RIG = 'breganon2021'


def declare_rig(node: Node, default: str = DEFAULT_RIG) -> Rig:
    """Declare ``rig.*`` on ``node`` and return the validated rig, or raise ParameterError."""
    name = node.declare_parameter(
        'rig.name',
        default,
        ParameterDescriptor(
            description=f'rig to simulate or control; shipped: {", ".join(builtin_rig_names())}',
            read_only=True,
        ),
    ).value
    if name not in builtin_rig_names():
        raise ParameterError(
            f"unknown rig '{name}'; shipped rigs: {builtin_rig_names()} "
            f'(a custom rig is a copy of one with other values)'
        )
    defaults = rig_defaults(name)
    values = {'name': name}
    for key, default_value in defaults.items():
        if key == 'name':
            continue
        accept_integers(node, f'rig.{key}', default_value)
        values[key] = node.declare_parameter(
            f'rig.{key}',
            default_value,
            ParameterDescriptor(
                description=f'{name} rig parameter {key} (SI units)', read_only=True
            ),
        ).value
    try:
        return rig_from_params(values)
    except RigError as exc:
        raise ParameterError(str(exc)) from None
