"""Declared, validated ROS parameters for the aeropend nodes.

Every parameter is declared with a descriptor (type, range, description). A set request
is checked in an on-set callback, per value and then as a whole (``validate`` sees the
parameters as they would be after the change), so a bad value is refused with a reason
and changes nothing. Accepted changes reach the node through ``on_change``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter


class ParameterError(ValueError):
    """A parameter given at start-up that the node cannot run with."""


@dataclass(frozen=True)
class Spec:
    """One parameter: its name, default, description and the values it accepts.

    Attributes
    ----------
    name, default, description
        As declared; the default's type is the parameter's type.
    min, max : float, optional
        The accepted range, inclusive; with both, also the descriptor's range.
    choices : tuple of str, optional
        The accepted values of a string parameter.
    read_only : bool
        Set only at start-up.
    check : callable, optional
        A further check of a value: the reason it is refused, or None.
    """

    name: str
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False
    check: Callable[[Any], str | None] | None = None

    def descriptor(self) -> ParameterDescriptor:
        """Return the ParameterDescriptor to declare the parameter with."""
        text = self.description
        if self.choices:
            text += f' (one of: {", ".join(self.choices)})'
        d = ParameterDescriptor(description=text, read_only=self.read_only)
        if self.min is not None and self.max is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                d.integer_range = [
                    IntegerRange(from_value=int(self.min), to_value=int(self.max), step=0)
                ]
            elif isinstance(self.default, float):
                d.floating_point_range = [
                    FloatingPointRange(
                        from_value=float(self.min), to_value=float(self.max), step=0.0
                    )
                ]
        return d

    def reason(self, value: Any) -> str | None:
        """Return why ``value`` is refused, or None."""
        if isinstance(value, float) and not math.isfinite(value):
            return f"'{self.name}' must be finite, got {value}"
        if isinstance(value, (list, tuple)) and any(
            isinstance(v, float) and not math.isfinite(v) for v in value
        ):
            return f"'{self.name}' must hold finite numbers, got {list(value)}"
        if self.choices is not None and value not in self.choices:
            return f"'{self.name}' must be one of {list(self.choices)}, got {value!r}"
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.min is not None and value < self.min:
                return f"'{self.name}' must be >= {self.min}, got {value}"
            if self.max is not None and value > self.max:
                return f"'{self.name}' must be <= {self.max}, got {value}"
        return self.check(value) if self.check else None


def as_double(param: Parameter, default: Any) -> Parameter:
    """Convert an integer (array) given for a double (array) parameter to that double.

    500 means 500.0 for ``rate_hz``, not a type error. Any other parameter is returned
    as it is.
    """
    if isinstance(default, float) and param.type_ == Parameter.Type.INTEGER:
        return Parameter(param.name, value=float(param.value))
    if (
        isinstance(default, list)
        and default
        and isinstance(default[0], float)
        and param.type_ == Parameter.Type.INTEGER_ARRAY
    ):
        return Parameter(param.name, value=[float(v) for v in param.value])
    return param


def accept_integers(node: Node, name: str, default: Any) -> None:
    """Let a double (or double-array) parameter take an integer override at start-up.

    As in ``-p rate_hz:=500`` and ``rate_hz: 500`` in a params file.
    """
    overrides = getattr(node, '_parameter_overrides', {})
    if name in overrides:
        overrides[name] = as_double(overrides[name], default)


class ValidatedParameters:
    """Mixin for rclpy nodes: declare specs, validate at start and on every set request."""

    def declare_validated(self: Node, specs: list[Spec]) -> dict[str, Any]:
        """Declare ``specs`` and validate the values the node starts with.

        Returns
        -------
        dict
            ``{name: value}`` of the parameters declared.

        Raises
        ------
        ParameterError
            A value (given with ``-p`` or a params file) that a spec or :meth:`validate`
            refuses.
        """
        self._specs = getattr(self, '_specs', {})
        if not getattr(self, '_validation_installed', False):
            self.add_pre_set_parameters_callback(self._coerce_integers)
            self.add_on_set_parameters_callback(self._on_set_parameters)
            self.add_post_set_parameters_callback(self._after_set_parameters)
            self._validation_installed = True
        self._declaring = True
        try:
            for spec in specs:
                self._specs[spec.name] = spec
                accept_integers(self, spec.name, spec.default)
                self.declare_parameter(spec.name, spec.default, spec.descriptor())
        finally:
            self._declaring = False
        values = {s.name: self.get_parameter(s.name).value for s in specs}
        for spec in specs:
            why = spec.reason(values[spec.name])
            if why:
                raise ParameterError(why)
        why = self.validate(self.parameter_values())
        if why:
            raise ParameterError(why)
        return values

    def parameter_values(self: Node) -> dict[str, Any]:
        """Return ``{name: value}`` of every validated parameter declared so far."""
        return {
            name: self.get_parameter(name).value
            for name in self._specs
            if self.has_parameter(name)
        }

    def validate(self, values: dict[str, Any]) -> str | None:
        """Cross-parameter check on the would-be values; override in nodes."""
        return None

    def on_change(self, changed: dict[str, Any]) -> None:
        """Apply accepted changes; override in nodes."""

    def _coerce_integers(self, params: list[Parameter]) -> list[Parameter]:
        """``ros2 param set /plant torque_timeout 1`` means 1.0, as ``-p`` does at start."""
        return [
            as_double(p, self._specs[p.name].default) if p.name in self._specs else p
            for p in params
        ]

    def _on_set_parameters(self: Node, params: list[Parameter]) -> SetParametersResult:
        proposed = self.parameter_values()
        for p in params:
            spec = self._specs.get(p.name)
            if spec is None:
                continue
            if p.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(
                    successful=False, reason=f"'{p.name}' cannot be undeclared"
                )
            why = spec.reason(p.value)
            if why:
                return SetParametersResult(successful=False, reason=why)
            proposed[p.name] = p.value
        if self._declaring:
            return SetParametersResult(successful=True)
        why = self.validate(proposed)
        if why:
            return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        if self._declaring:
            return
        changed = {p.name: p.value for p in params if p.name in self._specs}
        if changed:
            self.on_change(changed)


def undeclared_overrides(nodes: list[Node]) -> str:
    """Check for parameters given to these nodes that none of them declares.

    Given with ``-p`` or ``--params-file``. A wrong rig key for a node that has a rig is
    an error: ignored, it would silently simulate another rig (``rig.L1`` where the key
    is ``l1``). Others are only warned about: in a process of several nodes each takes
    the parameters it has, and a rig file given to a node without a rig is harmless.

    Returns
    -------
    str
        The error's text, or ``''`` if there is none.
    """
    declared = {p for n in nodes for p in n._parameters}
    given = {p for n in nodes for p in getattr(n, '_parameter_overrides', {})}
    unknown = sorted(given - declared)
    has_rig = 'rig.name' in declared
    bad_rig = [p for p in unknown if p.startswith('rig.')] if has_rig else []
    if bad_rig:
        rig_keys = sorted(p for p in declared if p.startswith('rig.'))
        return (
            f'unknown rig parameter(s) {", ".join(bad_rig)}; this rig has: {", ".join(rig_keys)}'
        )
    unknown = [p for p in unknown if not p.startswith('rig.')]
    if unknown and nodes:
        nodes[0].get_logger().warning(
            f'ignoring parameter(s) no node here has: {", ".join(unknown)}'
        )
    return ''
