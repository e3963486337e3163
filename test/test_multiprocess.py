"""
Real time at 1 kHz as four processes: plant, damper_identifier, reference_controller, inverse.

Each node runs as its own process, started as ``ros2 run`` starts it, with the package's params
file (the fully adaptive El Centro scenario) for 10 s of real time. A probe node in the test
records the stamps and arrival times of ``/structure/state`` and ``/damper/voltage``:

- none missing: every plant sample 0..N-1 gets its voltage on /damper/voltage;
- late: the plant's own counters (voltages that arrived after their sample was applied,
  samples it had to hold the previous voltage for, samples it applied the fail-safe to);
- latency: arrival of the voltage stamped t_k minus arrival of the sample t_k, both at the
  probe (the regular voltage of a sample is its last one: a watchdog's fail-safe voltage is
  only ever sent for a sample the inverse controller has not processed yet).

Printed: p50/p99/max latency, the late share, what the probe saw and every node's counters.
Asserted: the plant ran all its samples and every sample got its voltage, as the plant counts
them (late ones are counted, none may be missing). The probe is not asserted on: a fifth
Python process at 1 kHz on two cores, it lost samples (7740-9207 of 10001 in 3 of 6 fresh-clone
runs on 2026-12-21) that the graph did not. The nodes run as a lab would run them
next to a shaking table: SCHED_FIFO priority 50 (``MRAC_RT_PRIORITY``), which needs root (as
here and in CI); without it the test is skipped, since a 2-core machine then cannot hold
1 kHz across five Python processes (measured: 3 % of the voltages missing, p99 43 ms).
"""

import math
import os

import numpy as np
import pytest

from mr_adaptive_control.harness import Probe, Processes

pytestmark = [pytest.mark.ros, pytest.mark.slow]

PACKAGE = 'mr_adaptive_control'
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS_FILE = os.path.join(REPO, 'config', 'el_centro_adaptive.yaml')
RATE_HZ = 1000.0
DURATION = 10.0
CONTROLLERS = ('damper_identifier', 'reference_controller', 'inverse_controller')


@pytest.fixture
def prefix(install_prefix, ros_env, monkeypatch):
    """Return the package prefix from the ament index, as ``ros2 run`` finds it."""
    from ament_index_python.packages import get_package_prefix
    monkeypatch.setenv('AMENT_PREFIX_PATH', ros_env['AMENT_PREFIX_PATH'])
    return get_package_prefix(PACKAGE)


def _plant_status(probe):
    """Return (message, values) of the plant's last /diagnostics status, or (None, {})."""
    for _, msg in reversed(probe.messages('/diagnostics')):
        for status in msg.status:
            if status.name.endswith('/plant'):
                return status.message, {kv.key: kv.value for kv in status.values}
    return None, {}


def _controller_counters(probe):
    """Return {controller: its last /diagnostics counters} (samples, dropped, held, late)."""
    out = {}
    for _, msg in probe.messages('/diagnostics'):
        for status in msg.status:
            name = status.name.rsplit('/', 1)[-1]
            if name in CONTROLLERS:
                values = {kv.key: kv.value for kv in status.values}
                out[name] = {k: values[k] for k in ('samples', 'dropped', 'held', 'late',
                                                    'fail_safe_samples') if k in values}
    return out


