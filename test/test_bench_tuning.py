"""
``mrac bench`` changes no machine setting unless ``--tune-host`` asks for it.

The measuring functions are replaced by canned rows, so the whole command runs in a moment;
``open`` is replaced for paths under /sys: the guest halt-poll knob reads as 0 ns (a KVM
guest's usual setting, which the tuned default of 1 ms differs from) and every write is
logged instead of reaching the machine.
"""

import builtins
import io
import json
import os

import pytest

from mr_adaptive_control import cli
from mr_adaptive_control.benchmarks import children, floors, host, lockstep, offline
from mr_adaptive_control.benchmarks import real_time, recorder, study


class _SysFiles:
    """``open`` for /sys: the halt-poll knob as a number in memory, every write logged."""

    def __init__(self, real_open, value):
        self.real_open = real_open
        self.value = value
        self.writes = []

    def __call__(self, file, mode='r', *args, **kwargs):
        path = os.fspath(file) if isinstance(file, (str, os.PathLike)) else None
        if path is None or not path.startswith('/sys/'):
            return self.real_open(file, mode, *args, **kwargs)
        if set(mode) & set('wax+'):
            return _LoggedWrite(self, path)
        if path == host.HALT_POLL_PATH:
            return io.StringIO(f'{self.value}\n')
        raise FileNotFoundError(2, 'No such file or directory', path)


class _LoggedWrite(io.StringIO):
    def __init__(self, files, path):
        super().__init__()
        self.files = files
        self.path = path

    def close(self):
        if not self.closed:
            self.files.writes.append((self.path, self.getvalue()))
            if self.path == host.HALT_POLL_PATH:
                self.files.value = int(self.getvalue())
        super().close()


def _real_time_row(*args, **kwargs):
    return {'p50_ms': 0.3, 'p99_ms': 0.6, 'max_ms': 1.0, 'jitter_p99_ms': 0.05,
            'late_share': 0.0, 'missing': 0, 'samples': 3000, 'host_steal_share': 0.0,
            'cpu': {'process': 0.5}}


def _recorder_run(*args, **kwargs):
    return {'topics': ['/bench/topic'], 'stage_seconds': 1.0, 'sustained_zero_drop_msg_per_s':
            1e4, 'stages': [{'target_msg_per_s': 10000, 'achieved_msg_per_s': 1e4,
                             'published': [10000], 'dropped': 0, 'recorder_cpu': 0.2}]}


def _bag(*args, **kwargs):
    return {'simulated_s': 1.0, 'bytes_per_simulated_s': 1e5, 'messages_per_simulated_s': 1e4,
            'compression': 'zstd', 'ratio_to_payload': 0.5,
            'payload_bytes_per_simulated_s': 2e5}


def _study_rate(workers, runs):
    memory = {'client_mb': 300.0, 'workers_mb': [280.0] * workers}
    return {'workers': workers, 'runs': runs, 'steady_s': 1.0, 'runs_per_minute': 400.0 * workers,
            'cluster_start_s': 1.0, 'warm_up_s': 1.0, 'spec_ms_per_run': 1.0,
            'client_cpu_ms_per_run': 3.0, 'spec_kb_per_run': 5.0,
            'memory': {'1': memory, str(runs): memory}}


@pytest.fixture
def sys_files(monkeypatch, tmp_path):
    """Stub every measurement of ``mrac bench``; return the /sys stand-in."""
    stubs = [(offline, 'structure_floor', lambda *a: 100.0),
             (offline, 'offline_speed', lambda *a: 50.0),
             (offline, 'update_costs', lambda samples: {'fully adaptive loop': 10.0}),
             (study, 'loop_floor', lambda *a: 0.1),
             (study, 'study_rate', _study_rate),
             (floors, 'pingpong_floor', lambda *a: 10000.0),
             (lockstep, 'lockstep_speed', lambda *a: (5.0, 200.0)),
             (floors, 'pipeline_floor', _real_time_row),
             (real_time, 'real_time_composed', _real_time_row),
             (real_time, 'real_time_processes', _real_time_row),
             (recorder, 'writer_floor', lambda *a: 1e5),
             (recorder, 'recorder_throughput', _recorder_run),
             (recorder, 'bag_bytes', _bag),
             (children, 'install_prefix', lambda: str(tmp_path))]   # the four-process rows
    for module, name, stub in stubs:
        monkeypatch.setattr(module, name, stub)
    monkeypatch.setenv('MRAC_RT_PRIORITY', '0')     # this test process stays SCHED_OTHER
    monkeypatch.delenv('MRAC_HALT_POLL_NS', raising=False)
    files = _SysFiles(builtins.open, 0)
    monkeypatch.setattr(builtins, 'open', files)
    return files


def test_default_bench_never_opens_anything_under_sys_for_writing(sys_files, tmp_path, capsys):
    out = tmp_path / 'bench.json'
    assert cli.main(['bench', '--quick', '--output', str(out)]) == 0
    assert sys_files.writes == []
    printed = capsys.readouterr().out
    assert ("host not tuned: guest halt polling left at the machine's 0 ns; --tune-host would "
            'set it to 1000000 ns') in printed
    results = json.loads(out.read_text())['graph']
    assert results['host_tuned'] is False and results['guest_halt_poll'].startswith('0 ns')
    # every real-time row ran (under the machine's setting), none was skipped
    assert results['real_time_processes_1khz_no_halt_poll']['p99_ms'] == 0.6
    assert results['real_time_processes_1khz']['p99_ms'] == 0.6


def test_default_series_never_opens_anything_under_sys_for_writing(sys_files, tmp_path,
                                                                   capsys):
    out = tmp_path / 'series.json'
    assert cli.main(['bench', '--series', '1', '--quick', '--output', str(out)]) == 0
    assert sys_files.writes == []
    assert 'host not tuned' in capsys.readouterr().out
    assert json.loads(out.read_text())['host_tuned'] is False


def test_tune_host_sets_the_halt_poll_time_for_the_rows_and_restores_it(sys_files, tmp_path,
                                                                        capsys):
    out = tmp_path / 'bench.json'
    assert cli.main(['bench', '--quick', '--tune-host', '--output', str(out)]) == 0
    knob = host.HALT_POLL_PATH
    # 1 ms for the run, 0 for the comparison row without it, back to 1 ms, then as found
    assert sys_files.writes == [(knob, '1000000'), (knob, '0'), (knob, '1000000'), (knob, '0')]
    assert 'host not tuned' not in capsys.readouterr().out
    results = json.loads(out.read_text())['graph']
    assert results['host_tuned'] is True
    assert results['guest_halt_poll'] == '1000000 ns (was 0, restored after)'


def test_untuned_rows_say_the_machines_setting_and_what_the_flag_would_change(tmp_path):
    knob = tmp_path / 'guest_halt_poll_ns'
    knob.write_text('0\n')
    untuned = host.HostTuning(False, str(knob))
    with untuned.idle_polling(1_000_000) as text:
        assert text == '0 ns, not tuned' and knob.read_text() == '0\n'
    with untuned.idle_polling(0) as text:
        assert text == '0 ns'
    assert untuned.note(1_000_000) == (
        "host not tuned: guest halt polling left at the machine's 0 ns; --tune-host would "
        'set it to 1000000 ns for the real-time rows (0 ns for the rows without halt '
        f'polling) and restore it after, by writing {knob}')
    absent = host.HostTuning(False, str(tmp_path / 'absent'))
    with absent.idle_polling(1_000_000) as text:
        assert text == 'no haltpoll cpuidle driver'
    assert 'would change nothing here' in absent.note(1_000_000)
