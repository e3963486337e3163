"""``mrac robustness``: the shipped study's table equals the runs, and comes back from its bags."""

import json
import os
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from mr_adaptive_control import cli, scenario
from mr_adaptive_control.study.spec import load_study

DURATION = '2.0'
#: a record of the user's own, as ``--record`` takes it: PEER NGA AT2, 4 s at 100 Hz
USER_RECORD = 'user_record.AT2'


def _write_user_record(path):
    t = np.arange(400) * 0.01
    acc = 0.2 * np.exp(-0.5 * t) * np.sin(2 * np.pi * 2.0 * t)     # g
    values = [f'{a:15.7E}' for a in acc]
    body = '\n'.join(''.join(values[i:i + 5]) for i in range(0, len(values), 5))
    path.write_text('PEER NGA STRONG MOTION DATABASE RECORD\nUser event, 1/1/2000, Lab, 000\n'
                    'ACCELERATION TIME SERIES IN UNITS OF G\n'
                    f'NPTS=  {len(values)}, DT=   .0100 SEC\n{body}\n')
    return path


@pytest.fixture(scope='module')
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp('robustness')
    record = _write_user_record(out / USER_RECORD)
    code = cli.main(['robustness', '--duration', DURATION, '--out', str(out), '--workers', '2',
                     '--strategies', 'adaptive', '--record', str(record),
                     '--bags', str(out / 'bags')])
    assert code == 0
    with open(out / 'robustness.json') as handle:
        return out, json.load(handle)


def test_every_run_is_a_bag_and_every_row_comes_from_one(sweep):
    out, table = sweep
    study = load_study('robustness')
    variants = len(study.variants)
    runs = pq.read_table(out / 'results.parquet').to_pylist()
    assert len(os.listdir(out / 'bags')) == len(runs)
    assert len(table) == 3 * variants                 # three records x variants x adaptive
    assert {row['record'] for row in table} == {'El Centro x5', 'Kanai-Tajimi', 'user_record'}
    assert {row['strategy'] for row in table} == {'adaptive'}


def test_rows_equal_the_metrics_of_the_same_runs_computed_directly(sweep):
    _, table = sweep
    row = next(r for r in table if r['record'] == 'El Centro x5' and r['variant'] == 'nominal'
               and r['strategy'] == 'adaptive')
    overrides = scenario.scenario_overrides(time_scale=5.0)
    ref = scenario.run_scenario('none', overrides, float(DURATION))[2]
    m = scenario.run_scenario('adaptive', overrides, float(DURATION))[2]
    expected = np.array(m['peak_abs_accel']) / np.array(ref['peak_abs_accel'])
    np.testing.assert_allclose(row['peak_accel_ratio'], expected, rtol=1e-12)
    assert row['peak_drift_ratio'] == pytest.approx(
        m['peak_drift'][0] / ref['peak_drift'][0], rel=1e-12)
    assert row['peak_force_command'] == pytest.approx(m['peak_force_command'], rel=1e-12)
    assert row['force_tracking_nrmse'] == pytest.approx(m['force_tracking_nrmse'], rel=1e-9)


def test_from_bags_reproduces_the_table(sweep, tmp_path):
    out, table = sweep
    again = tmp_path / 'again'
    assert cli.main(['robustness', '--from-bags', str(out / 'bags'), '--out', str(again)]) == 0
    with open(again / 'robustness.json') as handle:
        from_bags = json.load(handle)
    assert len(from_bags) == len(table)
    for computed, read in zip(table, from_bags):
        assert [computed[k] for k in ('record', 'variant', 'strategy')] == \
            [read[k] for k in ('record', 'variant', 'strategy')]
        np.testing.assert_allclose(read['peak_accel_ratio'], computed['peak_accel_ratio'],
                                   rtol=1e-12)
        for key in ('peak_drift_ratio', 'force_tracking_nrmse', 'peak_force_command'):
            assert read[key] == pytest.approx(computed[key], rel=1e-9), key


def test_a_bag_without_its_reference_is_a_one_line_error(sweep, tmp_path, capsys):
    out, _ = sweep
    partial = tmp_path / 'partial'
    partial.mkdir()
    for name in sorted(os.listdir(out / 'bags'))[1:3]:      # not the uncontrolled first bag
        shutil.copytree(out / 'bags' / name, partial / name)
    assert cli.main(['robustness', '--from-bags', str(partial), '--out', str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'of its uncontrolled run' in err


def test_a_run_that_ends_before_the_record_is_one_line_not_a_traceback(tmp_path, capsys):
    """0.5 s of the El Centro scenario is its quiet start: no uncontrolled peak to divide by."""
    code = cli.main(['robustness', '--duration', '0.5', '--out', str(tmp_path),
                     '--strategies', 'passive-on', '--workers', '0'])
    lines = capsys.readouterr().err.strip().splitlines()     # the progress, then the error
    assert code == 2 and [n for n in lines if 'error' in n] == lines[-1:], lines
    assert 'did not move' in lines[-1] and 'Traceback' not in '\n'.join(lines)
