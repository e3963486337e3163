"""
``mrac study``: the same table serially and on Dask, and after losing a worker or a SIGKILL.

Also: one clear line for each kind of bad study file, failing runs, records from folders.
"""

import dataclasses
import math
import os
import re
import signal
import subprocess
import sys
import time

import pyarrow.parquet as pq
import pytest
import yaml

from mr_adaptive_control import cli
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.study import command, store
from mr_adaptive_control.study.spec import load_study, parse_study

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: A small study that takes every path of a run: the compiled loop (nominal), the Python loop
#: (sensor noise), a faulty voltage link, two amplitudes and two strategies with a force law.
SMALL = {
    'title': 'small',
    'records': [{'source': 'el-centro', 'time_scale': 5.0},
                {'source': 'kanai-tajimi', 'count': 2, 'duration': 4.0}],
    'duration': 2.5,
    'amplitudes': [0.5, 1.0],
    'strategies': ['adaptive', 'lqg', 'passive-on'],
    'variants': {'nominal': {}, 'noise 1 %': {'noise': 0.01},
                 'delay 2 samples': {'voltage_delay': 2}},
}


def _write(path, data):
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(path)


def _same(a, b):
    """Whether two table values are equal, bit for bit (NaN equals NaN)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b and type(a) is type(b)


def _table(out):
    return pq.read_table(os.path.join(out, 'results.parquet')).to_pylist()


def _assert_same_table(a, b):
    assert len(a) == len(b)
    for row_a, row_b in zip(a, b):
        assert row_a.keys() == row_b.keys()
        different = [k for k in row_a if not _same(row_a[k], row_b[k])]
        assert not different, (row_a['index'], different)


def _study_env():
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([REPO] + [p for p in env.get('PYTHONPATH', '')
                                                  .split(os.pathsep) if p])
    return env


@pytest.fixture(scope='module')
def serial(tmp_path_factory):
    folder = tmp_path_factory.mktemp('serial')
    study = load_study(_write(folder / 'small.yaml', SMALL))
    outcome = command.run(study, str(folder / 'out'), workers=0)
    return study, str(folder / 'out'), outcome


def test_the_study_has_every_run_and_shares_references(serial):
    study, out, outcome = serial
    rows = _table(out)
    controlled = [r for r in rows if r['strategy'] != 'none']
    assert len(controlled) == 3 * 2 * 3 * 3             # records x amplitudes x variants x 3
    # noise and voltage faults cannot move an uncontrolled structure: one reference per
    # record and amplitude
    assert len(rows) - len(controlled) == 3 * 2
    assert not outcome['failed'] and outcome['computed'] == len(rows)
    by_key = {r['key']: r for r in rows}
    for row in controlled:
        reference = by_key[row['reference']]
        same = ('record', 'amplitude')
        assert [reference[k] for k in same] == [row[k] for k in same]
        expected = row['measure.peak_accel_1'] / reference['measure.peak_accel_1']
        assert row['peak_accel_ratio_1'] == expected
    assert {r['record'] for r in rows} == {'El Centro', 'Kanai-Tajimi seed 0',
                                           'Kanai-Tajimi seed 1'}
    # every parameter is in the table; the CSV has the same rows
    assert rows[1]['param.inverse.delta'] > 0.0
    with open(os.path.join(out, 'results.csv')) as handle:
        assert sum(1 for _ in handle) == len(rows) + 1
    assert os.path.getsize(os.path.join(out, 'summary.md')) > 1000
    assert sorted(os.listdir(os.path.join(out, 'figures'))) == [
        'criteria_distribution.png', 'criteria_vs_amplitude.png']


def test_two_local_workers_give_the_serial_table_bit_for_bit(serial, tmp_path):
    study, out, _ = serial
    outcome = command.run(study, str(tmp_path / 'dask'), workers=2)
    assert outcome['computed'] == outcome['runs'] and not outcome['failed']
    _assert_same_table(_table(out), _table(str(tmp_path / 'dask')))


def test_a_finished_study_computes_nothing_again(serial):
    study, out, _ = serial
    before = _table(out)
    outcome = command.run(study, out, workers=0)
    assert outcome['computed'] == 0
    _assert_same_table(before, _table(out))


def _start(args, log):
    return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=_study_env(),
                            start_new_session=True)


def _wait_for(condition, seconds, what):
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {seconds} s waiting for {what}')
        time.sleep(0.1)


def _finish(process):
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=10)


def _saved_runs(out):
    parts = os.path.join(out, 'runs')
    if not os.path.isdir(parts):
        return 0
    return sum(pq.read_metadata(os.path.join(parts, name)).num_rows
               for name in os.listdir(parts) if name.endswith('.parquet'))


#: A study long enough to lose a worker in the middle: 60 runs of 200 s (most of it quiet
#: after the record; ~0.1-0.17 s each, so the first results are saved, 2 s in, when more
#: than half the runs are still to come).
LONG = {'title': 'long', 'records': [{'source': 'el-centro', 'time_scale': 5.0}],
        'duration': 200.0, 'amplitudes': [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5],
        'strategies': ['adaptive', 'lqg', 'passive-on'],
        'variants': {'nominal': {}, 'stiffer reference': {'reference.zeta': 1.5}}}


@pytest.mark.slow
def test_a_real_scheduler_finishes_the_study_when_a_worker_is_killed(tmp_path):
    file = _write(tmp_path / 'long.yaml', LONG)
    address_file = tmp_path / 'scheduler.json'
    dask = [os.path.join(os.path.dirname(sys.executable), 'dask')]
    processes = []
    logs = open(tmp_path / 'cluster.log', 'w')
    try:
        processes.append(_start(dask + ['scheduler', '--host', '127.0.0.1', '--port', '0',
                                        '--no-dashboard', '--scheduler-file',
                                        str(address_file)], logs))
        _wait_for(address_file.exists, 30, 'the scheduler file')
        for _ in range(2):      # no nanny: a killed worker stays dead
            processes.append(_start(dask + ['worker', '--scheduler-file', str(address_file),
                                            '--nthreads', '1', '--no-nanny', '--no-dashboard',
                                            '--host', '127.0.0.1'], logs))
        with open(address_file) as handle:
            address = yaml.safe_load(handle)['address']
        out = str(tmp_path / 'out')
        study = subprocess.Popen(
            [sys.executable, '-m', 'mr_adaptive_control', 'study', file, '--out', out,
             '--scheduler', address], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            env=_study_env(), text=True, start_new_session=True)
        processes.append(study)
        _wait_for(lambda: _saved_runs(out) > 0, 60, 'the first saved results')
        saved_when_killed = _saved_runs(out)
        os.kill(processes[1].pid, signal.SIGKILL)
        output, _ = study.communicate(timeout=180)
        assert study.returncode == 0, output
    finally:
        for process in processes:
            _finish(process)
        logs.close()
    rows = _table(out)
    total = len(load_study(file).runs())
    assert saved_when_killed < total / 2, 'the worker was killed too late to lose any work'
    assert len(rows) == total and all(r['error'] is None for r in rows)
    assert re.search(rf'{total} runs: {total} computed', output)


@pytest.mark.slow
def test_after_sigkill_the_same_command_computes_only_the_missing_runs(tmp_path):
    file = _write(tmp_path / 'long.yaml', LONG)
    out = str(tmp_path / 'out')
    args = [sys.executable, '-m', 'mr_adaptive_control', 'study', file, '--out', out,
            '--workers', '0']
    with open(tmp_path / 'first.log', 'w') as log:
        first = _start(args, log)
        try:
            _wait_for(lambda: _saved_runs(out) > 0, 60, 'the first saved results')
            os.killpg(first.pid, signal.SIGKILL)
        finally:
            _finish(first)
    saved = _saved_runs(out)
    total = len(load_study(file).runs())
    assert 0 < saved < total
    assert not os.path.exists(os.path.join(out, 'results.parquet'))
    outcome = command.run(load_study(file), out, workers=0)
    assert outcome['computed'] == total - saved
    assert len(_table(out)) == total and not outcome['failed']


def test_a_table_being_written_when_the_study_stops_leaves_the_old_one(serial, monkeypatch):
    _, out, _ = serial
    before = _table(out)
    rows = list(before) * 3

    def chunks(rows, size):         # stops after the first row group, as a kill would
        yield rows[:size]
        raise KeyboardInterrupt

    monkeypatch.setattr(store, '_chunks', chunks)
    with pytest.raises(KeyboardInterrupt):
        store.write_tables(rows, out)
    _assert_same_table(before, _table(out))


def test_a_failing_run_is_recorded_and_the_study_goes_on(tmp_path, capsys):
    # an LQG design the 3-floor structure cannot have fails the LQG runs, not the study
    data = dict(SMALL, amplitudes=[1.0], records=SMALL['records'][:1],
                variants={'nominal': {}, 'broken': {'lqg.measured_floors': [4]}})
    code = cli.main(['study', _write(tmp_path / 'failing.yaml', data), '--out',
                     str(tmp_path / 'out'), '--workers', '0'])
    rows = _table(str(tmp_path / 'out'))
    failed = [r for r in rows if r['error'] is not None]
    assert code == 1
    assert {r['variant'] for r in failed} == {'broken'}
    assert all(r['strategy'] == 'lqg' for r in failed)
    assert all(math.isnan(r['J_peak_accel']) for r in failed)
    assert 'failed' in capsys.readouterr().err
    with open(tmp_path / 'out' / 'summary.md') as handle:
        assert 'broken' in handle.read()


def test_the_criteria_key_chooses_what_the_summary_shows(tmp_path):
    data = dict(SMALL, amplitudes=[1.0], records=SMALL['records'][:1], variants={'n': {}},
                criteria=['J_rms_accel', 'tracking_error'])
    assert cli.main(['study', _write(tmp_path / 'few.yaml', data), '--out',
                     str(tmp_path / 'out'), '--workers', '0']) == 0
    with open(tmp_path / 'out' / 'summary.md') as handle:
        headings = [line for line in handle if line.startswith('## ')]
    assert headings[:2] == ['## J_rms_accel\n', '## tracking_error\n']
    assert not any('J_peak_accel' in line for line in headings)
    assert 'J_peak_accel' in pq.read_schema(tmp_path / 'out' / 'results.parquet').names


def _at2(path, npts_line='NPTS=  3, DT=   .0100 SEC', body='0.1 0.2 0.3'):
    path.write_text('PEER NGA\nevent\nACCELERATION TIME SERIES IN UNITS OF G\n'
                    f'{npts_line}\n{body}\n')
    return path


@pytest.mark.parametrize('change, message', [
    ({'strategies': ['adaptive', 'fuzzy']}, r'strategies\[1\]: must be one of .*fuzzy'),
    ({'records': ['missing.AT2']}, r'records\[0\]: no such record file, directory or name'),
    ({'records': ['bad.AT2']}, r'records\[0\]: .*bad.AT2: line 4: expected "NPTS= n'),
    ({'amplitudes': [1.0, -0.5]}, r'amplitudes\[1\]: must be a number > 0, got -0.5'),
    ({'parameters': {'inverse.deltaa': 1.0}}, r'parameters.inverse.deltaa: not a parameter'),
    ({'variants': {'v': {'nosie': 0.01}}}, r'variants.v.nosie: not a variant key .*noise'),
    ({'variants': {'v': {'noise': 2.0}}}, r'variants.v.noise: must be a number in \[0, 1\)'),
    ({'recrods': []}, r'recrods: unknown key'),
    ({'parameters': {'inverse.delta': -1.0}}, r'parameters: inverse.delta must be'),
    ({'records': ['*.nothing']}, r'records\[0\]: the pattern \*.nothing matches no file'),
    ({'criteria': ['J_peak']}, r'criteria\[0\]: must be one of .*J_peak_accel'),
])
def test_a_bad_study_file_is_one_line_naming_the_key(tmp_path, capsys, change, message):
    _at2(tmp_path / 'bad.AT2', npts_line='3 points')
    file = _write(tmp_path / 'bad.yaml', {**SMALL, **change})
    assert cli.main(['study', file, '--workers', '0', '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert re.search(message, err), err
    assert err.startswith(f'mrac: error: {file}: ')


def test_records_from_a_directory_and_a_glob_are_read_where_the_study_file_is(tmp_path):
    folder = tmp_path / 'records'
    folder.mkdir()
    for name in ('a.AT2', 'b.AT2'):
        _at2(folder / name, npts_line='NPTS=  400, DT=   .0100 SEC',
             body='\n'.join(['0.01 0.02 -0.01 0.0'] * 100))
    study = parse_study({'records': ['records', {'source': 'records/a*', 'name': 'again'}],
                         'strategies': ['passive-on']}, str(tmp_path), 'files')
    assert [r.name for r in study.records] == ['a', 'b', 'again']
    assert study.records[0].digest == study.records[2].digest
    with pytest.raises(ConfigError, match='two records are named'):
        parse_study({'records': ['records', 'records/a.AT2']}, str(tmp_path), 'files')


def _readme_from(heading):
    """Return the README from the line that starts with ``heading`` on."""
    with open(os.path.join(REPO, 'README.md')) as handle:
        readme = handle.read()
    return readme[readme.index(heading):]


@pytest.mark.slow
def test_the_robustness_study_reproduces_the_readme_table(tmp_path):
    """The README's robustness rows (El Centro), from the shipped study file."""
    section = _readme_from('El Centro ×5 (`mrac robustness`)')
    expected = re.findall(r'^\| ([^|]+) \| ([a-z-]+) \| ([\d./]+) \| ([\d.]+) \| ([\d.-]+) \|'
                          r' ([\d-]+) \|$', section[:section.index('\n\n', 200)], re.M)
    assert len(expected) >= 10
    study = load_study('robustness')
    study = dataclasses.replace(study, records=study.records[:1])       # El Centro x5
    outcome = command.run(study, str(tmp_path / 'robustness'), workers=0)
    table = {(row['variant'], row['strategy']): cli._robustness_row(row)
             for row in outcome['rows'] if row['strategy'] != 'none'}
    for variant, strategy, accel, drift, tracking, peak in expected:
        row = table[(variant, strategy)]
        assert '/'.join(f'{a:.2f}' for a in row['peak_accel_ratio']) == accel
        assert f"{row['peak_drift_ratio']:.2f}" == drift
        assert cli._number(row['force_tracking_nrmse'], '.2f') == tracking
        assert cli._number(row['peak_force_command'], '.0f') == peak


