"""
The CDR codec of the contract's message types: serialised bytes to numbers and back.

Building a Python message, converting it to C and serialising it for each publish, and a typed
take for each subscriber (deserialise, convert to Python, construct the message objects), cost
more than a sample's arithmetic; at 1 kHz with a dozen topics they would take most of a
sample's budget. The nodes therefore publish CDR they pack themselves (``Publisher.publish``
of ``bytes``) and take raw CDR (``create_subscription(..., raw=True)``) that they unpack with
``struct``. The wire format is the standard one (XCDR1, the encapsulation the rmw writes), so
nothing changes for any other reader or writer: ``ros2 topic echo``, bags and typed nodes see
the same messages. The encoders are checked byte for byte against
``rclpy.serialization.deserialize_message`` in ``test/test_topics.py``; a payload the fast
decoders do not recognise (another encapsulation, big endian) goes through
``deserialize_message``. Float64 values travel bit-exact either way.

This module imports no ROS package, so the offline bag tools use it without a ROS install; only
that typed fallback needs rclpy and the message packages. Which names a message carries is the
contract's business (``topics``): the encoders here take them as arguments.
"""

import struct

_CDR_LE = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_STAMP_LEN = struct.Struct('<iII')
_STAMP_LE = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')
_CLOCK = struct.Struct('<4siI')
_FLOAT64 = struct.Struct('<d')
_DOUBLES = {}


def header_stamp_ns(data):
    """
    Return the ``int32 sec, uint32 nanosec`` stamp leading a CDR message, in ns, or None.

    A stamped message (std_msgs/Header or builtin_interfaces/Time first) starts, after the
    4-byte encapsulation header, with the stamp; byte 1 of the encapsulation gives the endianness.
    """
    if len(data) < 12:
        return None
    sec, nanosec = (_STAMP_LE if data[1] & 1 else _STAMP_BE).unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


def _cdr_string(text, offset):
    """Return the CDR of ``text`` written at data ``offset`` (alignment padding first)."""
    raw = text.encode('utf-8') + b'\x00'
    return b'\x00' * (-offset % 4) + _U32.pack(len(raw)) + raw


class _Blob:
    """Constant bytes of a CDR layout, tracking the data offset (after the encapsulation)."""

    def __init__(self, offset):
        self.offset = offset
        self.data = b''

    def add(self, data):
        self.data += data
        self.offset += len(data)

    def align(self, n):
        self.add(b'\x00' * (-self.offset % n))

    def take(self):
        data, self.data = self.data, b''
        return data

    def take_before_doubles(self, n):
        """Add the length of a float64[] of ``n``; return the bytes so far, skip the entries."""
        self.align(4)
        self.add(_U32.pack(n))
        if n:
            self.align(8)
        data = self.take()
        self.offset += 8 * n
        return data


class JointStateEncoder:
    """
    Pack JointState CDR with fixed ``names``, ``frame_id`` and vector lengths.

    ``encode(ns, position, velocity=())`` returns the serialised message stamped ``ns``
    (integer nanoseconds); ``position`` has ``n_position`` entries, ``velocity`` ``n_velocity``
    (``effort`` is empty).
    """

    def __init__(self, names, frame_id='', n_position=None, n_velocity=0):
        names = list(names)
        n_position = len(names) if n_position is None else int(n_position)
        blob = _Blob(8)
        blob.add(_cdr_string(frame_id, blob.offset))
        blob.align(4)
        blob.add(_U32.pack(len(names)))
        for name in names:
            blob.add(_cdr_string(name, blob.offset))
        head = blob.take_before_doubles(n_position)
        middle = blob.take_before_doubles(n_velocity)
        tail = blob.take_before_doubles(0)                  # effort: empty
        self._struct = struct.Struct(f'<4siI{len(head)}s{n_position}d{len(middle)}s'
                                     f'{n_velocity}d{len(tail)}s')
        self._head, self._middle, self._tail = head, middle, tail
        self.n_position = n_position
        self.n_velocity = n_velocity

    def encode(self, ns, position, velocity=()):
        """Return the CDR bytes of the message stamped ``ns`` with these vectors."""
        sec, nanosec = divmod(ns, 1_000_000_000)
        return self._struct.pack(_CDR_LE, sec, nanosec, self._head, *position, self._middle,
                                 *velocity, self._tail)

    def encode_message(self, ns, message):
        """Return the CDR bytes stamped ``ns`` of a (position, velocity) pair."""
        return self.encode(ns, *message)


