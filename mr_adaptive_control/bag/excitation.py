"""
Ground motion from a bag: the recorded ``/ground/acceleration`` of a past run as a record.

Design note: a past earthquake run is re-run with another controller by giving the plant the
ground acceleration it recorded. ``ground_motion_from_bag`` reads the ``AccelStamped`` messages
of the topic (decoded with rosbags' CDR reader, independent of rclpy), takes each header stamp
as the sample time (relative to the first) and ``accel.linear.x`` as the value, and returns a
``core.ground_motion.GroundMotion``, so ``ground_motion.load``/the plant's ``excitation``
parameter can accept a bag path where it accepts a file. ``is_bag_path`` tells a bag path from
other excitation names. Raises ``BagError`` (one line) for a bag without usable samples
(``record_from_bag``: ``ConfigError``, for the plant's parameter). Uniformly stamped samples
get the times k * dt (dt = the stamp step), bit-equal to the plant's sample grid, so a plant at
that rate replays the recorded values exactly.
"""

import os

import numpy as np

from mr_adaptive_control.bag.msgdefs import typestore
from mr_adaptive_control.bag.reader import BagError, open_bag
from mr_adaptive_control.core.ground_motion import GroundMotion
from mr_adaptive_control.core.validation import ConfigError

GROUND_TOPIC = '/ground/acceleration'
_ACCEL = 'geometry_msgs/msg/AccelStamped'


def is_bag_path(text):
    """Return whether ``text`` names a bag directory or an ``.mcap`` file."""
    text = os.fspath(text)
    return (os.path.isdir(text) and (os.path.isfile(os.path.join(text, 'metadata.yaml'))
                                     or any(f.endswith('.mcap') for f in os.listdir(text)))
            ) or (text.endswith('.mcap') and os.path.isfile(text))


def ground_motion_from_bag(path, topic=GROUND_TOPIC, warn=None):
    """Return the GroundMotion recorded on ``topic`` (AccelStamped, x axis) of bag ``path``."""
    bag = open_bag(path, warn=warn)
    info = bag.topics.get(topic)
    if info is None:
        raise BagError(f'{bag.path}: no topic {topic} in the bag')
    if info.type != _ACCEL:
        raise BagError(f'{bag.path}: {topic} is {info.type}, expected {_ACCEL}')
    store = typestore()
    stamps = []
    values = []
    for _, _, _, data in bag.messages({topic}):
        msg = store.deserialize_cdr(bytes(data), _ACCEL)
        stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        values.append(msg.accel.linear.x)
    if len(stamps) < 2:
        raise BagError(f'{bag.path}: {topic} holds {len(stamps)} samples, need at least 2')
    first = stamps[0]
    steps = {b - a for a, b in zip(stamps, stamps[1:])}
    if len(steps) == 1:
        # uniform: k * dt exactly as the plant's sample grid, so re-sampling is exact
        times = np.arange(len(stamps)) * (steps.pop() / 1e9)
    else:
        times = [(s - first) / 1e9 for s in stamps]
    try:
        return GroundMotion(times, values,
                            name=f'{os.path.basename(bag.path)}{topic}',
                            source=f'bag {bag.path}, topic {topic}')
    except ConfigError as exc:
        raise BagError(f'{bag.path}: {topic} is not a usable record: {exc}') from None


def record_from_bag(path):
    """Return :func:`ground_motion_from_bag` of ``path``, raising ConfigError (the plant's)."""
    try:
        return ground_motion_from_bag(path)
    except BagError as exc:
        raise ConfigError(f'excitation: {exc}') from None