_SENSOR_TABLE = 'Sensor noise (`mrac study config/studies/noise.yaml`'
_SENSOR_STRATEGIES = {'fully adaptive': 'adaptive', 'LQG + inverse': 'lqg',
                      'clipped-optimal': 'clipped-optimal', 'passive-on': 'passive-on',
                      'passive-off': 'passive-off'}


def _sensor_table():
    """Return the README's noise and lab-set rows: (label, lag, peak cells, RMS cells)."""
    section = _readme_from(_SENSOR_TABLE)
    expected = re.findall(r'^\| (fully adaptive|LQG \+ inverse|clipped-optimal|passive-on|'
                          r'passive-off)(, `inverse.voltage_filter: 0.02`)?'
                          r'(?: \(reads no sensor\))? \| ([\d. /]+) \| ([\d. /]+) \|$',
                          section, re.M)
    assert len(expected) == 7
    return [(label, lag, peak.split(' / '), rms.split(' / '))
            for label, lag, peak, rms in expected]


def _worst(rows, strategy, variant, criterion):
    """Return the worst (largest) ``criterion`` of a strategy's variant over the rows."""
    return max(row[criterion] for row in rows
               if row['strategy'] == strategy and row['variant'] == variant)


@pytest.mark.slow
def test_the_noise_study_reproduces_the_readme_table(tmp_path):
    """The README's sensor table, its first three columns: the worst J over records, seeds."""
    outcome = command.run(load_study('noise'), str(tmp_path / 'noise'), workers=2)
    assert not outcome['failed']
    for label, lag, peak, rms in _sensor_table():
        variants = [f'{v}, 20 ms lag' if lag else v
                    for v in ('noise-free', 'noise 1 %', 'noise 3 %')]
        for cells, criterion in ((peak, 'J_peak_accel'), (rms, 'J_rms_accel')):
            worst = [_worst(outcome['rows'], _SENSOR_STRATEGIES[label], variant, criterion)
                     for variant in variants]
            assert cells[:3] == [f'{w:.2f}' for w in worst], (label, lag, criterion)


