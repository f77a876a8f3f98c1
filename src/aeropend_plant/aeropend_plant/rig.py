"""Aeropendulum rigs: physical parameters, loaded from ROS parameter files and validated.

Both papers reduce to one pendulum equation (Breganon 2021 eq. 2.1, Yamanaka 2024 eq. 1):

    J θ'' = −k_g sin θ − b θ' + τ

- ``two_propeller`` (Breganon 2021, Sec. 2.1): J from eq. 2.5,
  k_g = (m1 l1 + m2 l2) g; two motors with cubic torque→voltage fits (eq. 2.16).
  ``k_g`` may be given instead (> 0): the paper's own numbers disagree about it, the
  identified a2 = 33.257 (eq. 2.15) giving a2 J = 0.9379 N·m against 0.9143 N·m from the
  masses, and a mismatch scenario gives the plant one and the controller the other.
- ``counterweight`` (Yamanaka 2024, Table 1): J = I, k_g = (m1 L1 − m2 L2) g; one
  propeller whose thrust cannot reverse, parameter intervals for the polytope (eq. 7).

A rig file is a ROS parameter file (``/**: ros__parameters: rig: {...}``) so the same file
feeds ``--ros-args --params-file`` and this module. Nodes flatten it to ``rig.<key>``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from aeropend_msgs_util.checks import finite

MODELS = ('two_propeller', 'counterweight')

# key -> (kind, constraint). kind 'float' or 'fit' (4 coefficients) or 'range' ([min, max]).
_SCHEMA: dict[str, dict[str, tuple[str, str]]] = {
    'two_propeller': {
        'm1': ('float', 'positive'),
        'm2': ('float', 'positive'),
        'l1': ('float', 'positive'),
        'l2': ('float', 'positive'),
        'mc': ('float', 'nonnegative'),
        'r1': ('float', 'nonnegative'),
        'r2': ('float', 'nonnegative'),
        'b': ('float', 'nonnegative'),
        'g': ('float', 'positive'),
        'k_g': ('float', 'nonnegative'),
        'left_fit': ('fit', 'increasing'),
        'right_fit': ('fit', 'increasing'),
    },
    'counterweight': {
        'L1': ('float', 'positive'),
        'L2': ('float', 'nonnegative'),
        'm1': ('float', 'positive'),
        'm2': ('float', 'nonnegative'),
        'I': ('float', 'positive'),
        'b': ('float', 'nonnegative'),
        'g': ('float', 'positive'),
        'theta0': ('float', 'angle'),
        'tau_max': ('float', 'positive'),
        'L1_range': ('range', 'positive'),
        'L2_range': ('range', 'nonnegative'),
        'm1_range': ('range', 'positive'),
        'm2_range': ('range', 'nonnegative'),
        'I_range': ('range', 'positive'),
        'b_range': ('range', 'nonnegative'),
    },
}

#: optional keys of every model: key -> (default, lowest, highest, why the bounds)
MOTOR_LAG_MAX_S = 1.0
_OPTIONAL: dict[str, tuple[float, float, float, str]] = {
    'motor_lag': (
        0.0,
        0.0,
        MOTOR_LAG_MAX_S,
        'a propeller spins up in tens of ms; a lag of a second or more is slower than '
        "the rod's own swing (breganon2021: 1.1 s period), not a motor (milliseconds "
        'given as seconds?)',
    ),
}


class RigError(ValueError):
    """A rig file or parameter set is missing a key or holds a bad value."""


def inertia_two_propeller(
    m1: float, m2: float, l1: float, l2: float, mc: float, r1: float, r2: float
) -> float:
    """Breganon 2021 eq. 2.5: rod about its end, point mass at l2, coupling cylinder."""
    return (1.0 / 3.0) * m1 * (2.0 * l1) ** 2 + m2 * l2**2 + 0.5 * mc * (r1**2 + r2**2)


@dataclass(frozen=True)
class Rig:
    """A validated rig; ``J``, ``k_g`` and ``b`` are all the plant model needs."""

    name: str
    model: str
    params: Mapping[str, Any] = field(repr=False)
    J: float
    k_g: float
    b: float

    @property
    def left_fit(self) -> tuple[float, ...] | None:
        """The left motor's cubic torque→voltage fit (eq. 2.16), or None."""
        return self.params.get('left_fit')

    @property
    def right_fit(self) -> tuple[float, ...] | None:
        """The right motor's cubic torque→voltage fit (eq. 2.16), or None."""
        return self.params.get('right_fit')

    @property
    def has_voltage_model(self) -> bool:
        """Whether both fits are given, so the motors take voltages."""
        return self.left_fit is not None and self.right_fit is not None

    @property
    def tau_max(self) -> float | None:
        """The largest torque the propeller gives (counterweight rig), N m, or None."""
        return self.params.get('tau_max')

    @property
    def motor_lag(self) -> float:
        """The thrust's first-order time constant [s] (0: the papers' instant thrust).

        The torque the propellers give follows the motors' torque through
        1/(motor_lag s + 1): a propeller's spin-up (issue 21). Not in either paper.
        """
        return self.params.get('motor_lag', 0.0)

    @property
    def theta0(self) -> float | None:
        """The operating point of the linearization (Yamanaka 2024 eq. 2), rad, or None."""
        return self.params.get('theta0')

    def as_parameters(self) -> dict[str, Any]:
        """Flat ``rig.<key>`` mapping, the form ROS nodes declare."""
        out: dict[str, Any] = {'rig.name': self.name, 'rig.model': self.model}
        for key, value in self.params.items():
            out[f'rig.{key}'] = list(value) if isinstance(value, tuple) else value
        return out


