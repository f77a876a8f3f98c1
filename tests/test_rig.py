"""Tests for aeropend_plant.rig: shipped rigs against the papers, validation, loading.

Papers: Breganon 2021 (eq. 2.1, 2.5, 2.15) for ``breganon2021``; Yamanaka 2024 (Table 1,
eq. 1, eq. 16) for ``yamanaka2024``.
"""

import math

import pytest

from aeropend_plant.rig import (
    Rig,
    RigError,
    builtin_rig_names,
    inertia_two_propeller,
    load_rig,
    rig_defaults,
    rig_from_params,
)

# Breganon 2021 Sec. 2.1 values, typed in from the paper (not read from the rig file).
B = dict(m1=0.02, m2=0.295, l1=0.1465, l2=0.306, mc=0.045, r1=0.02, r2=0.004, b=0.0086, g=9.81)
# Yamanaka 2024 Table 1 (mm -> m, g -> kg).
Y = dict(L1=0.20185, L2=0.08548, m1=0.11827, m2=0.10859, I=0.0065, b=0.0098, g=9.81)


def params(rig_name, /, **changes):
    """The shipped rig's mapping with some keys changed (value None removes the key)."""
    p = dict(rig_defaults(rig_name))
    for key, value in changes.items():
        if value is None:
            p.pop(key)
        else:
            p[key] = value
    return p


def error(rig_name, /, **changes):
    with pytest.raises(RigError) as exc:
        rig_from_params(params(rig_name, **changes))
    return str(exc.value)


# --- breganon2021 against the paper --------------------------------------------------


def test_builtin_rigs_listed():
    assert {'breganon2021', 'yamanaka2024'} <= set(builtin_rig_names())


def test_breganon_inertia_matches_eq_2_5_by_hand():
    rig = load_rig('breganon2021')
    # eq. 2.5 term by term: rod (1/3) m1 (2 l1)^2, point mass m2 l2^2, cylinder
    # (1/2) mc (r1^2 + r2^2).
    rod = 0.02 / 3.0 * (2 * 0.1465) ** 2  # 5.72327e-4
    mass = 0.295 * 0.306**2  # 2.762262e-2
    cyl = 0.5 * 0.045 * (0.02**2 + 0.004**2)  # 9.36e-6
    assert rod == pytest.approx(5.7232667e-4, rel=1e-7)
    assert mass == pytest.approx(2.762262e-2, rel=1e-7)
    assert cyl == pytest.approx(9.36e-6, rel=1e-9)
    assert rig.J == pytest.approx(rod + mass + cyl, rel=1e-14)
    assert inertia_two_propeller(
        **{k: B[k] for k in ('m1', 'm2', 'l1', 'l2', 'mc', 'r1', 'r2')}
    ) == pytest.approx(rig.J, rel=1e-14)


def test_breganon_inertia_matches_printed_value():
    # Paper after eq. 2.4: J = 0.0282 kg m^2, printed to 4 decimals -> |J - 0.0282| <= 5e-5.
    rig = load_rig('breganon2021')
    assert abs(rig.J - 0.0282) <= 0.5e-4
    assert round(rig.J, 4) == 0.0282


def test_breganon_transfer_function_coefficients_eq_2_15():
    # G_n(s) = (1/J) / (s^2 + (b/J) s) = 35.46 / (s^2 + 0.305 s), printed precision.
    rig = load_rig('breganon2021')
    assert abs(1.0 / rig.J - 35.46) <= 0.005
    assert abs(rig.b / rig.J - 0.305) <= 0.0005
    assert rig.b == pytest.approx(0.0086, abs=0)


def test_breganon_gravity_coefficient():
    rig = load_rig('breganon2021')
    k_g = (B['m1'] * B['l1'] + B['m2'] * B['l2']) * B['g']
    assert k_g == pytest.approx(0.914292, rel=1e-12)  # (0.00293 + 0.09027) * 9.81
    assert rig.k_g == pytest.approx(k_g, rel=1e-14)