@pytest.mark.slow
def test_the_lab_study_reproduces_the_readme_table_and_the_offsets_keep_the_lab_set_close(
        tmp_path):
    """
    The sensor table's ideal and lab columns, and what the README says of them.

    With the observer's sensor-offset states the adaptive loop's peak and RMS at every floor
    stay within 10 % (the issue's bound; measured 8.2 %, 9.0 % with the 20 ms lag) of its
    ideal-sensor values (same lag) on both records and every realisation; without them the
    El Centro floor-1 peak is 2.2-2.7x. Its RMS is below LQG's (same sensors) at every floor
    on El Centro, not on Kanai-Tajimi floors 2-3.
    """
    outcome = command.run(load_study('lab'), str(tmp_path / 'lab'), workers=2)
    assert not outcome['failed']
    rows = outcome['rows']
    for label, lag, peak, rms in _sensor_table():
        suffix = ', 20 ms lag' if lag else ''
        for cells, criterion in ((peak, 'J_peak_accel'), (rms, 'J_rms_accel')):
            worst = [_worst(rows, _SENSOR_STRATEGIES[label], variant + suffix, criterion)
                     for variant in ('ideal', 'lab')]
            assert [cells[0], cells[3]] == [f'{w:.2f}' for w in worst], (label, lag, criterion)

    def run(strategy, variant, record, seed):
        return next(r for r in rows if (r['strategy'], r['variant'], r['record'], r['seed'])
                    == (strategy, variant, record, seed))

    def ratios(variant, ideal):
        """Return (record, floor, peak ratio, RMS ratio) of the adaptive loop, every seed."""
        out = []
        for record in sorted({row['record'] for row in rows}):
            for seed in (0, 1, 2):
                lab, reference = run('adaptive', variant, record, seed), run(
                    'adaptive', ideal, record, seed)
                lqg = run('lqg', variant, record, seed)
                for i in (1, 2, 3):
                    out.append((record, i, *(lab[f'measure.{m}_accel_{i}']
                                             / reference[f'measure.{m}_accel_{i}']
                                             for m in ('peak', 'rms'))))
                    below = lab[f'measure.rms_accel_{i}'] < lqg[f'measure.rms_accel_{i}']
                    assert below == (record == 'El Centro x5' or i == 1), (variant, seed, i)
        return out
    for variant, ideal in (('lab', 'ideal'), ('lab, 20 ms lag', 'ideal, 20 ms lag')):
        assert max(max(peak, rms) for _, _, peak, rms in ratios(variant, ideal)) < 1.10
    assert min(peak for record, i, peak, _ in ratios('lab, no offset states', 'ideal')
               if record == 'El Centro x5' and i == 1) > 2.0


