"""
The sample timeline across processes: a restarted plant, future stamps, the end of a run.

Plant, damper_identifier, reference_controller and inverse_controller run as four processes
(started as ``ros2 run`` does) in real time at 200 Hz (as in ``test_failsafe.py``), El Centro
at its recorded speed with control from t = 0. The fail-safe voltage is 0.123 V, a value
the inverse law does not give, so a fail-safe voltage is told from a computed one by value.

- The plant stopped mid-run and started again, the controllers kept up: the new run's
  stamps go back to 0; each controller starts a new run (algorithm rebuilt, 'new run' on
  /diagnostics) and the inverse controller's voltages are computed ones again within a few
  periods of the new run's first sample.
- One finite message each on /structure/state, /damper/force_command and /damper/estimate
  stamped 100 s ahead: rejected as implausible (counted, WARN on /diagnostics); the
  voltages of the samples after it are computed ones, none is stamped past the real run.
- The plant's ``duration`` ends: /damper/voltage goes quiet within 0.5 s, every controller
  reports OK 'idle: run ended ...'; a plant started again then gets its voltages at once.
"""

import os
import time

import pytest
from sensor_msgs.msg import JointState

from mr_adaptive_control import topics as T
from mr_adaptive_control.harness import Probe, Processes

pytestmark = [pytest.mark.ros, pytest.mark.slow]

PACKAGE = 'mr_adaptive_control'
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS_FILE = os.path.join(REPO, 'config', 'el_centro_adaptive.yaml')
RATE_HZ = 200.0
DT_NS = int(round(1e9 / RATE_HZ))
FAIL_SAFE = 0.123
#: a few periods: what "controls again" may take after a new run's first sample (25 ms)
FEW = 5
CONTROLLERS = ('damper_identifier', 'reference_controller', 'inverse_controller')
SHARED = {'rate_hz': RATE_HZ, 'timeout_periods': 3, 'fail_safe_voltage': FAIL_SAFE}
# ``plant:`` overrides: the params file's plant section beats a plain -p. The plant starts
# once the three controllers and the probe take /structure/state.
PLANT = dict(SHARED, **{'plant:duration': 0.0, 'plant:min_subscribers': 4,
                        'plant:start_delay': 0.5, 'plant:control_start': 0.0,
                        'plant:excitation.delay': 0.0, 'plant:excitation.time_scale': 1.0})
OK, WARN = 0, 1


@pytest.fixture
def prefix(install_prefix, ros_env, monkeypatch):
    """Return the package prefix from the ament index, as ``ros2 run`` finds it."""
    from ament_index_python.packages import get_package_prefix
    monkeypatch.setenv('AMENT_PREFIX_PATH', ros_env['AMENT_PREFIX_PATH'])
    return get_package_prefix(PACKAGE)


def _voltages(probe, since_ns=0):
    """Return {sample index: voltage} of /damper/voltage arrived since ``since_ns``."""
    return {T.stamp_to_ns(msg.header.stamp) // DT_NS: float(msg.position[0])
            for _, msg in probe.messages('/damper/voltage', since_ns)}