def _number(key: str, value: Any) -> float:
    try:
        return finite(f"rig parameter '{key}'", value)
    except ValueError as exc:
        raise RigError(str(exc)) from None


def _check(key: str, value: float, constraint: str) -> None:
    if constraint == 'positive' and not value > 0.0:
        raise RigError(f"rig parameter '{key}' must be > 0, got {value!r}")
    if constraint == 'nonnegative' and not value >= 0.0:
        raise RigError(f"rig parameter '{key}' must be >= 0, got {value!r}")
    if constraint == 'angle' and not -math.pi <= value <= math.pi:
        raise RigError(f"rig parameter '{key}' must lie in [-pi, pi], got {value!r}")


def _fit(key: str, value: Any) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != 4:
        raise RigError(
            f"rig parameter '{key}' must be 4 cubic coefficients "
            f'(highest power first), got {value!r}'
        )
    c3, c2, c1, c0 = (_number(f'{key}[{i}]', v) for i, v in enumerate(value))
    # V'(τ) = 3c3 τ² + 2c2 τ + c1 > 0 for every τ: the inverse (voltage→torque) is unique.
    if not (c3 > 0.0 and c1 > 0.0 and (2.0 * c2) ** 2 - 12.0 * c3 * c1 < 0.0):
        raise RigError(
            f"rig parameter '{key}' must be a strictly increasing cubic "
            f'(c3 > 0, c2^2 < 3 c3 c1), got {value!r}'
        )
    return (c3, c2, c1, c0)


def _range(key: str, value: Any, constraint: str) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise RigError(f"rig parameter '{key}' must be [min, max], got {value!r}")
    lo, hi = (_number(f'{key}[{i}]', v) for i, v in enumerate(value))
    _check(f'{key}[0]', lo, constraint)
    if not lo <= hi:
        raise RigError(f"rig parameter '{key}' must have min <= max, got {value!r}")
    return (lo, hi)