class Vector3StampedEncoder:
    """
    Pack WrenchStamped (force.x) or AccelStamped (linear.x) CDR with a fixed frame_id.

    Both are a header followed by two Vector3 (six float64); ``encode(ns, x)`` sets the first.
    """

    def __init__(self, frame_id=''):
        blob = _Blob(8)
        blob.add(_cdr_string(frame_id, blob.offset))
        blob.align(8)
        self._struct = struct.Struct(f'<4siI{len(blob.data)}s6d')
        self._head = blob.data

    def encode(self, ns, x):
        """Return the CDR bytes stamped ``ns`` with ``x`` in the first vector's x."""
        sec, nanosec = divmod(ns, 1_000_000_000)
        return self._struct.pack(_CDR_LE, sec, nanosec, self._head, x, 0.0, 0.0, 0.0, 0.0, 0.0)


def encode_clock(ns):
    """Return the CDR bytes of a ``rosgraph_msgs/Clock`` at ``ns`` integer nanoseconds."""
    sec, nanosec = divmod(ns, 1_000_000_000)
    return _CLOCK.pack(_CDR_LE, sec, nanosec)


class SensorEncoder:
    """
    Pack one Measurement as the plant's five sensor messages and as their bundle.

    ``floors``: the floors' joint names; ``stroke_name``: the entry after them in the state
    message (stroke in position, stroke rate in velocity); ``voltage_name``: the applied-voltage
    entry; ``bundle``: the names of the bundle's position vector (the sample vector without t).
    ``topics.MeasurementEncoder`` gives them the contract's names. ``lab``: the lab sensor
    set's sample (NaN where nothing is measured): the state message has the stroke entry
    only, without velocity; the bundle keeps its layout, with the NaNs.
    """

    def __init__(self, floors, stroke_name, voltage_name, bundle, frame_id='ground',
                 lab=False):
        floors = list(floors)
        self.lab = bool(lab)
        if self.lab:
            self._state = JointStateEncoder([stroke_name], frame_id)
        else:
            self._state = JointStateEncoder(floors + [stroke_name], frame_id,
                                            n_velocity=len(floors) + 1)
        self._acc = JointStateEncoder(floors, frame_id)
        self._ground = Vector3StampedEncoder(frame_id)
        self._force = Vector3StampedEncoder('damper')
        self._voltage = JointStateEncoder([voltage_name])
        self._bundle = JointStateEncoder(bundle, frame_id)
        #: the encoders of :meth:`messages`' five messages, in their order
        self.encoders = (self._ground.encode, self._state.encode_message,
                         self._acc.encode_message, self._force.encode,
                         self._voltage.encode_message)
        self.bundle_encoder = self._bundle.encode_message

    def messages(self, meas):
        """
        Return the (ground, state, acceleration, force, applied voltage) messages, decoded.

        As the raw decoders give them: a float for the two Vector3 messages, a (position,
        velocity) pair of float tuples for a JointState.
        """
        if self.lab:
            state = ((float(meas.stroke),), ())
        else:
            position = meas.x.tolist()
            position.append(meas.stroke)
            velocity = meas.xd.tolist()
            velocity.append(meas.stroke_rate)
            state = (tuple(position), tuple(velocity))
        return (float(meas.ground_acc), state,
                (tuple(meas.abs_acc.tolist()), ()), float(meas.force),
                ((float(meas.voltage),), ()))

    def bundle_message(self, meas):
        """Return the bundle's message, decoded (the sample vector without t)."""
        return tuple(meas.vector[1:].tolist()), ()

    def encode_bundle(self, ns, meas):
        """Return the bundle's CDR payload (the sample vector without t)."""
        return self.bundle_encoder(ns, self.bundle_message(meas))

    def encode(self, ns, meas):
        """Return (ground, state, acceleration, force, applied voltage) CDR payloads."""
        return tuple(encode(ns, message)
                     for encode, message in zip(self.encoders, self.messages(meas)))


