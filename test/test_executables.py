"""
Every executable, started the way ``ros2 run`` starts it, comes up, keeps its rate, exits cleanly.

``ros2 run mr_adaptive_control <exe>`` looks the package up in the ament index
(``get_package_prefix`` over AMENT_PREFIX_PATH) and runs ``<prefix>/lib/mr_adaptive_control/
<exe>``; the tests do exactly that with the environment ``source install/setup.bash`` gives
(conftest's ``ros_env``). Each executable runs with the package's own params file in real
time at 500 Hz (``-p rate_hz:=500.0``: a rate this loaded 2-core machine sustains for three
processes; the 1 kHz four-process run is test_multiprocess.py), fed by a plant (and, for
the inverse controller, by the identifier and the reference controller composed in a
``graph`` process); a probe node in the test measures the rate of
one output topic. SIGINT ends it with exit code 0. With a bad params file it exits with code
2 and one line naming the parameter, no traceback.
"""

import os
import signal
import subprocess
import time

import pytest

from mr_adaptive_control.harness import Probe, Processes

pytestmark = pytest.mark.ros

PACKAGE = 'mr_adaptive_control'
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(REPO, 'config')
RATE_HZ = 500.0
WINDOW = 2.0

#: exe -> (params file, feeders: [(exe, extra -p params)], output topic measured)
CASES = {
    'plant': ('el_centro_adaptive.yaml', [], '/structure/state'),
    'constant_voltage': ('el_centro_adaptive.yaml', [('plant', {})], '/damper/voltage'),
    'damper_identifier': ('el_centro_adaptive.yaml',
                          [('plant', {}), ('constant_voltage', {'voltage': 1.0})],
                          '/damper/estimate'),
    'reference_controller': ('el_centro_adaptive.yaml',
                             [('plant', {}), ('constant_voltage', {})],
                             '/reference_controller/state'),
    'lqg_controller': ('el_centro_lqg.yaml', [('plant', {}), ('constant_voltage', {})],
                       '/damper/force_command'),
    'inverse_controller': ('el_centro_adaptive.yaml',
                           [('graph', {'graph:nodes': ['plant', 'damper_identifier',
                                                       'reference_controller']})],
                           '/damper/voltage'),
    'graph': ('el_centro_adaptive.yaml', [], '/damper/voltage'),
}

#: Every plant: start as soon as a voltage publisher is matched (the probe may be the only
#: sensor subscriber), and run without end. ``node:name`` overrides, because a params file's
#: node section beats a plain ``-p`` (which is a ``/**`` value).
PLANT_PARAMS = {'plant:min_subscribers': 0, 'plant:duration': 0.0}


@pytest.fixture
def prefix(install_prefix, ros_env, monkeypatch):
    """Return the package prefix from the ament index, as ``ros2 run`` finds it."""
    from ament_index_python.packages import get_package_prefix
    monkeypatch.setenv('AMENT_PREFIX_PATH', ros_env['AMENT_PREFIX_PATH'])
    found = get_package_prefix(PACKAGE)
    assert os.path.realpath(found) == os.path.realpath(install_prefix)
    for exe in CASES:
        assert os.access(os.path.join(found, 'lib', PACKAGE, exe), os.X_OK), exe
    return found


def _params_for(exe, extra):
    params = dict(extra, rate_hz=RATE_HZ)
    if exe in ('plant', 'graph'):
        params.update(PLANT_PARAMS)
    return params


def _log(tmp_path, name):
    path = tmp_path / f'{name}.log'
    return path.read_text(errors='replace') if path.exists() else ''


def _measure_rate(probe, topic, window):
    """
    Return (samples per second, messages per second) of ``topic`` over ``window`` s.

    The sample rate counts distinct stamps: a voltage node's watchdog may publish a fail-safe
    voltage for a sample besides (or before) the regular one.
    """
    start = time.monotonic_ns()
    probe.spin(window)
    arrival, stamp = probe.stamps(topic, since_ns=start)
    return len(set(stamp.tolist())) / window, len(arrival) / window