def rig_from_params(params: Mapping[str, Any]) -> Rig:
    """Validate a rig mapping (keys with or without the ``rig.`` prefix) into a Rig."""
    flat = {k[4:] if k.startswith('rig.') else k: v for k, v in params.items()}
    name = flat.get('name')
    if not isinstance(name, str) or not name:
        raise RigError("rig parameter 'name' must be a non-empty string")
    model = flat.get('model')
    if model not in MODELS:
        raise RigError(f"rig parameter 'model' must be one of {MODELS}, got {model!r}")
    values: dict[str, Any] = {}
    for key, (kind, constraint) in _SCHEMA[model].items():
        if key not in flat:
            raise RigError(f"rig '{name}' is missing parameter '{key}'")
        if kind == 'float':
            values[key] = _number(key, flat[key])
            _check(key, values[key], constraint)
        elif kind == 'fit':
            values[key] = _fit(key, flat[key])
        else:
            values[key] = _range(key, flat[key], constraint)
    for key, (default, lo, hi, why) in _OPTIONAL.items():
        values[key] = _number(key, flat[key]) if key in flat else default
        if not lo <= values[key] <= hi:
            raise RigError(
                f"rig parameter '{key}' must lie in [{lo:g}, {hi:g}], got {values[key]!r}: {why}"
            )
    unknown = set(flat) - set(_SCHEMA[model]) - set(_OPTIONAL) - {'name', 'model'}
    if unknown:
        raise RigError(f"rig '{name}' has unknown parameters {sorted(unknown)}")

    if model == 'two_propeller':
        J = inertia_two_propeller(
            values['m1'],
            values['m2'],
            values['l1'],
            values['l2'],
            values['mc'],
            values['r1'],
            values['r2'],
        )
        k_g = values['k_g'] or (
            (values['m1'] * values['l1'] + values['m2'] * values['l2']) * values['g']
        )
    else:
        J = values['I']
        k_g = (values['m1'] * values['L1'] - values['m2'] * values['L2']) * values['g']
        for key in ('L1', 'L2', 'm1', 'm2', 'I', 'b'):
            lo, hi = values[f'{key}_range']
            if not lo <= values[key] <= hi:
                raise RigError(
                    f"rig parameter '{key}' = {values[key]} lies outside "
                    f"'{key}_range' [{lo}, {hi}]"
                )
    if not J > 0.0:
        raise RigError(f"rig '{name}' has zero inertia J = {J!r}")
    return Rig(name=name, model=model, params=values, J=J, k_g=k_g, b=values['b'])


def _rig_mapping_from_yaml(text: str, source: str) -> dict[str, Any]:
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RigError(f'{source}: not valid YAML: {exc}') from None
    try:
        (section,) = doc.values()
        rig = section['ros__parameters']['rig']
    except (AttributeError, KeyError, TypeError, ValueError):
        raise RigError(f"{source}: expected '/**: ros__parameters: rig: {{...}}'") from None
    if not isinstance(rig, dict):
        raise RigError(f"{source}: 'rig' must be a mapping")
    return rig


def builtin_rig_names() -> list[str]:
    """Names of the rig files shipped in this package."""
    folder = resources.files(__package__) / 'rigs'
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith('.yaml'))


def rig_file_text(name: str) -> str:
    """Text of a shipped rig file."""
    if name not in builtin_rig_names():
        raise RigError(f"unknown rig '{name}'; known rigs: {builtin_rig_names()}")
    return (resources.files(__package__) / 'rigs' / f'{name}.yaml').read_text()


def rig_defaults(name: str) -> dict[str, Any]:
    """Return the shipped rig's parameters as a plain mapping (no ``rig.`` prefix)."""
    return _rig_mapping_from_yaml(rig_file_text(name), f'rig {name}')


def load_rig(name_or_path: str | Path) -> Rig:
    """Load a shipped rig by name, or a rig parameter file by path.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A shipped rig's name (``breganon2021``, ``yamanaka2024``: the package's ``rigs/``), or the
        path of a rig parameter file (``/**: ros__parameters: rig: {...}``).

    Returns
    -------
    Rig

    Raises
    ------
    RigError
        For an unknown name, an unreadable file, or a missing or bad parameter.

    Examples
    --------
    >>> from aeropend_plant.rig import load_rig
    >>> rig = load_rig('breganon2021')
    >>> rig.model, rig.has_voltage_model
    ('two_propeller', True)
    >>> print(f'J = {rig.J:.4f} kg m^2, k_g = {rig.k_g:.4f} N m, b = {rig.b:.4f} N m s')
    J = 0.0282 kg m^2, k_g = 0.9143 N m, b = 0.0086 N m s
    """
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml') or path.exists():
        try:
            text = path.read_text()
        except OSError as exc:
            raise RigError(f'{path}: cannot read rig file: {exc.strerror}') from None
        mapping = _rig_mapping_from_yaml(text, str(path))
        try:
            return rig_from_params(mapping)
        except RigError as exc:
            raise RigError(f'{path}: {exc}') from None
    return rig_from_params(rig_defaults(str(name_or_path)))