def test_the_bench_row_measures_the_study_engine():
    """A short ``mrac bench --study`` row: every run through Dask, memory sampled twice."""
    from mr_adaptive_control.benchmarks import study as bench
    row = bench.study_rate(2, 4)
    assert row['runs'] == 4 and row['runs_per_minute'] > 0.0
    assert sorted(row['memory'], key=int) == ['1', '4']
    assert all(len(sample['workers_mb']) == 2 for sample in row['memory'].values())


def test_a_tradeoff_study_places_every_strategy_and_variant(tmp_path):
    """Variants can name their strategies; the trade-off table and figure show each group."""
    data = {'records': [{'source': 'el-centro', 'time_scale': 5.0}], 'duration': 4.0,
            'strategies': ['adaptive', 'passive-on', 'lqg'],
            'variants': {'baselines': {'strategies': ['passive-on', 'lqg']},
                         'soft': {'strategies': ['adaptive']},
                         'stiff': {'strategies': ['adaptive'], 'reference.zeta': 3.0}},
            'tradeoff': ['J_rms_drift', 'J_rms_accel']}
    outcome = command.run(parse_study(data, str(tmp_path), 'tradeoff'), str(tmp_path / 'out'),
                          workers=0)
    groups = {(r['strategy'], r['variant']) for r in outcome['rows'] if r['strategy'] != 'none'}
    assert groups == {('passive-on', 'baselines'), ('lqg', 'baselines'), ('adaptive', 'soft'),
                      ('adaptive', 'stiff')}
    with open(tmp_path / 'out' / 'summary.md') as handle:
        text = handle.read()
    table = text[text.index('## Trade-off: J_rms_drift against J_rms_accel'):]
    assert all(f'| {s} | seed | {v} |' in table for s, v in groups)
    assert os.path.getsize(tmp_path / 'out' / 'figures' / 'tradeoff.png') > 10000
    with pytest.raises(ConfigError, match=r"variants.x.strategies: 'clipped-optimal' is not"):
        parse_study(dict(data, variants={'x': {'strategies': ['clipped-optimal']}}),
                    str(tmp_path), 'bad')
    with pytest.raises(ConfigError, match='tradeoff: must be two criteria'):
        parse_study(dict(data, tradeoff=['J_rms_drift']), str(tmp_path), 'bad')