@pytest.mark.parametrize('exe', list(CASES))
def test_executable_comes_up_keeps_its_rate_and_exits_cleanly_on_sigint(
        exe, prefix, ros_env, tmp_path):
    params_file, feeders, topic = CASES[exe]
    params_file = os.path.join(CONFIG, params_file)
    with Processes(prefix=prefix, env=ros_env, log_dir=tmp_path) as procs, \
            Probe(topics=[topic], publish=['/damper/voltage'] if exe == 'plant' else ()
                  ) as probe:
        for feeder, extra in feeders:
            procs.start(feeder, params_file=params_file, params=_params_for(feeder, extra))
        proc = procs.start(exe, params_file=params_file, params=_params_for(exe, {}))
        # up: the output topic flows (bounded: imports, discovery, the plant's start delay)
        up = probe.spin_until(lambda: probe.count(topic) >= 200, timeout=45.0)
        assert up, (f'{exe}: {probe.count(topic)} messages on {topic} after 45 s\n'
                    + _log(tmp_path, exe)[-2000:])
        assert proc.poll() is None, _log(tmp_path, exe)[-2000:]
        probe.spin(1.0)     # past the start-up transient
        rate, messages = _measure_rate(probe, topic, WINDOW)
        print(f'{exe}: {topic} at {rate:.0f} samples/s ({messages:.0f} messages/s)')
        assert abs(rate - RATE_HZ) <= 0.2 * RATE_HZ, f'{exe}: {topic} at {rate:.0f} Hz'
        code = procs.stop(exe, sig=signal.SIGINT, timeout=15.0)
        assert code == 0, f'{exe} exited {code} on SIGINT\n' + _log(tmp_path, exe)[-2000:]
    assert 'Traceback' not in _log(tmp_path, exe)


#: (exe, case) -> (params file text, text the one line must contain)
BAD = {
    'negative v_max': ('/**:\n  ros__parameters:\n    v_max: -1.0\n', 'v_max'),
    'negative rate': ('/**:\n  ros__parameters:\n    rate_hz: -5.0\n', 'rate_hz'),
    'unknown damper model': ('/**:\n  ros__parameters:\n    damper.model: magic\n',
                             'damper.model'),
    'malformed yaml': ('/**:\n  ros__parameters:\n    v_max: [1.0\n  bad: : :\n', 'bad.yaml'),
    'best effort in lockstep': ('/**:\n  ros__parameters:\n    lockstep: true\n'
                                '    sample_reliability: best_effort\n', 'sample_reliability'),
}
V_MAX_EXES = ('plant', 'damper_identifier', 'inverse_controller', 'lqg_controller',
              'constant_voltage', 'graph')
BAD_CASES = ([(exe, 'negative v_max') for exe in V_MAX_EXES]
             + [('reference_controller', 'negative rate')]
             + [(exe, 'unknown damper model') for exe in ('plant', 'graph')]
             + [(exe, 'best effort in lockstep') for exe in ('plant', 'inverse_controller')]
             + [(exe, 'malformed yaml') for exe in CASES])


@pytest.mark.parametrize('exe,case', BAD_CASES)
def test_bad_params_file_exits_non_zero_with_one_clear_line(
        exe, case, prefix, ros_env, tmp_path):
    text, needle = BAD[case]
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    cmd = [os.path.join(prefix, 'lib', PACKAGE, exe), '--ros-args', '--params-file', str(path)]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=60.0)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.communicate(timeout=10.0)
    text = (out + err).decode(errors='replace')
    lines = [line for line in text.splitlines() if line.strip()]
    assert proc.returncode == 2, text
    assert 'Traceback' not in text
    assert len(lines) == 1, text
    assert needle in lines[0] and lines[0].startswith(f'{exe}: '), lines[0]
