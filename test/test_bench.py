"""The benchmark's own arithmetic: host steal and the real-time table (no timing here)."""

import math
import os

from mr_adaptive_control.benchmarks import graph, host, real_time, tables


def test_steal_share_is_the_hosts_share_of_the_cpu_ticks_in_the_window(monkeypatch):
    monkeypatch.setattr(host, 'cpu_ticks', lambda: (130, 2000))
    assert host.steal_share((30, 1000)) == 0.1
    assert math.isnan(host.steal_share(None))
    assert math.isnan(host.steal_share((130, 2000)))      # no tick passed


def test_this_machine_reports_cpu_ticks():
    ticks = host.cpu_ticks()
    assert ticks is None or 0 <= ticks[0] <= ticks[1]


def test_real_time_row_prints_steal_and_the_goal_verdict():
    lines, results = [], {}
    table = tables.RealTimeTable(lines.append, results)
    table.header()
    row = {'p50_ms': 0.5, 'p99_ms': 0.9, 'max_ms': 3.0, 'jitter_p99_ms': 0.1,
           'late_share': 0.004, 'missing': 0, 'host_steal_share': 0.0123,
           'cpu': {'plant': 0.3}}
    table.row('rt', 'four processes', 'SCHED_FIFO 50', 10.0, row, layout='processes')
    assert '1.23 %' in lines[-1] and 'met' in lines[-1]
    assert lines[0].count('|') == lines[-1].count('|')
    assert results['rt']['goal_met'] is True
    row['late_share'] = 0.02
    table.row('rt2', 'four processes', 'SCHED_FIFO 50', 10.0, row, layout='processes')
    assert 'missed' in lines[-1] and results['rt2']['goal_met'] is False


def test_idle_polling_sets_the_guest_halt_poll_time_and_restores_it(tmp_path, monkeypatch):
    knob = tmp_path / 'guest_halt_poll_ns'
    knob.write_text('0\n')
    with host.idle_polling(200000, str(knob)) as text:
        assert knob.read_text() == '200000' and text == '200000 ns (was 0, restored after)'
        with host.idle_polling(0, str(knob)) as inner:          # a control row inside
            assert knob.read_text() == '0' and inner.startswith('0 ns (was 200000')
        assert knob.read_text() == '200000'
    assert knob.read_text() == '0'
    with host.idle_polling(None, str(knob)) as text:
        assert text == '0 ns' and knob.read_text() == '0'
    with host.idle_polling(5, str(tmp_path / 'absent')) as text:
        assert text == 'no haltpoll cpuidle driver'

    def refuse(path, value):
        raise PermissionError(13, 'Permission denied')
    monkeypatch.setattr(host, '_write_number', refuse)
    with host.idle_polling(5, str(knob)) as text:
        assert text == '0 ns (setting 5 refused: Permission denied)'


def test_halt_poll_time_comes_from_the_environment(monkeypatch):
    monkeypatch.delenv('MRAC_HALT_POLL_NS', raising=False)
    assert host.halt_poll_ns() == host.DEFAULT_HALT_POLL_NS
    for value, expected in (('0', 0), ('250000', 250000), ('keep', None), ('-1', None)):
        monkeypatch.setenv('MRAC_HALT_POLL_NS', value)
        assert host.halt_poll_ns() == expected


def test_series_command_runs_the_four_process_row_and_writes_every_run(
        install_prefix, ros_env, tmp_path):
    import json
    import subprocess
    import sys
    out = tmp_path / 'series.json'
    # MRAC_HALT_POLL_NS=keep: the test leaves the machine's idle polling as it is
    proc = subprocess.run([sys.executable, '-m', 'mr_adaptive_control', 'bench', '--series',
                           '1', '--quick', '--output', str(out)],
                          env=dict(ros_env, MRAC_HALT_POLL_NS='keep'),
                          capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    results = json.loads(out.read_text())
    (run,) = results['runs']
    # --quick: the floor and the default graph only (the variants' rows run the same code
    # with other parameters: test_best_effort.py runs the best-effort bundle as processes)
    assert set(run) == {'floor', 'graph'} == set(results['met'])
    for row in run.values():
        assert row['samples'] > 1000            # (none missing: test_multiprocess.py's job)
        assert 0 <= row['host_steal_share'] <= 1 and isinstance(row['goal_met'], bool)
    assert 'met: floor' in proc.stdout
    bad = subprocess.run([sys.executable, '-m', 'mr_adaptive_control', 'bench', '--series',
                          '0'], env=ros_env, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stdout.strip().splitlines() == [
        'mrac bench: --series needs a count of at least 1'] and not bad.stderr


def test_the_four_process_rows_run_what_config_separate_processes_sets():
    import os
    import yaml
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(repo, 'config', 'separate_processes.yaml')) as f:
        params = yaml.safe_load(f)['/**']['ros__parameters']
    assert set(params) == {'sample_reliability', 'sensor_bundle'}
    assert (params['sample_reliability'], params['sensor_bundle']) == (
        real_time.SEPARATE_PROCESSES)


def test_series_runs_its_rows_in_a_rotated_order():
    kinds = ['floor', 'graph', 'graph, best_effort']
    assert [graph.rotated(kinds, i) for i in range(4)] == [
        kinds, kinds[1:] + kinds[:1], kinds[2:] + kinds[:2], kinds]


def test_the_install_is_found_through_the_ament_index_away_from_the_source_tree(
        monkeypatch, tmp_path):
    """An installed ``mrac bench`` (not next to install/) still finds the executables."""
    from mr_adaptive_control.benchmarks import children
    monkeypatch.setattr(children, 'ROOT', str(tmp_path))              # no install/ there
    found = children.install_prefix()
    assert found is not None and os.access(
        os.path.join(found, 'lib', children.PACKAGE, 'inverse_controller'), os.X_OK), found