@pytest.mark.slow
def test_the_tradeoff_study_says_what_the_readme_says(tmp_path):
    """
    The trade-off study on El Centro x5 with the paper's damper, as the README reads it.

    No kappa or zeta of the study brings the adaptive loop to passive-on's floor-1 RMS
    acceleration, yet each with kappa >= 1e4 beats it on the worst floor's RMS acceleration
    (J_rms_accel) and on RMS drift (J_rms_drift).
    """
    study = load_study('tradeoff')
    study = dataclasses.replace(study, records=study.records[:1], dampers=['seed'])
    rows = command.run(study, str(tmp_path), workers=2)['rows']
    passive = next(r for r in rows if r['strategy'] == 'passive-on')
    adaptive = [r for r in rows if r['strategy'] == 'adaptive']
    assert len(adaptive) == 9
    assert all(r['rms_accel_ratio_1'] > passive['rms_accel_ratio_1'] for r in adaptive)
    stiff = [r for r in adaptive if not r['variant'].startswith('kappa 3e3')]
    assert all(r['J_rms_accel'] < passive['J_rms_accel'] for r in stiff)
    assert all(r['J_rms_drift'] < passive['J_rms_drift'] for r in stiff)


_OPTIONS_NOTE = os.path.join(REPO, 'doc', '2026-12-21-noise-options.md')
_OPTIONS_TABLE = '| options | El Centro ×5: peak, RMS / noise-free; RMS / LQG |'
#: The note's option rows and the study's variant names of the adaptive loop and of the LQG
#: law it is compared with (the same voltage lag).
_OPTIONS = {'`inverse.voltage_filter: 0.02`': ('lag 20 ms', 'lag 20 ms'),
            'and `identifier.regression_filter: 0.005`': (
                'lag 20 ms, filter 5 ms', 'lag 20 ms'),
            '`reference.washout: 30`, `inverse.voltage_filter: 0.005`': (
                'washout 30, lag 5 ms', 'lag 5 ms'),
            'and `inverse.delta: 100`, `*.observer_gain: 1e-4`, `observe_ideal_sensors`': (
                'washout 30, lag 5 ms, delta 100, L 1e-4, observed',
                'lag 5 ms, delta 100, L 1e-4, observed')}