@pytest.mark.parametrize('bundle', [False, True], ids=['five_sensor_topics', 'sensor_bundle'])
def test_four_processes_at_1khz_every_voltage_arrives(bundle, prefix, ros_env, tmp_path):
    """Also with ``sensor_bundle`` (the probe then proves the five topics still flow)."""
    if os.geteuid() != 0:
        pytest.skip('SCHED_FIFO (MRAC_RT_PRIORITY) needs root')
    ros_env = dict(ros_env, MRAC_RT_PRIORITY='50')
    # the probe (this process: its DDS threads start with the Probe and inherit the policy)
    # must not be the one that misses samples: real-time too, below the nodes
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(40))
    try:
        _four_processes(prefix, ros_env, tmp_path, bundle)
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def _four_processes(prefix, ros_env, tmp_path, bundle):
    steps = int(round(DURATION * RATE_HZ))
    shared = {'rate_hz': RATE_HZ, 'sensor_bundle': bundle}
    # the controllers first; once each one's output is up (seen by the probe), the plant,
    # which starts 2 s after its voltage subscription is matched (each controller
    # subscribes only to the sensors it needs, so no min_subscribers per sensor topic)
    # (``plant:`` overrides: the params file's plant section beats a plain ``-p``)
    plant = {**shared, 'plant:duration': DURATION, 'plant:min_subscribers': 0,
             'plant:start_delay': 2.0}
    outputs = ('/damper/voltage', '/damper/estimate', '/damper/force_command')
    with Processes(prefix=prefix, env=ros_env, log_dir=tmp_path) as procs, Probe(
            topics=['/structure/state', '/damper/voltage', '/diagnostics'], raw=True,
            depth=4 * steps) as probe:
        for exe in CONTROLLERS:
            procs.start(exe, params_file=PARAMS_FILE, params=shared)
        up = probe.spin_until(lambda: all(probe.node.count_publishers(t) >= 1
                                          for t in outputs), timeout=60.0)
        assert up, 'controllers not up within 60 s'
        procs.start('plant', params_file=PARAMS_FILE, params=plant)
        finished = probe.spin_until(
            lambda: (_plant_status(probe)[0] or '').startswith('finished'),
            timeout=DURATION + 90.0)
        # the last voltages: until the plant has counted one for every sample (or 5 s)
        probe.spin_until(lambda: int(_plant_status(probe)[1].get('with_voltage', -1)) == steps,
                         timeout=5.0)
        message, counters = _plant_status(probe)
        controllers = _controller_counters(probe)
        for name, proc in procs.procs.items():
            assert proc.poll() is None, f'{name} died: ' + (tmp_path / f'{name}.log').read_text()
        state_at, state_k = probe.stamps('/structure/state')
        volt_at, volt_k = probe.stamps('/damper/voltage')
    assert finished, f'plant not finished: {message} {counters}'
    dt_ns = int(round(1e9 / RATE_HZ))
    state_k = state_k // dt_ns
    volt_k = volt_k // dt_ns
    # the regular voltage of each sample is the last one that arrived for it
    last_voltage = {}
    for k, at in zip(volt_k.tolist(), volt_at.tolist()):
        last_voltage[k] = at
    first_state = {}
    for k, at in zip(state_k.tolist(), state_at.tolist()):
        first_state.setdefault(k, at)
    missing = [k for k in range(steps) if k not in last_voltage]
    latency = np.array([last_voltage[k] - first_state[k] for k in range(steps)
                        if k in last_voltage and k in first_state]) * 1e-9
    late = int(counters.get('late', -1))
    held = int(counters.get('held', -1))
    fail_safe = int(counters.get('fail_safe_samples', -1))
    p50, p99, worst = (np.percentile(latency, [50, 99]).tolist() + [float(latency.max())]
                       if latency.size else (np.nan, np.nan, np.nan))
    late_share = float(np.mean(latency > 1.0 / RATE_HZ)) if latency.size else math.nan
    load = os.getloadavg()
    print(f'\n4 processes (sensor_bundle {bundle}), {RATE_HZ:.0f} Hz, {DURATION:.0f} s, '
          f'{os.cpu_count()} cores, load {load[0]:.1f}/{load[1]:.1f}: sample -> voltage '
          f'latency p50 {p50 * 1e3:.2f} ms, p99 {p99 * 1e3:.2f} ms, max {worst * 1e3:.2f} '
          f'ms, {late_share:.1%} later than '
          f'one period; missing {len(missing)} of {steps} (first {missing[:5]}, '
          f'{sum(1 for k in missing if k >= 100)} after sample 100); plant: late '
          f'voltages {late} ({late / steps:.1%}), held {held} ({held / steps:.1%}), '
          f'fail-safe {fail_safe} ({fail_safe / steps:.1%}), on time '
          f'{counters.get("on_time")}; probe saw {len(first_state)} samples; controllers: '
          + '; '.join(f'{name} {values}' for name, values in controllers.items()))
    assert int(counters['k']) == steps
    # every sample got its voltage, as the plant itself counts them (the probe's own view,
    # printed above, is a fifth Python process at 1 kHz on two cores: it can lose samples
    # the graph did not)
    with_voltage = int(counters['with_voltage'])
    assert with_voltage == steps, f'{steps - with_voltage} of {steps} samples without a voltage'
