"""The batch simulator against the one-case one, and the sweep built on it: the same table
from one process, two, and a Dask cluster; resumed from a partial table."""

import copy
import csv
import multiprocessing
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from aeropend_control.reference import make_profile
from aeropend_control.simulation import batch, simulate
from aeropend_control.studies import sweep
from aeropend_plant.rig import load_rig

RIG = load_rig('yamanaka2024')
DT = 1e-3
#: eq. 17's first step (0.3490 -> 0.5235 rad), 1 s after the start rather than 10 (512
#: one-case runs at about 25 000 steps/s take 20 s per second of it): each controller's
#: transient at every corner, the step, and 2 s of tracking after it
DURATION = 3.0


def _profile():
    initial, first = sweep.EQ17[2], sweep.EQ17[1][0]
    return make_profile([1.0], [first], initial), initial


def _one_case(job):
    controller, corner = job
    profile, initial = _profile()
    # a fresh copy: jobs pickled together share one object
    res = simulate(
        sweep.corner_rigs(RIG)[corner],
        copy.deepcopy(controller),
        profile.value,
        DURATION,
        DT,
        theta_init=initial,
    )
    return res.theta


def test_the_batch_equals_the_one_case_loop_on_every_corner():
    """Every controller set-up of the sweep on all 64 corners at once, against each corner
    run alone through ``simulation.simulate``: the angle at every sample to 1e-12 rad, and
    the sweep's metrics. (The switched law is bit for bit; the H-infinity loop sums its
    few states in index order where numpy's one-case product may not: 1e-14.)"""
    corners = sweep.corner_rigs(RIG)
    profile, initial = _profile()
    designed = [sweep.make_controller(name, u0, RIG, DT) for name, _, u0 in sweep.setups()]
    jobs = [(c, i) for c in designed for i in range(len(corners))]
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context('fork')) as pool:
        alone = list(pool.map(_one_case, jobs, chunksize=8))
    worst = {}
    for s, (name, label, _u0) in enumerate(sweep.setups()):
        res = batch.simulate(
            batch.RigArrays.of(corners),
            batch.batch_controller(designed[s], len(corners)),
            profile.value,
            DURATION,
            DT,
            theta_init=initial,
        )
        for i in range(len(corners)):
            theta = alone[s * len(corners) + i]
            worst[name, label] = max(
                worst.get((name, label), 0.0), float(np.max(np.abs(res.theta[i] - theta)))
            )
            assert sweep.case_metrics(res.t, res.theta[i], res.r) == pytest.approx(
                sweep.case_metrics(res.t, theta, res.r), abs=1e-9
            )
    assert max(worst.values()) < 1e-12, worst
    # the switched law: the same operations, so the same bits, in every set-up
    assert all(v == 0.0 for (name, _), v in worst.items() if name.startswith('switched'))


def test_a_case_does_not_depend_on_the_cases_beside_it():
    """The same corner in batches of 64, 7 and 1 gives the same bits: a sweep's result does
    not depend on its chunking."""
    corners = sweep.corner_rigs(RIG)
    profile, initial = sweep.eq17_profile(1.0)
    for name, _, u0 in sweep.setups(('switched-designed', 'hinf-integral'))[-2:]:

        def run(rigs):
            return batch.simulate(
                batch.RigArrays.of(rigs),
                batch.batch_controller(sweep.make_controller(name, u0, RIG, DT), len(rigs)),
                profile.value,
                1.0,
                DT,
                theta_init=initial,
            ).theta

        whole = run(corners)
        assert np.array_equal(run(corners[14:21]), whole[14:21])
        assert np.array_equal(run(corners[40:41]), whole[40:41])


