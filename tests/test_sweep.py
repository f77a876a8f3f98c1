"""Robustness sweep: the corners of the box, and the sweep's bookkeeping on a few runs."""

import itertools

import pytest

from aeropend_control.studies import sweep
from aeropend_plant.rig import load_rig


def test_corners_are_the_64_vertices_of_the_parameter_box():
    rig = load_rig('yamanaka2024')
    corners = sweep.corner_rigs(rig)
    assert len(corners) == 64
    seen = {tuple(c.params[k] for k in sweep.UNCERTAIN) for c in corners}
    expected = set(itertools.product(*(rig.params[f'{k}_range'] for k in sweep.UNCERTAIN)))
    assert seen == expected
    # k_g = (m1 L1 - m2 L2) g spans its extremes at two of the corners.
    kg = sorted(c.k_g for c in corners)
    p = rig.params
    assert kg[0] == pytest.approx(
        (p['m1_range'][0] * p['L1_range'][0] - p['m2_range'][1] * p['L2_range'][1]) * p['g']
    )
    assert kg[-1] == pytest.approx(
        (p['m1_range'][1] * p['L1_range'][1] - p['m2_range'][0] * p['L2_range'][0]) * p['g']
    )


def test_random_draws_lie_inside_the_box_and_repeat_with_the_seed():
    rig = load_rig('yamanaka2024')
    a, b = sweep.random_rigs(rig, 5, seed=3), sweep.random_rigs(rig, 5, seed=3)
    assert [r.params for r in a] == [r.params for r in b]
    for r in a:
        for k in sweep.UNCERTAIN:
            lo, hi = rig.params[f'{k}_range']
            assert lo <= r.params[k] <= hi


def test_sweep_reports_worst_cases_per_controller_and_u0():
    rig = load_rig('yamanaka2024')
    cases = sweep.sweep(
        rig, n_random=2, duration=14.0, corners=False, workers=1, names=('switched-published',)
    )
    assert len(cases) == 2 * 3  # 2 draws x 3 u0 values
    rows = sweep.worst_cases(cases)
    assert [(r['controller'], r['u0']) for r in rows] == [
        ('switched-published', 'nominal'),
        ('switched-published', 'u0max'),
        ('switched-published', 'u0min'),
    ]
    for r in rows:
        assert r['runs'] == 2
        # Inside the box the published gains still track the 0.1745 rad step: the
        # integrator leaves a small error 4 s after it (Sec. 4 reports robust tracking).
        assert r['worst_final_error'] < 0.02
        assert r['worst_overshoot_percent'] < 10.0


def test_sweep_needs_a_rig_with_intervals():
    with pytest.raises(ValueError, match='intervals'):
        sweep.sweep(load_rig('breganon2021'))


def test_a_table_row_without_its_final_error_is_refused(tmp_path):
    # overshoot and settling may be empty (None); the final error never is: read as None
    # it made a Case that worst_cases() could not compare (a TypeError, not a line)
    params = ['0.1'] * len(sweep.UNCERTAIN)
    table = tmp_path / sweep.TABLE
    table.write_text(
        ','.join(sweep.COLUMNS)
        + '\n'
        + ','.join(['corner 0', *params, 'hinf', '-', '', '1.5', '0.01'])
        + '\n'
        + ','.join(['corner 1', *params, 'hinf', '-', '2.0', '', ''])
        + '\n'
    )
    with pytest.raises(sweep.StudyError, match='line 3 holds a cell that is not a number'):
        sweep.read_table(table)
    table.write_text('\n'.join(table.read_text().splitlines()[:2]) + '\n')
    (case,) = sweep.read_table(table)
    assert (case.overshoot, case.settling, case.final_error) == (None, 1.5, 0.01)
