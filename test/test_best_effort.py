"""
``config/separate_processes.yaml``: real time over best-effort topics and the sensor bundle.

Three processes started as ``ros2 run`` starts them (plant, constant_voltage, recorder), all
with that params file (``sample_reliability: best_effort``, ``sensor_bundle: true``), at
200 Hz for 4 s: the loop runs on /structure/measurement, a best-effort probe sees the
samples on both forms and their voltages, the recorder (set the same way by the same file)
records them, and a reader with the contract's default reliable QoS gets nothing, as DDS
says (a reliable reader does not match a best-effort writer; hence the recorder's parameter).
"""

import os


import pytest

from mr_adaptive_control import topics as T
from mr_adaptive_control.bag import open_bag
from mr_adaptive_control.cdr import header_stamp_ns
from mr_adaptive_control.harness import Probe, Processes

pytestmark = pytest.mark.ros

RATE_HZ = 200.0
DURATION = 4.0
DT_NS = int(round(1e9 / RATE_HZ))
PARAMS_FILE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                           'config', 'separate_processes.yaml')
SAMPLES = (T.STRUCTURE_STATE.name, T.STRUCTURE_MEASUREMENT.name)


def _finished(probe):
    for _, msg in probe.messages('/diagnostics'):
        for status in msg.status:
            if status.name.endswith('/plant') and status.message.startswith('finished'):
                return True
    return False


def test_separate_processes_config_runs_best_effort_on_the_bundle_and_is_recorded(
        install_prefix, ros_env, tmp_path):
    steps = int(DURATION * RATE_HZ)
    bag_dir = tmp_path / 'bag'
    with Processes(prefix=install_prefix, env=ros_env, log_dir=tmp_path) as procs, Probe(
            topics=list(SAMPLES) + ['/damper/voltage', '/diagnostics'],
            reliability='best_effort', depth=4 * steps) as probe, Probe(
            topics=['/structure/state'], name='reliable_probe') as reliable:
        procs.start('recorder', params_file=PARAMS_FILE, params={'out': str(bag_dir)})
        procs.start('constant_voltage', params_file=PARAMS_FILE,
                    params={'rate_hz': RATE_HZ, 'voltage': 1.0})
        # bundle readers: constant_voltage, the recorder, the best-effort probe
        procs.start('plant', params_file=PARAMS_FILE,
                    params={'rate_hz': RATE_HZ, 'duration': DURATION, 'min_subscribers': 3,
                            'start_delay': 1.0})
        assert probe.spin_until(lambda: _finished(probe), timeout=DURATION + 60.0), (
            tmp_path / 'plant.log').read_text()[-1500:]
        probe.spin(0.5)
        reliable.spin(0.2)
        seen = {topic: {ns // DT_NS for ns in probe.stamps(topic)[1].tolist()}
                for topic in SAMPLES + ('/damper/voltage',)}
        assert all(len(k) >= 0.95 * steps for k in seen.values()), (
            {topic: len(k) for topic, k in seen.items()}, steps)
        assert reliable.messages('/structure/state') == []
        assert procs.stop('plant') == 0
        assert procs.stop('recorder', timeout=20.0) == 0, procs.log('recorder')[-1500:]
    recorded = {topic: set() for topic in SAMPLES}
    for topic, _, _, data in open_bag(bag_dir).messages():
        if topic in recorded:
            recorded[topic].add(header_stamp_ns(data) // DT_NS)
    assert all(len(k) >= 0.95 * steps for k in recorded.values()), (
        {topic: len(k) for topic, k in recorded.items()}, steps)
