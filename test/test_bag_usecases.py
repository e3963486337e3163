"""
The two replay use cases: re-identification from a bag, and a recorded excitation.

1. A graph run is recorded in-process (``RecorderNode`` on the harness's executor); the
   plant's sensor topics are replayed into a fresh ``damper_identifier``, whose estimates must
   equal the recorded ones (lockstep replay paced by ``/damper/estimate``: every sample, to
   1e-9; real time: the difference is reported).
2. The ``/ground/acceleration`` of a recorded run becomes a ground motion record again.
"""

import threading
import time

import numpy as np
import pytest

from mr_adaptive_control import topics as T
from mr_adaptive_control.bag.excitation import ground_motion_from_bag, is_bag_path
from mr_adaptive_control.bag.msgdefs import typestore
from mr_adaptive_control.bag.reader import BagError, open_bag
from mr_adaptive_control.bag.samples import write_synthetic_bag

MEASUREMENT = [t.name for t in T.MEASUREMENT_TOPICS]
#: What the identifier node subscribes to.
IDENTIFIER_INPUTS = [T.STRUCTURE_STATE.name, T.DAMPER_FORCE.name, T.APPLIED_VOLTAGE.name]

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory):
    """Record a 0.5 s lockstep run of plant + constant voltage + identifier; return the bag."""
    from rclpy.parameter import Parameter
    from mr_adaptive_control.harness import Graph
    from mr_adaptive_control.nodes.recorder import RecorderNode
    out = tmp_path_factory.mktemp('run') / 'bag'
    with Graph(['plant', 'constant_voltage', 'damper_identifier'], params={'duration': 0.5},
               node_params={'constant_voltage': {'voltage': 1.0}}) as graph:
        recorder = RecorderNode('recorder', out=out, topics=MEASUREMENT + ['/damper/estimate'],
                                context=graph.context,
                                parameter_overrides=[Parameter('use_sim_time', value=True)])
        graph.add_node('recorder', recorder)
        graph.run()
        graph.spin(0.2)
        counts = recorder.close()
    assert set(counts.values()) == {501}
    return out


def _estimates(path):
    store = typestore()
    return np.array([store.deserialize_cdr(bytes(d), 'sensor_msgs/msg/JointState').position
                     for _, _, _, d in open_bag(path).messages({'/damper/estimate'})])


def _as_recorded_in_real_time(path, out):
    """Copy bag ``path`` with the record times a real-time recorder gives: wall clock."""
    from mr_adaptive_control.bag.writer import BagWriter
    bag = open_bag(path)
    wall = 1_800_000_000 * 10**9
    with BagWriter(out) as writer:
        for name, info in bag.topics.items():
            writer.add_topic(name, info.type, info.qos)
        for topic, log, _, data in bag.messages():
            writer.write(topic, bytes(data), wall + log + 37_000, wall + log + 37_000)
    return out


@pytest.mark.parametrize('lockstep,real_time_bag', [(True, False), (False, False),
                                                    (True, True)])
def test_reidentification_from_bag(run_bag, lockstep, real_time_bag, tmp_path):
    """Replayed sensor topics into a fresh identifier reproduce the recorded estimates."""
    from mr_adaptive_control.harness import Graph
    from mr_adaptive_control.nodes.replay import replay
    recorded = _estimates(run_bag)
    if real_time_bag:     # pacing goes by header stamps, not the receipt times
        run_bag = _as_recorded_in_real_time(run_bag, tmp_path / 'real_time')
    counts = {}
    with Graph(['damper_identifier'], collect=['/damper/estimate'],
               lockstep=lockstep) as graph:
        graph.start()
        pace = '/damper/estimate' if lockstep else None
        thread = threading.Thread(target=lambda: counts.update(replay(
            # the topics the identifier reads: the wait ends once it subscribes to them
            str(run_bag), topics=IDENTIFIER_INPUTS, clock=lockstep, wait_for_subscribers=20.0,
            pace_topic=pace)))
        thread.start()
        end = time.monotonic() + 60.0
        while time.monotonic() < end and (
                thread.is_alive() or len(graph.collector.rows['/damper/estimate'])
                < len(recorded)):
            graph.spin(0.05)
        thread.join(timeout=10.0)
        data = graph.topic('/damper/estimate')
    assert counts == dict.fromkeys(IDENTIFIER_INPUTS, 501)
    reference = recorded[data.k]
    scale = np.maximum(np.abs(reference), 1e-12)
    worst = float(np.max(np.abs(data.position - reference) / scale))
    print(f'lockstep={lockstep}: {len(data.k)} of {len(recorded)} estimates,'
          f' max relative difference {worst:.3g}')
    if lockstep:
        assert np.array_equal(data.k, np.arange(len(recorded)))
        assert worst <= 1e-9
    else:
        assert len(data.k) >= 0.9 * len(recorded)


def test_recorded_excitation(run_bag, tmp_path):
    """The recorded ground acceleration comes back as the plant's record, sample for sample."""
    record = ground_motion_from_bag(run_bag)
    assert is_bag_path(run_bag) and not is_bag_path('el-centro')
    store = typestore()
    values = [store.deserialize_cdr(bytes(d), 'geometry_msgs/msg/AccelStamped').accel.linear.x
              for _, _, _, d in open_bag(run_bag).messages({'/ground/acceleration'})]
    assert np.array_equal(record.acceleration, values)
    assert abs(record.dt - 1e-3) < 1e-12 and record.time[0] == 0.0
    assert np.max(np.abs(record.acceleration)) > 0.0
    empty = tmp_path / 'empty'
    write_synthetic_bag(empty, duration=0.01, rate_hz=100, names={'/damper/force'})
    with pytest.raises(BagError, match='no topic /ground/acceleration'):
        ground_motion_from_bag(empty)
