"""
Fail-safe across processes: a semi-active damper must fail passive (0 V), say so, and recover.

Plant, damper_identifier, reference_controller and inverse_controller run as four processes
(started as ``ros2 run`` does) in real time at 200 Hz, a rate this loaded 2-core machine
sustains for four Python processes (5 ms periods: the fail-safe bound of 3 periods is 15 ms).
The El Centro record plays at its recorded speed with control from t = 0, so the controller
commands voltages throughout.

- SIGKILL of the inverse controller: the plant holds the last voltage for at most
  ``timeout_periods`` (3) samples, then applies 0 V, and its /diagnostics status is ERROR with
  the reason; a restarted inverse controller brings it back (OK, applied == commanded). A
  ``recorder`` process records every contract topic throughout (the plant starts only once
  the recorder is subscribed); its bag, read back after the run, must show the same: every
  plant sample once on /structure/state and /damper/applied_voltage (none lost), 0 V applied
  from at most 3 periods after the kill until the restarted controller's first voltage,
  non-zero voltages applied as commanded after it, and the plant's ERROR then OK on
  /diagnostics. The rate stays 200 Hz (no SCHED_FIFO needed): the bag's checks do not
  depend on the rate.
- NaN on a sensor topic (the plant's /structure/state relayed by the test, which corrupts it
  for a while): the controllers publish the fail-safe 0 V for those samples and report ERROR
  with the reason; when the data is finite again they recover.
"""

import math
import os
import signal
import time

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from mr_adaptive_control import cdr
from mr_adaptive_control import topics as T
from mr_adaptive_control.bag import open_bag
from mr_adaptive_control.cdr import header_stamp_ns
from mr_adaptive_control.harness import Probe, Processes

pytestmark = pytest.mark.ros

PACKAGE = 'mr_adaptive_control'
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS_FILE = os.path.join(REPO, 'config', 'el_centro_adaptive.yaml')
RATE_HZ = 200.0
DT_NS = int(round(1e9 / RATE_HZ))
TIMEOUT_PERIODS = 3
CONTROLLERS = ('damper_identifier', 'reference_controller', 'inverse_controller')
SHARED = {'rate_hz': RATE_HZ, 'timeout_periods': TIMEOUT_PERIODS, 'fail_safe_voltage': 0.0}
# ``plant:`` overrides: the params file's plant section beats a plain -p
PLANT = dict(SHARED, **{'plant:duration': 0.0, 'plant:min_subscribers': 0,
                        'plant:start_delay': 1.0, 'plant:control_start': 0.0,
                        'plant:excitation.delay': 0.0, 'plant:excitation.time_scale': 1.0})
ERROR = 2
WARN = 1
OK = 0


@pytest.fixture
def prefix(install_prefix, ros_env, monkeypatch):
    """Return the package prefix from the ament index, as ``ros2 run`` finds it."""
    from ament_index_python.packages import get_package_prefix
    monkeypatch.setenv('AMENT_PREFIX_PATH', ros_env['AMENT_PREFIX_PATH'])
    return get_package_prefix(PACKAGE)


def _samples(probe, topic, since_ns=0, shift=0):
    """Return {sample index: value} of a voltage topic (last message per stamp wins)."""
    out = {}
    for _, msg in probe.messages(topic, since_ns):
        k = T.stamp_to_ns(msg.header.stamp) // DT_NS - shift
        out[k] = float(msg.position[0])
    return out


def _applied(probe, since_ns=0):
    """Return {k: voltage the plant applied over [t_k, t_k+1]} (applied_voltage is t_k+1)."""
    return _samples(probe, '/damper/applied_voltage', since_ns, shift=1)


def _status(probe, node, since_ns=0):
    """Return [(arrival ns, level, message)] of ``node``'s /diagnostics statuses."""
    return [(at, level, msg) for at, name, level, msg, _ in probe.diagnostics(since_ns)
            if name.endswith('/' + node)]


def _follows(probe, since_ns):
    """Return the share of samples since ``since_ns`` whose applied voltage is the command."""
    commanded = _samples(probe, '/damper/voltage', since_ns)
    applied = _applied(probe, since_ns)
    common = [k for k in applied if k in commanded]
    if not common:
        return 0.0, 0
    same = sum(1 for k in common if abs(applied[k] - commanded[k]) <= 1e-12)
    return same / len(common), len(common)


