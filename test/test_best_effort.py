"""
``sample_reliability: best_effort``: a real-time graph over best-effort data topics.

Three processes started as ``ros2 run`` starts them (plant, constant_voltage, recorder), all
with ``sample_reliability: best_effort``, at 200 Hz for 4 s: the loop runs, a best-effort
probe sees the samples and their voltages, the recorder (set the same way) records them, and
a reader with the contract's default reliable QoS gets nothing, as DDS says (a reliable
reader does not match a best-effort writer; hence the recorder's parameter).
"""

import pytest

from mr_adaptive_control import topics as T
from mr_adaptive_control.bag import open_bag
from mr_adaptive_control.harness import Probe, Processes

pytestmark = pytest.mark.ros

RATE_HZ = 200.0
DURATION = 4.0
DT_NS = int(round(1e9 / RATE_HZ))
BEST_EFFORT = {'rate_hz': RATE_HZ, 'sample_reliability': 'best_effort'}


def _finished(probe):
    for _, msg in probe.messages('/diagnostics'):
        for status in msg.status:
            if status.name.endswith('/plant') and status.message.startswith('finished'):
                return True
    return False


def test_best_effort_graph_runs_and_is_recorded_and_a_reliable_reader_gets_nothing(
        install_prefix, ros_env, tmp_path):
    steps = int(DURATION * RATE_HZ)
    bag_dir = tmp_path / 'bag'
    with Processes(prefix=install_prefix, env=ros_env, log_dir=tmp_path) as procs, Probe(
            topics=['/structure/state', '/damper/voltage', '/diagnostics'],
            reliability='best_effort', depth=4 * steps) as probe, Probe(
            topics=['/structure/state'], name='reliable_probe') as reliable:
        procs.start('recorder', params={'out': str(bag_dir), 'sample_reliability':
                                        'best_effort'})
        procs.start('constant_voltage', params=dict(BEST_EFFORT, voltage=1.0))
        # state readers: constant_voltage, the recorder, the best-effort probe
        procs.start('plant', params=dict(BEST_EFFORT, duration=DURATION, min_subscribers=3,
                                         start_delay=1.0))
        assert probe.spin_until(lambda: _finished(probe), timeout=DURATION + 60.0), (
            tmp_path / 'plant.log').read_text()[-1500:]
        probe.spin(0.5)
        reliable.spin(0.2)
        states = {ns // DT_NS for ns in probe.stamps('/structure/state')[1].tolist()}
        voltages = {ns // DT_NS for ns in probe.stamps('/damper/voltage')[1].tolist()}
        assert len(states) >= 0.95 * steps and len(voltages) >= 0.95 * steps, (
            len(states), len(voltages), steps)
        assert reliable.messages('/structure/state') == []
        assert procs.stop('plant') == 0
        assert procs.stop('recorder', timeout=20.0) == 0, procs.log('recorder')[-1500:]
    recorded = [stamp // DT_NS for topic, _, stamp, _ in open_bag(bag_dir).messages()
                if topic == T.STRUCTURE_STATE.name]
    assert len(set(recorded)) >= 0.95 * steps, (len(set(recorded)), steps)
