"""Checks of plain numeric inputs, shared by the ROS-free modules.

The rig, identification, hinf and switched modules check their arguments here, so that a
bad argument reads the same everywhere: a ValueError naming the argument and the value it
got.
"""

from __future__ import annotations

import math
import numbers

import numpy as np


def finite(name: str, value) -> float:
    """Return ``value`` as a float, unless it is not a finite real number.

    Parameters
    ----------
    name : str
        The argument's name, for the error message.
    value : object
        A real number; a 0-d numpy array is one, a bool or a string is not.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        If ``value`` is not a real number or not finite.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f'{name} must be a real number, got {value!r}')
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return v


def positive(name: str, value) -> float:
    """Return ``value`` as a float, unless it is not finite and > 0 (see :func:`finite`)."""
    v = finite(name, value)
    if not v > 0.0:
        raise ValueError(f'{name} must be > 0, got {value!r}')
    return v


def non_negative(name: str, value) -> float:
    """Return ``value`` as a float, unless it is not finite and >= 0 (see :func:`finite`)."""
    v = finite(name, value)
    if not v >= 0.0:
        raise ValueError(f'{name} must be >= 0, got {value!r}')
    return v