def test_breganon_params_are_the_papers():
    rig = load_rig('breganon2021')
    for key, value in B.items():
        assert rig.params[key] == value, key
    assert rig.left_fit == (24.1725, -16.6195, 10.7176, 0.0839)  # eq. 2.16
    assert rig.right_fit == (33.1576, -28.5849, 13.5630, -0.05)
    assert rig.has_voltage_model
    assert rig.model == 'two_propeller'
    assert rig.tau_max is None and rig.theta0 is None


# --- yamanaka2024 against the paper --------------------------------------------------


def test_yamanaka_inertia_and_gravity_coefficient():
    rig = load_rig('yamanaka2024')
    assert rig.model == 'counterweight'
    assert rig.J == 0.0065  # J = I from Table 1
    k_g = (Y['m1'] * Y['L1'] - Y['m2'] * Y['L2']) * Y['g']  # eq. 1: (m1 L1 - m2 L2) g
    assert k_g == pytest.approx(0.143133063, rel=1e-9)
    assert rig.k_g == pytest.approx(k_g, rel=1e-14)
    assert rig.b == 0.0098
    assert not rig.has_voltage_model


def test_yamanaka_operating_torque_eq_16():
    # eq. 16: u0 = -g (-m1 L1 + m2 L2) sin(theta0) = k_g sin(theta0), printed 0.0716 N m.
    rig = load_rig('yamanaka2024')
    assert rig.theta0 == 0.5236
    assert abs(rig.k_g * math.sin(rig.theta0) - 0.0716) <= 0.5e-4


def test_yamanaka_ranges_are_the_papers():
    # Intervals printed above eq. 7 (mm -> m, g -> kg).
    rig = load_rig('yamanaka2024')
    expected = {
        'L1_range': (0.1817, 0.2220),
        'L2_range': (0.0769, 0.0940),
        'm1_range': (0.1065, 0.1301),
        'm2_range': (0.0977, 0.1194),
        'I_range': (0.0058, 0.0071),
        'b_range': (0.0088, 0.0108),
    }
    for key, value in expected.items():
        assert rig.params[key] == pytest.approx(value, abs=1e-12), key
    for key, value in Y.items():
        assert rig.params[key] == value, key


# --- validation: every error names the key -------------------------------------------


@pytest.mark.parametrize(
    'name,key',
    [
        ('breganon2021', 'm1'),
        ('breganon2021', 'l2'),
        ('breganon2021', 'b'),
        ('yamanaka2024', 'I'),
        ('yamanaka2024', 'm2'),
    ],
)
def test_negative_value_names_key(name, key):
    assert f"'{key}'" in error(name, **{key: -0.01})


def test_zero_inertia_yamanaka_is_rejected_with_clear_message():
    msg = error('yamanaka2024', I=0.0)
    assert "'I'" in msg and '> 0' in msg
    # Even with a range that admits 0, I = 0 is refused (before the range test).
    msg = error('yamanaka2024', I=0, I_range=[0.0, 0.0071])
    assert "'I'" in msg and '> 0' in msg


def test_zero_inertia_two_propeller_guard():
    # Positive but tiny values whose products underflow to J = 0.0 reach the J > 0 guard.
    tiny = 1e-110
    msg = error('breganon2021', m1=tiny, m2=tiny, l1=tiny, l2=tiny, mc=0.0)
    assert 'zero inertia' in msg and 'breganon2021' in msg


def test_zero_allowed_where_nonnegative():
    rig = rig_from_params(params('breganon2021', b=0.0, mc=0.0, r1=0.0, r2=0.0))
    assert rig.b == 0.0
    assert rig.J == pytest.approx(0.02 / 3 * 0.293**2 + 0.295 * 0.306**2, rel=1e-14)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_names_key(bad):
    msg = error('breganon2021', l1=bad)
    assert "'l1'" in msg and 'finite' in msg


def test_missing_key_names_key():
    msg = error('breganon2021', mc=None)
    assert "'mc'" in msg and 'missing' in msg
    msg = error('yamanaka2024', b_range=None)
    assert "'b_range'" in msg and 'missing' in msg