def _read_bag(path):
    """
    Return the bag's plant samples, voltages and plant statuses.

    ``{'state': [k], 'applied': {k: V over [t_k, t_k+1]}, 'applied_k': [k + 1], 'voltage':
    [(log ns, k, V)], 'plant': [(log ns, level, message)]}``, in log-time order.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message
    decoder = cdr.JointStateDecoder()
    out = {'state': [], 'applied': {}, 'applied_at': {}, 'applied_k': [], 'voltage': [],
           'plant': []}
    for topic, log_ns, _, data in open_bag(path).messages():
        if topic == T.STRUCTURE_STATE.name:
            out['state'].append(header_stamp_ns(data) // DT_NS)
        elif topic == T.APPLIED_VOLTAGE.name:
            ns, position, _ = decoder.decode(data)
            out['applied_k'].append(ns // DT_NS)
            out['applied'][ns // DT_NS - 1] = position[0]
            out['applied_at'][ns // DT_NS - 1] = log_ns
        elif topic == T.VOLTAGE.name:
            ns, position, _ = decoder.decode(data)
            out['voltage'].append((log_ns, ns // DT_NS, position[0]))
        elif topic == T.DIAGNOSTICS.name:
            for status in deserialize_message(data, DiagnosticArray).status:
                if status.name.endswith('/plant'):
                    level = status.level
                    level = int.from_bytes(level, 'little') if isinstance(
                        level, bytes) else int(level)
                    out['plant'].append((log_ns, level, status.message))
    return out


def _check_bag(path, killed_ns, restarted_ns):
    """Assert what the issue asks of the bag of the kill/restart run; return a summary line."""
    bag = _read_bag(path)
    state = bag['state']
    assert state, 'no /structure/state in the bag'
    last_k = max(state)
    assert sorted(state) == list(range(last_k + 1)), (
        f'/structure/state in the bag: {len(state)} messages for samples 0..{last_k}, '
        f'missing {sorted(set(range(last_k + 1)) - set(state))[:10]}, '
        f'{len(state) - len(set(state))} duplicated')
    applied_k = bag['applied_k']
    assert sorted(applied_k) == list(range(min(applied_k), last_k + 1)) and min(
        applied_k) <= 1, '/damper/applied_voltage lost or duplicated samples in the bag'
    old = [k for at, k, _ in bag['voltage'] if at < restarted_ns]
    assert old, 'the bag lacks the voltages before the kill'
    last_old = max(old)
    applied = bag['applied']
    held = [k for k in range(last_old + 1, last_old + TIMEOUT_PERIODS + 1) if applied[k] != 0.0]
    # After at most 3 held periods the plant applies 0 V until the restarted controller's
    # voltages come. The plant's applied voltage is the record: the recorder may match the
    # restarted controller's publisher a few samples after the plant does (DDS discovery),
    # so its first voltages can be missing from the bag while the plant applied them.
    resumed = [k for k in sorted(applied) if k > last_old + TIMEOUT_PERIODS and applied[k]]
    assert resumed, 'no voltage applied after the fail-safe'
    first_new = resumed[0]
    assert bag['applied_at'][first_new] >= restarted_ns, (
        f'{applied[first_new]} V applied at k={first_new} before the restart')
    fail_safe = range(last_old + TIMEOUT_PERIODS + 1, first_new)
    assert len(fail_safe) > 50, (last_old, first_new)
    commanded = {k: v for at, k, v in bag['voltage'] if at >= restarted_ns}
    after = [k for k in sorted(commanded) if k > first_new + 50 and k in applied]
    same = sum(1 for k in after if abs(applied[k] - commanded[k]) <= 1e-12)
    nonzero = sum(1 for k in after if applied[k] > 0.0)
    assert len(after) > 200 and same > 0.8 * len(after), (same, len(after))
    assert nonzero > 0.1 * len(after), f'only {nonzero} of {len(after)} voltages above 0 V'
    errors = [(at, msg) for at, level, msg in bag['plant'] if level == ERROR and at > killed_ns]
    assert errors and 'fail-safe' in errors[0][1], bag['plant'][-10:]
    oks = [msg for at, level, msg in bag['plant'] if at > errors[0][0] and (
        level == OK or (level == WARN and 'real time not kept' in msg))]
    assert oks, 'no OK of the plant after its ERROR in the bag'
    return (f'bag: samples 0..{last_k} each once on /structure/state; last voltage of the '
            f'killed controller k={last_old}, {len(held)} held, 0 V for k={fail_safe.start}.. '
            f'{first_new - 1} ({len(fail_safe)} samples), restarted controller from '
            f'k={first_new}: {same / len(after):.1%} applied == commanded, {nonzero} of '
            f'{len(after)} above 0 V; plant ERROR "{errors[0][1]}" then OK "{oks[0]}"')


def _wait_running(probe, procs, tmp_path, timeout=60.0):
    ok = probe.spin_until(lambda: probe.count('/damper/applied_voltage') > 200
                          and _follows(probe, 0)[1] > 100, timeout)
    logs = {n: (tmp_path / f'{n}.log').read_text(errors='replace')[-1500:]
            for n in procs.procs}
    assert ok, f'graph not running after {timeout} s: {logs}'


@pytest.mark.slow
def test_killed_inverse_controller_gives_0v_within_3_periods_error_and_recovery(
        prefix, ros_env, tmp_path):
    topics = ['/damper/voltage', '/damper/applied_voltage', '/diagnostics']
    bag_dir = tmp_path / 'bag'
    with Processes(prefix=prefix, env=ros_env, log_dir=tmp_path) as procs, Probe(
            topics=topics) as probe:
        procs.start('recorder', params={'out': str(bag_dir)})
        for exe in CONTROLLERS:
            procs.start(exe, params_file=PARAMS_FILE, params=SHARED)
        # the plant starts once the three controllers and the recorder take /structure/state
        procs.start('plant', params_file=PARAMS_FILE,
                    params=dict(PLANT, **{'plant:min_subscribers': 4}))
        _wait_running(probe, procs, tmp_path)
        probe.spin(1.0)
        share, n = _follows(probe, 0)
        assert share > 0.8, f'applied == commanded for only {share:.0%} of {n} samples'
        commanded = _samples(probe, '/damper/voltage')
        assert max(commanded.values()) > 0.0, 'the controller never commanded a voltage'

        killed_at = time.monotonic_ns()
        killed_wall = time.time_ns()          # the recorder's log time is the wall clock
        procs.stop('inverse_controller', sig=signal.SIGKILL, timeout=10.0)
        probe.spin(1.0)
        last = max(_samples(probe, '/damper/voltage'))       # the last voltage that came
        applied = _applied(probe)
        after = sorted(k for k in applied if k > last)
        assert len(after) > 100, 'the plant stopped sampling'
        held = [k for k in after if applied[k] != 0.0]
        # held for at most 3 periods after the last voltage, 0 V from then on
        assert all(k <= last + TIMEOUT_PERIODS for k in held), (last, held[:10])
        assert all(applied[k] == 0.0 for k in after if k > last + TIMEOUT_PERIODS)
        errors = [(at, msg) for at, level, msg in _status(probe, 'plant', killed_at)
                  if level == ERROR]
        assert errors and 'fail-safe' in errors[0][1], _status(probe, 'plant', killed_at)
        print(f'\n{RATE_HZ:.0f} Hz: inverse_controller SIGKILLed; the plant held the last '
              f'voltage for {len(held)} sample(s), then 0 V; ERROR "{errors[0][1]}" '
              f'{(errors[0][0] - killed_at) * 1e-6:.1f} ms after the kill')

        restarted_at = time.monotonic_ns()
        restarted_wall = time.time_ns()
        procs.start('inverse_controller', params_file=PARAMS_FILE, params=SHARED,
                    name='inverse_controller_2')
        back = probe.spin_until(lambda: _follows(probe, restarted_at)[1] > 200, 60.0)
        assert back, 'no voltage from the restarted inverse controller within 60 s'
        # 2 s more (400 samples): the recorder can match the restarted controller's publisher
        # over half a second after the plant does (seen in CI), and the bag check wants 200
        # recorded voltages past the restart
        probe.spin(2.0)
        # recovered: a status without the fail-safe (OK, or on a loaded machine the plant's
        # real-time WARN)
        oks = [msg for _, level, msg in _status(probe, 'plant', restarted_at)
               if level == OK or (level == WARN and 'real time not kept' in msg)]
        assert oks, _status(probe, 'plant', restarted_at)
        share, n = _follows(probe, restarted_at)
        print(f'restarted: applied == commanded for {share:.1%} of {n} samples')
        assert share > 0.8
        assert max(_samples(probe, '/damper/voltage', restarted_at).values()) > 0.0
        # the plant first, so that its last sample reaches the recorder; then the recorder
        # (SIGINT: it drains what is queued and closes the bag)
        assert procs.stop('plant') == 0, (tmp_path / 'plant.log').read_text()[-1500:]
        code = procs.stop('recorder', timeout=20.0)
        assert code == 0, (tmp_path / 'recorder.log').read_text()[-1500:]
    print(_check_bag(bag_dir, killed_wall, restarted_wall))


def test_nan_on_a_sensor_topic_gives_fail_safe_error_and_recovery(prefix, ros_env, tmp_path):
    topics = ['/damper/voltage', '/damper/applied_voltage', '/diagnostics']
    corrupt = {'on': False, 'stamps': []}
    with Processes(prefix=prefix, env=ros_env, log_dir=tmp_path) as procs, Probe(
            topics=topics) as probe:
        # relay the plant's /structure/state (remapped to raw/...) to /structure/state,
        # with NaN in floor 1's displacement while ``corrupt['on']``
        relay = probe.node.create_publisher(JointState, 'structure/state',
                                            T.STRUCTURE_STATE.qos)

        def forward(msg):
            if corrupt['on']:
                position = list(msg.position)
                position[0] = math.nan
                msg.position = position
                corrupt['stamps'].append(T.stamp_to_ns(msg.header.stamp) // DT_NS)
            relay.publish(msg)

        probe.node.create_subscription(JointState, 'raw/structure/state', forward,
                                       T.STRUCTURE_STATE.qos)
        for exe in CONTROLLERS:
            procs.start(exe, params_file=PARAMS_FILE, params=SHARED)
        procs.start('plant', params_file=PARAMS_FILE, params=PLANT,
                    ros_args=['-r', 'structure/state:=raw/structure/state'])
        _wait_running(probe, procs, tmp_path)
        probe.spin(1.0)

        started_at = time.monotonic_ns()
        corrupt['on'] = True
        probe.spin(0.5)
        corrupt['on'] = False
        stopped_at = time.monotonic_ns()
        probe.spin(1.5)
        bad = set(corrupt['stamps'])
        assert len(bad) > 0.5 * 0.5 * RATE_HZ, f'only {len(bad)} corrupted samples relayed'
        commanded = _samples(probe, '/damper/voltage', started_at)
        answered = [k for k in sorted(bad) if k in commanded]
        assert len(answered) > 0.9 * len(bad)
        assert all(commanded[k] == 0.0 for k in answered), 'a NaN sample got a voltage != 0'
        applied = _applied(probe, started_at)
        assert all(applied[k] == 0.0 for k in answered[TIMEOUT_PERIODS:] if k in applied)
        errors = [msg for _, level, msg in _status(probe, 'inverse_controller', started_at)
                  if level == ERROR]
        # on a loaded machine the watchdog may speak first ('no sample for >= 3 periods')
        nan_errors = [msg for msg in errors if 'non-finite' in msg]
        assert nan_errors, _status(probe, 'inverse_controller', started_at)
        after = [k for k in commanded if k > max(bad) + TIMEOUT_PERIODS]
        assert len(after) > 100
        recovered = [msg for at, level, msg in _status(probe, 'inverse_controller', stopped_at)
                     if level == OK]
        assert recovered, _status(probe, 'inverse_controller', stopped_at)
        share, n = _follows(probe, stopped_at + int(0.5e9))
        values = np.array([commanded[k] for k in after])
        print(f'\n{RATE_HZ:.0f} Hz: {len(bad)} NaN samples -> {len(answered)} fail-safe 0 V '
              f'voltages, inverse ERROR "{nan_errors[0]}"; after: OK, applied == commanded for '
              f'{share:.1%} of {n} samples, max voltage {values.max():.2f} V')
        assert share > 0.8 and values.max() > 0.0