_NOISY = ('noise 1 %', 'noise 3 %', 'lab', 'lab, noise 1 %', 'lab, noise 3 %')


def _options_ratios(rows, options, lqg_options, record):
    """
    Return the worst (peak, RMS) / noise-free and RMS / LQG's of the adaptive loop.

    Over the floors, seeds and the noisy and lab conditions; noise-free is the adaptive loop's
    own run with the same options, ideal sensors and no noise.
    """
    index = {(r['strategy'], r['variant'], r['record'], r['seed']): r for r in rows}
    peak = rms = against_lqg = 0.0
    for condition in _NOISY:
        for seed in (0, 1, 2):
            run = index['adaptive', f'adaptive {options}; {condition}', record, seed]
            clean = index['adaptive', f'adaptive {options}; noise-free', record, seed]
            lqg = index['lqg', f'lqg {lqg_options}; {condition}', record, seed]
            for i in (1, 2, 3):
                peak = max(peak, run[f'measure.peak_accel_{i}'] / clean[f'measure.peak_accel_{i}'])
                rms = max(rms, run[f'measure.rms_accel_{i}'] / clean[f'measure.rms_accel_{i}'])
                against_lqg = max(against_lqg, run[f'measure.rms_accel_{i}']
                                  / lqg[f'measure.rms_accel_{i}'])
    return peak, rms, against_lqg