def test_latin_hypercube_draws_fill_each_stratum_once():
    n = 50
    draws = sweep.random_rigs(RIG, n, seed=7, sampling='lhs')
    assert [d.params for d in draws] == [
        d.params for d in sweep.random_rigs(RIG, n, seed=7, sampling='lhs')
    ]
    for key in sweep.UNCERTAIN:
        lo, hi = RIG.params[f'{key}_range']
        strata = sorted(int((d.params[key] - lo) / (hi - lo) * n) for d in draws)
        assert strata == list(range(n)), key  # one draw in each of the n strata
    # the uniform draws are the ones the sweep always drew (the README's 80 cases: values
    # of the sweep before the batch engine, seed 0)
    old = sweep.random_rigs(RIG, 16, seed=0)
    assert old[0].params['L1'] == 0.2073695559990546
    assert old[15].params['b'] == 0.010714420359221927


STUDY = dict(
    n_random=6,
    seed=3,
    sampling='lhs',
    corners=False,
    duration=2.0,
    names=('switched-published', 'hinf'),
)


def _table(path):
    return (path / sweep.TABLE).read_bytes()


def test_the_study_table_is_the_same_from_one_two_and_a_dask_cluster(tmp_path):
    from distributed import LocalCluster

    one = sweep.run_study(RIG, tmp_path / 'one', workers=1, chunk=2, progress=False, **STUDY)
    sweep.run_study(RIG, tmp_path / 'two', workers=2, chunk=5, progress=False, **STUDY)
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        sweep.run_study(
            RIG,
            tmp_path / 'dask',
            scheduler=cluster.scheduler_address,
            chunk=3,
            progress=False,
            **STUDY,
        )
    assert _table(tmp_path / 'one') == _table(tmp_path / 'two') == _table(tmp_path / 'dask')
    # a row per case and set-up: 6 draws x (3 u0 of the switched gains + hinf)
    rows = list(csv.DictReader((tmp_path / 'one' / sweep.TABLE).open()))
    assert len(rows) == len(one) == 6 * 4
    assert rows[0]['case'] == 'draw 0' and rows[0]['controller'] == 'switched-published'
    for row, case in zip(rows, one, strict=True):
        assert float(row['L1']) == case.parameters[0]
        assert float(row['final_error']) == case.final_error
    assert (tmp_path / 'one' / sweep.FIGURE).stat().st_size > 10_000
    # it reads back as it was written
    assert sweep.read_table(tmp_path / 'one' / sweep.TABLE) == one


def test_a_stopped_study_resumes_from_its_table(tmp_path, monkeypatch):
    whole = sweep.run_study(
        RIG, tmp_path / 'whole', workers=1, progress=False, figure=False, **STUDY
    )
    part = tmp_path / 'part'
    sweep.run_study(RIG, part, workers=1, progress=False, figure=False, **STUDY)
    lines = (part / sweep.TABLE).read_text().splitlines(keepends=True)
    (part / sweep.TABLE).write_text(''.join(lines[: 1 + 9]))  # as if stopped after 9 rows
    with pytest.raises(sweep.StudyError, match='--resume'):
        sweep.run_study(RIG, part, workers=1, progress=False, **STUDY)
    ran = []
    real = sweep.run_chunk
    monkeypatch.setattr(sweep, 'run_chunk', lambda job: ran.append(len(job[3])) or real(job))
    resumed = sweep.run_study(
        RIG, part, workers=1, resume=True, progress=False, figure=False, **STUDY
    )
    assert sum(ran) == len(whole) - 9  # only what was missing ran again
    assert resumed == whole and _table(part) == _table(tmp_path / 'whole')
    # another study in that folder is not resumed into it
    with pytest.raises(sweep.StudyError, match='another study'):
        sweep.run_study(RIG, part, workers=1, resume=True, progress=False, **dict(STUDY, seed=4))


@pytest.mark.parametrize(
    'args, says',
    [
        (['--resume'], '--resume continues the study in --out DIR'),
        (['--scheduler', 'tcp://127.0.0.1:9'], '--scheduler runs a study: give --out'),
        (['--random', '2', '--sampling', 'sobol'], "invalid choice: 'sobol'"),
    ],
)
def test_bad_sweep_options_are_one_line(args, says):
    import subprocess

    p = subprocess.run(
        [sys.executable, '-m', 'aeropend_bringup.cli', 'sweep', *args],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and says in p.stderr and len(p.stderr.splitlines()) == 1, p.stderr