@pytest.mark.parametrize('bad', ['0.02', True, False, None, [0.02]])
def test_wrong_type_names_key(bad):
    p = params('breganon2021')
    p['m1'] = bad
    with pytest.raises(RigError) as exc:
        rig_from_params(p)
    assert "'m1'" in str(exc.value) and 'number' in str(exc.value)


def test_int_is_accepted_as_number():
    rig = rig_from_params(params('breganon2021', g=10))
    assert rig.params['g'] == 10.0 and isinstance(rig.params['g'], float)


def test_unknown_key_named():
    msg = error('breganon2021', tau_max=0.3)  # a counterweight key on a two-propeller rig
    assert "'tau_max'" in msg and 'unknown' in msg


def test_name_and_model_checked():
    with pytest.raises(RigError, match="'name'"):
        rig_from_params(params('breganon2021', name=''))
    with pytest.raises(RigError, match="'model'"):
        rig_from_params(params('breganon2021', model='three_propeller'))


def test_rig_prefix_accepted():
    flat = {f'rig.{k}': v for k, v in params('yamanaka2024').items()}
    assert rig_from_params(flat).J == 0.0065


@pytest.mark.parametrize(
    'fit',
    [
        [24.1725, -40.0, 10.7176, 0.0839],  # c2^2 = 1600 > 3 c3 c1 = 777: V' < 0 near 0.55
        [-1.0, 0.0, 1.0, 0.0],  # c3 < 0: decreasing for large tau
        [1.0, 0.0, 0.0, 0.0],  # V' = 3 tau^2 vanishes at 0: not strictly
        [1.0, 3.0, 3.0, 0.0],  # (tau + 1)^3: c2^2 == 3 c3 c1, V'(-1) = 0
    ],
)
def test_non_monotone_fit_rejected(fit):
    msg = error('breganon2021', right_fit=fit)
    assert "'right_fit'" in msg and 'increasing' in msg


def test_monotone_fit_just_inside_boundary_accepted():
    # c2^2 = 2.999 < 3: V' > 0 everywhere.
    c2 = math.sqrt(2.999)
    rig = rig_from_params(params('breganon2021', left_fit=[1.0, c2, 1.0, 0.0]))
    assert rig.left_fit == (1.0, c2, 1.0, 0.0)


@pytest.mark.parametrize(
    'fit,part',
    [
        ([1.0, 2.0, 3.0], '4 cubic'),
        ('1 2 3 4', '4 cubic'),
        ([1.0, 'x', 3.0, 4.0], "'left_fit[1]'"),
        ([1.0, 0.0, math.nan, 0.0], "'left_fit[2]'"),
    ],
)
def test_malformed_fit_named(fit, part):
    assert part in error('breganon2021', left_fit=fit)


def test_nominal_outside_range_named():
    msg = error('yamanaka2024', L1=0.25)
    assert "'L1'" in msg and "'L1_range'" in msg and 'outside' in msg
    msg = error('yamanaka2024', b=0.0087)  # just below b_range[0] = 0.0088
    assert "'b'" in msg and "'b_range'" in msg
    # The interval ends themselves are admissible.
    assert rig_from_params(params('yamanaka2024', b=0.0108)).b == 0.0108


@pytest.mark.parametrize(
    'rng,part',
    [
        ([0.0071, 0.0058], 'min <= max'),
        ([0.0058], '[min, max]'),
        ([-0.001, 0.0071], "'I_range[0]'"),
        ([0.0058, math.nan], "'I_range[1]'"),
    ],
)
def test_bad_range_named(rng, part):
    msg = error('yamanaka2024', I_range=rng)
    assert part in msg


def test_theta0_outside_pi_named():
    msg = error('yamanaka2024', theta0=3.2)
    assert "'theta0'" in msg and 'pi' in msg
    assert rig_from_params(params('yamanaka2024', theta0=-math.pi)).theta0 == -math.pi


# --- loading from files ------------------------------------------------------------


