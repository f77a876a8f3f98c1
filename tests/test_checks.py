"""The shared numeric-argument checks (aeropend_msgs_util.checks)."""

import math

import numpy as np
import pytest

from aeropend_control import hinf, switched
from aeropend_msgs_util.checks import finite, non_negative, positive


@pytest.mark.parametrize('value', [1, 2.5, np.float64(0.5), np.int32(3), np.array(1.5)])
def test_real_numbers_pass_as_floats(value):
    out = finite('x', value)
    assert type(out) is float and out == float(value)


@pytest.mark.parametrize(
    'value, message',
    [
        (True, 'x must be a real number'),
        ('1.5', 'x must be a real number'),
        (None, 'x must be a real number'),
        (np.array([1.0, 2.0]), 'x must be a real number'),
        (math.nan, 'x must be finite'),
        (-math.inf, 'x must be finite'),
    ],
)
def test_anything_else_is_a_clear_error(value, message):
    with pytest.raises(ValueError, match=f'^{message}'):
        finite('x', value)


def test_sign_checks():
    assert non_negative('x', 0.0) == 0.0
    with pytest.raises(ValueError, match='x must be > 0, got 0.0'):
        positive('x', 0.0)
    with pytest.raises(ValueError, match='x must be >= 0, got -1'):
        non_negative('x', -1)


def test_the_designs_use_them():
    # one wording in both design modules (they once had copies of their own)
    with pytest.raises(ValueError, match='^J must be > 0'):
        hinf.nominal_plant(J=0.0, b=0.01)
    with pytest.raises(ValueError, match='^J must be > 0'):
        switched.augmented_matrices(k_g=0.1, J=0.0, b=0.01, theta0=0.3)