def _last_state_k(probe, since_ns=0):
    rows = probe.messages('/structure/state', since_ns)
    return max((T.stamp_to_ns(msg.header.stamp) // DT_NS for _, msg in rows), default=-1)


def _status(probe, node, since_ns=0):
    """Return [(arrival ns, level, message, values)] of ``node``'s /diagnostics statuses."""
    return [(at, level, msg, values) for at, name, level, msg, values
            in probe.diagnostics(since_ns) if name.endswith('/' + node)]


def _start_graph(procs, probe, plant=PLANT, name='plant'):
    for exe in CONTROLLERS:
        procs.start(exe, params_file=PARAMS_FILE, params=SHARED)
    procs.start('plant', params_file=PARAMS_FILE, params=plant, name=name)
    _wait_controlled(procs, probe, 0)


def _wait_controlled(procs, probe, since_ns, timeout=60.0):
    """Wait for 100 computed (not fail-safe) voltages arrived since ``since_ns``."""
    ok = probe.spin_until(lambda: sum(
        v != FAIL_SAFE for v in _voltages(probe, since_ns).values()) > 100, timeout)
    logs = {n: procs.log(n)[-1500:] for n in procs.procs}
    assert ok, f'no control within {timeout} s: {logs}'


def _first_computed(voltages):
    """Return the first sample index with a computed voltage, and the computed share after."""
    ks = sorted(voltages)
    first = next(k for k in ks if voltages[k] != FAIL_SAFE)
    after = [k for k in ks if k > first]
    share = sum(voltages[k] != FAIL_SAFE for k in after) / max(1, len(after))
    return first, share, len(after)


def test_a_restarted_plant_is_a_new_run_and_control_resumes_within_a_few_periods(
        prefix, ros_env, tmp_path):
    topics = ['/damper/voltage', '/structure/state', '/diagnostics']
    with Processes(prefix=prefix, env=ros_env, log_dir=tmp_path) as procs, Probe(
            topics=topics) as probe:
        _start_graph(procs, probe)
        probe.spin_until(lambda: _last_state_k(probe) > 3 * RATE_HZ, 30.0)
        assert procs.stop('plant') == 0
        old_last = _last_state_k(probe)
        probe.spin(0.5)                       # the controllers fail safe meanwhile
        restarted_at = time.monotonic_ns()
        procs.start('plant', params_file=PARAMS_FILE, params=PLANT, name='plant_2')
        probe.spin_until(lambda: _last_state_k(probe, restarted_at) > 1.5 * RATE_HZ, 60.0)
        # the new run's voltages: stamps from 0 on, below the old run's last one
        new = {k: v for k, v in _voltages(probe, restarted_at).items() if k < old_last}
        assert new, f'no voltage for the new run (old run ended at sample {old_last}): ' \
            f'{sorted(_voltages(probe, restarted_at).items())[:5]}'
        first, share, n = _first_computed(new)
        new_runs = {node: [msg for _, _, msg, _ in _status(probe, node, restarted_at)
                           if msg.startswith('new run')] for node in CONTROLLERS}
        print(f'\n{RATE_HZ:.0f} Hz: plant stopped at sample {old_last} and restarted; the '
              f'inverse controller computed voltages from sample {first} of the new run '
              f'({share:.1%} of the {n} after it); {new_runs["inverse_controller"][:1]}')
        assert first <= FEW, f'first computed voltage of the new run at sample {first}'
        assert share > 0.9 and n > 100, (share, n)
        assert all(new_runs.values()), new_runs


def test_future_stamped_messages_are_rejected_and_control_goes_on(prefix, ros_env, tmp_path):
    topics = ['/damper/voltage', '/structure/state', '/diagnostics']
    injected = [T.STRUCTURE_STATE.name, T.FORCE_COMMAND.name, T.DAMPER_ESTIMATE.name]
    with Processes(prefix=prefix, env=ros_env, log_dir=tmp_path) as procs, Probe(
            topics=topics, publish=injected) as probe:
        _start_graph(procs, probe)
        # each reader of the injected topics matched (the three controllers read the state),
        # or a message reaches only some of them and the counts below miss it
        readers = {T.STRUCTURE_STATE.name: 3, T.FORCE_COMMAND.name: 1, T.DAMPER_ESTIMATE.name: 1}
        assert probe.spin_until(lambda: all(probe.subscription_count(name) >= count
                                            for name, count in readers.items()), 10.0), {
            name: probe.subscription_count(name) for name in injected}
        now = _last_state_k(probe)
        future = now + int(100 * RATE_HZ)
        stamp = T.SampleClock.from_rate(RATE_HZ).stamp(future)
        state = JointState()
        state.header.stamp = stamp
        state.name = T.floor_names(3) + [T.STROKE_NAME]
        state.position = [1e-3, 2e-3, 3e-3, 1e-3]
        state.velocity = [1e-2, 2e-2, 3e-2, 1e-2]
        estimate = T.vector_message(stamp, T.ESTIMATE_NAMES(), [
            300.0, 10.0, 6e5, 1440.0, 200.0, 250.0, 8.0, 1000.0, 600.0, 170.0, 0.0, 0.0,
            0.0, 1.0])
        injected_at = time.monotonic_ns()
        probe.publish(T.STRUCTURE_STATE.name, state)
        probe.publish(T.FORCE_COMMAND.name, T.scalar_wrench(stamp, 100.0))
        probe.publish(T.DAMPER_ESTIMATE.name, estimate)
        probe.spin(2.0)
        voltages = _voltages(probe, injected_at)
        assert max(voltages) < now + 10 * RATE_HZ, f'a voltage stamped {max(voltages)}'
        later = [k for k in voltages if k > now + 4 * FEW]
        computed = sum(voltages[k] != FAIL_SAFE for k in later)
        counts = {node: int(_status(probe, node, injected_at)[-1][3].get('implausible', -1))
                  for node in CONTROLLERS}
        warnings = [msg for _, level, msg, _ in _status(probe, 'inverse_controller',
                                                        injected_at)
                    if level == WARN and 'implausible' in msg]
        print(f'\n{RATE_HZ:.0f} Hz: 3 messages stamped 100 s ahead at sample {now}: '
              f'{computed} of {len(later)} later voltages computed; implausible counted '
              f'{counts}; inverse WARN {warnings[:1]}')
        assert len(later) > 200 and computed > 0.9 * len(later), (computed, len(later))
        assert counts == {'damper_identifier': 1, 'reference_controller': 1,
                          'inverse_controller': 3}, counts
        assert warnings, _status(probe, 'inverse_controller', injected_at)[:5]


def test_the_end_of_a_run_quiets_the_voltage_and_the_controllers_idle_until_the_next(
        prefix, ros_env, tmp_path):
    topics = ['/damper/voltage', '/structure/state', '/diagnostics']
    duration = 3.0
    last = int(duration * RATE_HZ)
    plant = dict(PLANT, **{'plant:duration': duration})
    with Processes(prefix=prefix, env=ros_env, log_dir=tmp_path) as procs, Probe(
            topics=topics) as probe:
        _start_graph(procs, probe, plant)
        assert probe.spin_until(lambda: _last_state_k(probe) >= last, 30.0)
        ended_at = max(at for at, msg in probe.messages('/structure/state')
                       if T.stamp_to_ns(msg.header.stamp) // DT_NS == last)
        probe.spin(2.0)
        quiet_from = ended_at + int(0.5e9)
        after = probe.messages('/damper/voltage', quiet_from)
        final = {node: _status(probe, node)[-1][1:3] for node in CONTROLLERS}
        print(f'\n{RATE_HZ:.0f} Hz: run ended at sample {last}; {len(after)} voltages '
              f'later than 0.5 s after it; final statuses {final}')
        assert not after, f'{len(after)} voltages, stamps from ' \
            f'{T.stamp_to_ns(after[0][1].header.stamp) // DT_NS}'
        assert all(level == OK and msg.startswith('idle: run ended at 3 s')
                   for level, msg in final.values()), final
        # the next run: voltages computed from its first samples on
        assert procs.stop('plant') == 0
        restarted_at = time.monotonic_ns()
        procs.start('plant', params_file=PARAMS_FILE, params=plant, name='plant_2')
        probe.spin_until(lambda: _last_state_k(probe, restarted_at) > RATE_HZ, 60.0)
        first, share, n = _first_computed(_voltages(probe, restarted_at))
        print(f'next run: computed voltages from sample {first} ({share:.1%} of {n} after)')
        assert first <= FEW and share > 0.9 and n > 100, (first, share, n)
