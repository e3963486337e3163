"""
Synthetic CDR messages and bags of the contract's types, for tests and examples.

Design note: the bytes come from ``rosbags``' CDR serializer (an encoder independent of rclpy,
whose PyPI ``serialize_message`` pads some types), zero-padded to a multiple of 4 bytes as Fast
DDS puts them on the wire, so a test can publish them raw and compare what a recorder wrote byte
for byte. ``cdr_message`` covers every type the contract uses;
``write_synthetic_bag`` writes a bag of all contract topics at a given rate with ``BagWriter``.
"""

import numpy as np

from mr_adaptive_control import topics as contract
from mr_adaptive_control.bag.msgdefs import typestore
from mr_adaptive_control.bag.writer import BagWriter


def _header(store, stamp_ns, frame_id=''):
    """Return a std_msgs/Header at ``stamp_ns``."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    time_cls = store.types['builtin_interfaces/msg/Time']
    return store.types['std_msgs/msg/Header'](stamp=time_cls(sec=sec, nanosec=nanosec),
                                              frame_id=frame_id)


def _vector(store, x, y, z):
    """Return a geometry_msgs/Vector3."""
    return store.types['geometry_msgs/msg/Vector3'](x=float(x), y=float(y), z=float(z))


def cdr_message(type_name, stamp_ns, k=0):
    """Return CDR bytes of a ``type_name`` message stamped ``stamp_ns`` with values from ``k``."""
    store = typestore()
    types = store.types
    header = _header(store, stamp_ns)
    value = 0.001 * k
    if type_name == 'sensor_msgs/msg/JointState':
        msg = types[type_name](header=header, name=['floor_1', 'floor_2'],
                               position=np.array([value, -value]),
                               velocity=np.array([2 * value, 0.5]), effort=np.array([]))
    elif type_name in ('geometry_msgs/msg/WrenchStamped', 'geometry_msgs/msg/AccelStamped'):
        inner, kind = (('wrench', 'geometry_msgs/msg/Wrench') if 'Wrench' in type_name
                       else ('accel', 'geometry_msgs/msg/Accel'))
        fields = ('force', 'torque') if inner == 'wrench' else ('linear', 'angular')
        body = types[kind](**{fields[0]: _vector(store, value, 0, 0),
                              fields[1]: _vector(store, 0, 0, 0)})
        msg = types[type_name](header=header, **{inner: body})
    elif type_name == 'diagnostic_msgs/msg/DiagnosticArray':
        status = types['diagnostic_msgs/msg/DiagnosticStatus'](
            level=0, name='plant', message='OK', hardware_id='',
            values=[types['diagnostic_msgs/msg/KeyValue'](key='k', value=str(k))])
        msg = types[type_name](header=header, status=[status])
    elif type_name == 'rosgraph_msgs/msg/Clock':
        msg = types[type_name](clock=header.stamp)
    else:
        raise ValueError(f'no sample for {type_name}')
    data = bytes(store.serialize_cdr(msg, type_name))
    return data + bytes(-len(data) % 4)


def write_synthetic_bag(path, duration=1.0, rate_hz=1000.0, names=None, start_ns=10**18,
                        **writer_options):
    """Write a bag of the contract topics (or ``names``) at ``rate_hz``; return the counts."""
    chosen = [t for t in contract.CONTRACT if names is None or t.name in names]
    period = int(1e9 / rate_hz)
    with BagWriter(path, **writer_options) as writer:
        for topic in chosen:
            writer.add_topic(topic.name, topic.type, [topic.qos])
        for k in range(int(duration * rate_hz)):
            stamp = start_ns + k * period
            for topic in chosen:
                writer.write(topic.name, cdr_message(topic.type, stamp, k), stamp)
        return writer.counts