def rig_yaml(**changes):
    p = params('yamanaka2024', **changes)
    lines = '\n'.join(
        f'      {k}: {list(v) if isinstance(v, (list, tuple)) else v}' for k, v in p.items()
    )
    return '/**:\n  ros__parameters:\n    rig:\n' + lines + '\n'


def test_load_rig_from_path(tmp_path):
    path = tmp_path / 'custom.yaml'
    path.write_text(rig_yaml(name='custom', I=0.007))
    rig = load_rig(path)
    assert rig.name == 'custom' and rig.J == 0.007
    assert rig.k_g == pytest.approx(load_rig('yamanaka2024').k_g, rel=1e-15)
    assert load_rig(str(path)).J == 0.007


def test_load_rig_missing_file_names_file(tmp_path):
    path = tmp_path / 'nope.yaml'
    with pytest.raises(RigError) as exc:
        load_rig(path)
    assert str(path) in str(exc.value) and 'cannot read' in str(exc.value)


def test_load_rig_corrupt_yaml_names_file(tmp_path):
    path = tmp_path / 'corrupt.yaml'
    path.write_text('/**:\n  ros__parameters:\n    rig: {name: x, [\n')
    with pytest.raises(RigError) as exc:
        load_rig(path)
    assert str(path) in str(exc.value) and 'YAML' in str(exc.value)


@pytest.mark.parametrize(
    'text',
    [
        '',
        'just a string\n',
        '/**:\n  other: 1\n',
        '/**:\n  ros__parameters:\n    rig: [1, 2]\n',
        'a: {ros__parameters: {rig: {}}}\nb: 1\n',
    ],
)
def test_load_rig_wrong_structure_names_file(tmp_path, text):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(RigError) as exc:
        load_rig(path)
    assert str(path) in str(exc.value)


def test_load_rig_unknown_name():
    with pytest.raises(RigError, match="unknown rig 'no_such_rig'"):
        load_rig('no_such_rig')


def test_shipped_file_text_is_ros_params_file():
    from aeropend_plant.rig import rig_file_text

    text = rig_file_text('breganon2021')
    assert text.lstrip().startswith('#') and '/**:' in text and 'ros__parameters' in text


# --- round trip ----------------------------------------------------------------------


@pytest.mark.parametrize('name', ['breganon2021', 'yamanaka2024'])
def test_as_parameters_round_trip(name):
    rig = load_rig(name)
    flat = rig.as_parameters()
    assert all(k.startswith('rig.') for k in flat)
    assert flat['rig.name'] == name
    # Sequences come out as lists (what ROS parameters hold), not tuples.
    assert all(not isinstance(v, tuple) for v in flat.values())
    again = rig_from_params(flat)
    assert isinstance(again, Rig)
    assert again == rig  # dataclass equality: name, model, J, k_g, b
    assert dict(again.params) == dict(rig.params)
    assert again.as_parameters() == flat


# --- motor lag (issue 21) -------------------------------------------------------------


@pytest.mark.parametrize('name', ['breganon2021', 'yamanaka2024'])
def test_motor_lag_is_off_in_the_shipped_rigs(name):
    # The papers' thrust is instant: every number they print stays.
    assert load_rig(name).motor_lag == 0.0
    # A rig file from before the option (no 'motor_lag') loads, with no lag.
    assert rig_from_params(params(name, motor_lag=None)).motor_lag == 0.0


def test_motor_lag_is_taken():
    rig = rig_from_params(params('breganon2021', motor_lag=0.05))
    assert rig.motor_lag == 0.05
    assert rig.as_parameters()['rig.motor_lag'] == 0.05


@pytest.mark.parametrize('bad', [-0.01, 1.5, 50.0])
def test_motor_lag_out_of_range_says_why(bad):
    msg = error('breganon2021', motor_lag=bad)
    assert "'motor_lag'" in msg and '[0, 1]' in msg and 'propeller' in msg


@pytest.mark.parametrize('bad', [math.nan, math.inf, '0.05', True])
def test_motor_lag_must_be_a_finite_number(bad):
    assert "'motor_lag'" in error('yamanaka2024', motor_lag=bad)
