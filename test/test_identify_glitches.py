"""
``mrac identify`` on a shipped bag with one glitched sample.

The bag ``bags/el-centro-adaptive`` is copied message for message, except one
``/damper/force`` (a ``wrench.force.x`` of 1e5 N or 1e7 N) or one stroke rate (the
``damper_stroke`` velocity of ``/structure/state``, 1e3 m/s) 2 s into the run; ``identify`` on
the copy is compared with ``identify`` on the original.
"""

import os

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from mr_adaptive_control import cdr
from mr_adaptive_control import topics as T
from mr_adaptive_control.bag.identify import identify
from mr_adaptive_control.bag.reader import open_bag
from mr_adaptive_control.bag.writer import BagWriter

SHIPPED = os.path.join(os.path.dirname(__file__), '..', 'bags', 'el-centro-adaptive')
GLITCH_INDEX = 2000                 # the sample 2 s into the bag


def _glitched_copy(path, topic, value):
    """Write the shipped bag to ``path`` with sample GLITCH_INDEX of ``topic`` set to value."""
    bag = open_bag(SHIPPED)
    cls = T.message_class(next(t for t in T.CONTRACT if t.name == topic))
    seen = 0
    with BagWriter(path, custom_data=bag.custom_data) as writer:
        for name, info in bag.topics.items():
            writer.add_topic(name, info.type)
        for name, log_time, publish_time, data in bag.messages():
            if name == topic:
                if seen == GLITCH_INDEX:
                    msg = deserialize_message(data, cls)
                    if topic == T.DAMPER_FORCE.name:
                        msg.wrench.force.x = value
                        data = serialize_message(msg)
                    else:       # the contract's own packing (rclpy pads JointState)
                        velocity = list(msg.velocity)
                        velocity[msg.name.index(T.STROKE_NAME)] = value
                        encoder = cdr.JointStateEncoder(list(msg.name), msg.header.frame_id,
                                                        n_velocity=len(velocity))
                        stamp = msg.header.stamp
                        data = encoder.encode(stamp.sec * 10 ** 9 + stamp.nanosec,
                                              list(msg.position), velocity)
                seen += 1
            writer.write(name, data, log_time, publish_time)
    return path


@pytest.fixture(scope='module')
def clean():
    """Return the estimates ``identify`` gives on the shipped bag."""
    return identify(SHIPPED)['history']['estimates'][:, :5]


@pytest.mark.ros
@pytest.mark.parametrize('topic, value', [
    (T.DAMPER_FORCE.name, 1e5), (T.DAMPER_FORCE.name, 1e7), (T.STRUCTURE_STATE.name, 1e3)])
def test_identify_on_a_bag_with_one_glitch_keeps_the_estimates(tmp_path, clean, topic, value):
    """The glitched sample is rejected: no theta moves by 1 %, and it is counted."""
    result = identify(_glitched_copy(tmp_path / 'glitched', topic, value))
    theta = result['history']['estimates'][:, :5]
    assert theta.shape == clean.shape
    moved = np.abs(theta[GLITCH_INDEX:] / clean[GLITCH_INDEX:] - 1.0).max()
    print(f'{topic} = {value:g}: largest move {moved:.2e}, rejected {result["rejected"]}')
    assert moved < 0.01
    assert result['rejected'] == 1
    np.testing.assert_array_equal(theta[:GLITCH_INDEX], clean[:GLITCH_INDEX])