@pytest.mark.slow
def test_the_noise_options_study_reproduces_the_note_and_the_readme(tmp_path):
    """
    The noise-robustness table of the dated note, the README's numbers of it, what holds.

    With the 20 ms lag and the identifier's regression filter the adaptive loop stays within
    10 % of noise-free everywhere (without the filter the Kanai-Tajimi floor-1 peak is 1.3x),
    and below LQG on El Centro, not on Kanai-Tajimi; with the washout and the 5 ms lag it is
    below LQG everywhere, and not within 10 % on El Centro; with the dead band, the gains of
    (9) and the ideal set's observer on top, both everywhere.
    """
    outcome = command.run(load_study('noise_options'), str(tmp_path), workers=2)
    assert not outcome['failed']
    with open(_OPTIONS_NOTE) as handle:
        note = handle.read()
    section = note[note.index(_OPTIONS_TABLE):]
    cells = re.findall(r'^\| (.+?) \| ([\d.]+), ([\d.]+); ([\d.]+) \| ([\d.]+), ([\d.]+); '
                       r'([\d.]+) \|$', section[:section.index('\n\n')], re.M)
    assert [label for label, *_ in cells] == list(_OPTIONS)
    measured = []
    for label, *values in cells:
        options, lqg_options = _OPTIONS[label]
        ratios = [f'{v:.3f}' for record in ('El Centro x5', 'Kanai-Tajimi')
                  for v in _options_ratios(outcome['rows'], options, lqg_options, record)]
        print(label, ratios)
        assert values == ratios, label
        measured.append(ratios)
    lagged, filtered, washed, observed = measured
    readme = _readme_from('The lab set (`--sensors lab`')
    readme = readme[:readme.index('\n\n')]
    within = max(filtered[:2] + filtered[3:5], key=float)
    observed_within = max(observed[:2] + observed[3:5], key=float)
    observed_below = max(observed[2], observed[5], key=float)
    for value in (within, lagged[3], filtered[5], washed[0], observed_within, observed_below):
        assert value in readme, value
    assert float(lagged[3]) > 1.2 and float(within) < 1.10
    assert float(filtered[2]) < 1.0 < float(filtered[5])
    assert float(washed[2]) < 1.0 and float(washed[5]) < 1.0 and float(washed[0]) > 1.10
    assert float(observed_within) < 1.10 and float(observed_below) < 1.0


def test_the_noise_robust_params_file_is_the_measured_combination():
    """config/noise_robust.yaml sets what the study's last combination measured, no more."""
    with open(os.path.join(REPO, 'config', 'noise_robust.yaml')) as handle:
        sections = yaml.safe_load(handle)
    values = {}
    for body in sections.values():
        values.update(body['ros__parameters'])
    study = load_study('noise_options')
    measured = dict(study.parameters, **study.variants[
        'adaptive washout 30, lag 5 ms, delta 100, L 1e-4, observed; noise-free'])
    del measured['strategies']
    assert values == measured
