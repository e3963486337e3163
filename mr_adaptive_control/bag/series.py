"""
Time series from a bag: the contract's topics decoded into numpy arrays.

Design note: messages are decoded with ``rosbags``' CDR reader (independent of rclpy and of
the nodes' own encoders), so the offline tools (``mrac identify``, ``mrac report``, the shipped
bags' test) read exactly what any third-party tool reads. ``read_series`` returns a
``Series`` per topic: the header stamps (integer ns), and for ``sensor_msgs/JointState`` the
names (of the first message), position and velocity matrices (rows = messages; a message whose
vector length differs from the first one gives a NaN row), for ``WrenchStamped`` /
``AccelStamped`` the first vector's x (force.x / linear.x) in ``value``. A payload rosbags
cannot decode raises ``BagError`` naming the topic, so a corrupt message is one line.
"""

import numpy as np

from mr_adaptive_control.bag.msgdefs import typestore
from mr_adaptive_control.bag.reader import BagError

JOINT_STATE = 'sensor_msgs/msg/JointState'
#: Largest difference, as a fraction of a signal's peak (:func:`peak_scaled_difference`), still
#: the same result: a change of rounding reaches 2e-13 of a peak (the III.C bag's estimates,
#: recorded with OpenBLAS's products, re-identified with the kernels' loops or on another CPU's
#: BLAS), a change of the numerics moves far more.
SAME_RESULT = 1e-9
_VECTOR3_STAMPED = {'geometry_msgs/msg/WrenchStamped': lambda m: m.wrench.force.x,
                    'geometry_msgs/msg/AccelStamped': lambda m: m.accel.linear.x}


class Series:
    """Decoded messages of one topic (see the module note)."""

    def __init__(self, topic, type_name, ns, names=(), position=None, velocity=None,
                 value=None):
        """Store the arrays."""
        self.topic = topic
        self.type = type_name
        self.ns = np.asarray(ns, dtype=np.int64)
        self.names = list(names)
        self.position = position
        self.velocity = velocity
        self.value = value

    @property
    def t(self):
        """Return the stamps in seconds (float)."""
        return self.ns / 1e9

    def __len__(self):
        """Return the number of messages."""
        return int(self.ns.size)

    def column(self, name):
        """Return the position column ``name`` of a JointState series (KeyError if absent)."""
        return self.position[:, self.names.index(name)]


def _matrix(rows, width):
    """Return ``rows`` (sequences) as a float matrix of ``width`` columns, NaN where short."""
    out = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        if len(row) == width:
            out[i] = row
    return out


def read_series(bag, topics):
    """
    Return ``{topic: Series}`` for the ``topics`` present in the opened ``bag``.

    Topics absent from the bag or without messages are left out (the caller says so).
    """
    store = typestore()
    wanted = {t for t in topics if t in bag.topics and bag.topics[t].count}
    raw = {t: [] for t in wanted}
    for topic, _, _, data in bag.messages(wanted):
        type_name = bag.topics[topic].type
        try:
            raw[topic].append(store.deserialize_cdr(bytes(data), type_name))
        except Exception as exc:  # noqa: B902 - rosbags raises several kinds
            raise BagError(f'{bag.path}: a {topic} message cannot be decoded as {type_name}'
                           f' ({type(exc).__name__})') from None
    out = {}
    for topic, messages in raw.items():
        if not messages:
            continue
        type_name = bag.topics[topic].type
        ns = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in messages]
        if type_name == JOINT_STATE:
            first = messages[0]
            out[topic] = Series(topic, type_name, ns, names=first.name,
                                position=_matrix([m.position for m in messages],
                                                 len(first.position)),
                                velocity=_matrix([m.velocity for m in messages],
                                                 len(first.velocity)))
        elif type_name in _VECTOR3_STAMPED:
            get = _VECTOR3_STAMPED[type_name]
            out[topic] = Series(topic, type_name, ns,
                                value=np.array([get(m) for m in messages], dtype=float))
    return out


def aligned(*series):
    """
    Return ``(ns, [row indices per series])`` of the stamps common to every series.

    Stamps are matched exactly (first occurrence of a repeated stamp), in increasing order.
    """
    common = None
    firsts = []
    for s in series:
        stamps, first = np.unique(s.ns, return_index=True)
        firsts.append((stamps, first))
        common = stamps if common is None else np.intersect1d(common, stamps)
    indices = [first[np.searchsorted(stamps, common)] for stamps, first in firsts]
    return common, indices


def peak_scaled_difference(reference, other):
    """
    Return, per column, max |other - reference| / peak |reference| over the rows.

    A value computed on another machine, or by code that sums in another order, differs in
    its last bits (the libm paths a CPU is given round differently, and a recursive estimator
    carries the rounding on), so a difference is judged on each signal's peak over the run,
    a scale that is near zero only for a signal that is: an element-by-element ratio blows up
    wherever the signal crosses zero. Rows where either side is non-finite are left out; a
    column whose peak is 0 is judged in absolute terms. Both arguments are (rows, columns) or
    1-D arrays.
    """
    reference = np.asarray(reference, dtype=float)
    other = np.asarray(other, dtype=float)
    if reference.ndim == 1:
        reference, other = reference[:, None], other[:, None]
    both = np.isfinite(reference) & np.isfinite(other)
    diff = np.where(both, np.abs(other - reference), 0.0).max(axis=0, initial=0.0)
    peak = np.where(both, np.abs(reference), 0.0).max(axis=0, initial=0.0)
    return np.where(peak > 0, diff / np.where(peak > 0, peak, 1.0), diff)