def _header_end(data):
    """
    Return (stamp ns, data offset after the header) of little-endian XCDR1 ``data``.

    Raises ValueError for anything else (the caller then uses the typed deserialiser).
    """
    if data[:2] != b'\x00\x01':
        raise ValueError('not little-endian XCDR1')
    sec, nanosec, length = _STAMP_LEN.unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec, 16 + length


def _doubles(count):
    """Return the cached little-endian Struct of ``count`` float64."""
    fmt = _DOUBLES.get(count)
    if fmt is None:
        fmt = _DOUBLES[count] = struct.Struct(f'<{count}d')
    return fmt


def _vector(data, offset):
    """Return (tuple of float64, next offset) of a sequence<double> at buffer ``offset``."""
    offset += -(offset - 4) % 4
    (count,) = _U32.unpack_from(data, offset)
    offset += 4
    if not count:
        return (), offset
    offset += -(offset - 4) % 8
    return _doubles(count).unpack_from(data, offset), offset + 8 * count


def _typed(data, cls):
    """Return ``data`` deserialised as ``cls`` by rclpy; ValueError if it cannot be."""
    # here, not at the top: the only use of rclpy in this module, for payloads other than
    # little-endian XCDR1, which no node of the package writes
    from rclpy.serialization import deserialize_message
    try:
        msg = deserialize_message(data, cls)
    except Exception as exc:  # noqa: B902 - rclpy raises several kinds
        raise ValueError(f'cannot deserialise {cls.__name__}: {exc}') from None
    stamp = msg.header.stamp
    return msg, stamp.sec * 1_000_000_000 + stamp.nanosec


class JointStateDecoder:
    """
    Unpack serialised JointState: ``decode(data)`` -> (stamp ns, position, velocity).

    ``position`` and ``velocity`` are tuples of float. The name block of the last message is
    remembered, so a stream with constant names skips it with one comparison. Payloads other
    than little-endian XCDR1 go through ``rclpy.serialization.deserialize_message``; a payload
    neither can read raises ValueError.
    """

    def __init__(self):
        self._names_at = -1
        self._names = b''

    def fast(self, data):
        """Decode little-endian XCDR1 only (raises ValueError or struct.error otherwise)."""
        ns, offset = _header_end(data)
        offset += -(offset - 4) % 4
        if offset == self._names_at and data.startswith(self._names, offset):
            offset += len(self._names)
        else:
            start = offset
            (count,) = _U32.unpack_from(data, offset)
            offset += 4
            for _ in range(count):
                offset += -(offset - 4) % 4
                offset += 4 + _U32.unpack_from(data, offset)[0]
            if offset > len(data):
                raise ValueError('truncated name sequence')
            self._names_at, self._names = start, data[start:offset]
        position, offset = _vector(data, offset)
        velocity, _ = _vector(data, offset)
        return ns, position, velocity

    def decode(self, data):
        """Return (stamp ns, position, velocity) of any serialised JointState."""
        try:
            return self.fast(data)
        except (ValueError, struct.error):
            # here, not at the top: the message package is needed only by this typed fallback
            from sensor_msgs.msg import JointState
            msg, ns = _typed(data, JointState)
            return ns, tuple(msg.position), tuple(msg.velocity)


def fast_vector3_stamped(data):
    """Decode little-endian XCDR1 WrenchStamped/AccelStamped: (stamp ns, first float64)."""
    ns, offset = _header_end(data)
    offset += -(offset - 4) % 8
    return ns, _FLOAT64.unpack_from(data, offset)[0]


def decode_vector3_stamped(data, cls):
    """
    Return (stamp ns, force.x or accel.linear.x) of serialised WrenchStamped/AccelStamped.

    ``cls`` is the message class the typed fallback deserialises into.
    """
    try:
        return fast_vector3_stamped(data)
    except (ValueError, struct.error):
        msg, ns = _typed(data, cls)
        x = msg.wrench.force.x if hasattr(msg, 'wrench') else msg.accel.linear.x
        return ns, float(x)
