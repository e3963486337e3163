"""
Bags of offline runs: the offline runner's histories as the messages the node graph publishes.

Design note: ``write_run_bag`` turns a ``core.runner.RunResult`` into the contract's messages
of samples k = 0..N-1, stamped t_k = k dt (integer ns) with log time = the stamp, as a lockstep
graph run recorded with ``use_sim_time`` gives them, written with ``BagWriter``:

- the plant's sensor topics (``/ground/acceleration``, ``/structure/state`` with the
  ``damper_stroke`` entry, ``/structure/acceleration``, ``/damper/force``, frame ids as the plant
  node uses them) and ``/damper/applied_voltage`` (stamped t_k: the voltage applied over
  [t_k-1, t_k], i.e. ``result.voltage[k-1]``; at k = 0 the plant's initial fail-safe voltage);
- ``/clock`` every ``clock_period`` (the plant node's parameter and its default; every
  sample if the plant node has none);
- what the strategy's controller nodes publish, from the run's telemetry:
  ``/damper/estimate`` (identifier fields), ``/reference_controller/state`` or
  ``/lqg_controller/state`` (the force law's telemetry, in the node's order),
  ``/damper/force_command`` and ``/damper/voltage`` (the command, clipped into [0, v_max] as the
  nodes publish it; a constant for the passive strategies).

``/diagnostics`` has no offline counterpart and is not written; the graph also publishes the
plant's final sample N, which an offline run does not compute.

Serialisation: ``rosbags``' CDR serializer (rclpy's ``serialize_message`` from the PyPI wheels
appends junk bytes for some types). rosbags ends a message at its last byte, Fast DDS pads the
serialized payload to a multiple of 4 bytes (the XCDR1 ``options`` field of the encapsulation
header stays 0 in both); the bytes are zero-padded to a multiple of 4 here, so each message is
byte for byte what the graph puts on the wire (``test_bag_offline.py`` compares them).

The bag is named ``<scenario>-<strategy>-<UTC YYYYmmddTHHMMSSZ>`` (scenario: the excitation's
name) unless ``name`` is given; its ``custom_data`` (and the MCAP ``mr_adaptive_control``
metadata record) holds the package version, scenario, strategy, ``source: offline runner`` and
``run_parameters`` (the parameter values as JSON, the keys of the nodes' ROS parameters).
"""

import json
import math
import os
import time

import numpy as np

from mr_adaptive_control import __version__, contract, params
from mr_adaptive_control.bag.msgdefs import typestore
from mr_adaptive_control.bag.writer import BagWriter
from mr_adaptive_control.contract import floor_names, STROKE_NAME, VOLTAGE_NAME
from mr_adaptive_control.core.identifier import ESTIMATE_FIELDS
from mr_adaptive_control.core.reference import THETA_S_NAMES


def scenario_name(values):
    """Return the scenario part of a bag name: the excitation's name (a path's stem)."""
    excitation = str(values.get('excitation', 'run')) or 'none'
    stem = os.path.basename(excitation.rstrip(os.sep))
    return os.path.splitext(stem)[0] or 'run'


def run_bag_name(values, strategy, when=None):
    """Return ``<scenario>-<strategy>-<UTC time>``."""
    stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime(when))
    return f'{scenario_name(values)}-{strategy}-{stamp}'


def _clock_period(values):
    """Return the plant node's ``clock_period`` (from ``values``, else its default; 0: none)."""
    return float(values.get('clock_period', params.PARAMETERS['clock_period'].default))


def _clip(value, v_max, fail_safe):
    """Return ``value`` in [0, v_max] (non-finite: ``fail_safe``), as the nodes publish it."""
    value = float(value)
    if not math.isfinite(value):
        return fail_safe
    return min(max(value, 0.0), v_max)


class _Cdr:
    """Build contract messages with rosbags and serialize them, padded as on the wire."""

    def __init__(self):
        self.store = typestore()
        self.types = self.store.types

    def _header(self, ns, frame_id):
        sec, nanosec = divmod(int(ns), 1_000_000_000)
        stamp = self.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)
        return self.types['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id)

    def _bytes(self, msg, type_name):
        data = bytes(self.store.serialize_cdr(msg, type_name))
        return data + bytes(-len(data) % 4)

    def joint_state(self, ns, names, position, velocity=(), frame_id=''):
        """Return a serialized JointState."""
        msg = self.types['sensor_msgs/msg/JointState'](
            header=self._header(ns, frame_id), name=list(names),
            position=np.asarray(position, dtype=np.float64),
            velocity=np.asarray(velocity, dtype=np.float64),
            effort=np.zeros(0, dtype=np.float64))
        return self._bytes(msg, 'sensor_msgs/msg/JointState')

    def _vector3(self, x):
        return self.types['geometry_msgs/msg/Vector3'](x=float(x), y=0.0, z=0.0)

    def wrench(self, ns, x, frame_id='damper'):
        """Return a serialized WrenchStamped with ``x`` in wrench.force.x."""
        body = self.types['geometry_msgs/msg/Wrench'](force=self._vector3(x),
                                                      torque=self._vector3(0.0))
        msg = self.types['geometry_msgs/msg/WrenchStamped'](header=self._header(ns, frame_id),
                                                            wrench=body)
        return self._bytes(msg, 'geometry_msgs/msg/WrenchStamped')

    def accel(self, ns, x, frame_id='ground'):
        """Return a serialized AccelStamped with ``x`` in accel.linear.x."""
        body = self.types['geometry_msgs/msg/Accel'](linear=self._vector3(x),
                                                     angular=self._vector3(0.0))
        msg = self.types['geometry_msgs/msg/AccelStamped'](header=self._header(ns, frame_id),
                                                           accel=body)
        return self._bytes(msg, 'geometry_msgs/msg/AccelStamped')

    def clock(self, ns):
        """Return a serialized rosgraph_msgs/Clock."""
        sec, nanosec = divmod(int(ns), 1_000_000_000)
        stamp = self.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)
        return self._bytes(self.types['rosgraph_msgs/msg/Clock'](clock=stamp),
                           'rosgraph_msgs/msg/Clock')


def _controller_topics(strategy, values, result):
    """Return [(topic, kind, names or None, per-sample values)] the controllers publish."""
    tel = result.telemetry
    steps = result.t.size
    v_max = float(values.get('v_max', 2.25))
    fail_safe = float(values.get('fail_safe_voltage', 0.0))
    out = []
    if strategy in ('none', 'passive-off', 'passive-on'):
        level = v_max if strategy == 'passive-on' else 0.0
        out.append(('/damper/voltage', 'voltage', None, np.full(steps, level)))
        return out
    if strategy == 'clipped-optimal':
        names = ['force_command', 'estimated_x1', 'estimated_xd1', 'voltage']
        out.append(('/lqg_controller/state', 'state', names,
                    np.column_stack([tel[n] for n in names])))
        out.append(('/damper/force_command', 'wrench', None, tel['force_command']))
        out.append(('/damper/voltage', 'voltage', None,
                    [_clip(v, v_max, fail_safe) for v in tel['voltage']]))
        return out
    if strategy == 'lqg':
        law_topic, names = '/lqg_controller/state', ['force_command', 'estimated_x1',
                                                     'estimated_xd1']
    else:
        law_topic, names = '/reference_controller/state', ['xi_1', 'force_command'] + list(
            THETA_S_NAMES)
    out.append(('/damper/estimate', 'state', list(ESTIMATE_FIELDS),
                np.column_stack([tel[n] for n in ESTIMATE_FIELDS])))
    out.append((law_topic, 'state', names, np.column_stack([tel[n] for n in names])))
    out.append(('/damper/force_command', 'wrench', None, tel['force_command']))
    out.append(('/damper/voltage', 'voltage', None,
                [_clip(v, v_max, fail_safe) for v in tel['voltage_command']]))
    return out


def write_run_bag(result, values, strategy, out_dir, name=None, scenario=None,
                  custom_data=None, topics=None):
    """
    Write the offline run ``result`` of ``strategy`` with parameter ``values``; return the path.

    The bag directory is ``out_dir/<name>`` (default :func:`run_bag_name`); see the module note
    for what it holds. ``scenario`` overrides the scenario stored in the custom data,
    ``custom_data`` adds entries (strings or JSON-able values); ``topics`` restricts the bag
    to these topic names (default: every topic the run has).
    """
    dt_ns = int(round(float(result.t[1] - result.t[0]) * 1e9)) if result.t.size > 1 else \
        int(round(1e9 / float(values.get('rate_hz', 1000.0))))
    path = os.path.join(os.fspath(out_dir), name or run_bag_name(values, strategy))
    data = {'mr_adaptive_control.version': __version__,
            'scenario': scenario or scenario_name(values), 'strategy': strategy,
            'source': 'offline runner (mr_adaptive_control.core.runner)',
            'run_parameters': json.dumps(values, default=list)}
    data.update({str(k): v if isinstance(v, str) else json.dumps(v)
                 for k, v in (custom_data or {}).items()})
    cdr = _Cdr()
    n = result.x.shape[1]
    floors = floor_names(n)
    state_names = floors + [STROKE_NAME]
    period = _clock_period(values)
    clock_every = max(1, round(float(period) * 1e9 / dt_ns)) if period else 1
    fail_safe = float(values.get('fail_safe_voltage', 0.0))
    sensors = ('/clock', '/ground/acceleration', '/structure/state', '/structure/acceleration',
               '/damper/force', '/damper/applied_voltage')
    wanted = set(sensors) if topics is None else set(topics)
    controllers = [c for c in _controller_topics(strategy, values, result)
                   if topics is None or c[0] in wanted]
    has = {topic: topic in wanted for topic in sensors}
    os.makedirs(os.fspath(out_dir), exist_ok=True)
    with BagWriter(path, custom_data=data) as writer:
        for topic in [t for t in sensors if has[t]] + [c[0] for c in controllers]:
            entry = contract.BY_NAME[topic]
            writer.add_topic(topic, entry.type, [entry.qos])
        write = writer.write
        for k in range(result.t.size):
            ns = k * dt_ns
            if has['/clock'] and k % clock_every == 0:
                write('/clock', cdr.clock(ns), ns)
            if has['/ground/acceleration']:
                write('/ground/acceleration', cdr.accel(ns, result.ground_acc[k]), ns)
            if has['/structure/state']:
                write('/structure/state', cdr.joint_state(
                    ns, state_names, np.append(result.x[k], result.stroke[k]),
                    np.append(result.xd[k], result.stroke_rate[k]), 'ground'), ns)
            if has['/structure/acceleration']:
                write('/structure/acceleration', cdr.joint_state(
                    ns, floors, result.abs_acc[k], frame_id='ground'), ns)
            if has['/damper/force']:
                write('/damper/force', cdr.wrench(ns, result.force[k]), ns)
            if has['/damper/applied_voltage']:
                applied = result.voltage[k - 1] if k else fail_safe
                write('/damper/applied_voltage',
                      cdr.joint_state(ns, [VOLTAGE_NAME], [applied]), ns)
            for topic, kind, names, series in controllers:
                if kind == 'state':
                    payload = cdr.joint_state(ns, names, series[k])
                elif kind == 'wrench':
                    payload = cdr.wrench(ns, series[k])
                else:
                    payload = cdr.joint_state(ns, [VOLTAGE_NAME], [series[k]])
                write(topic, payload, ns)
    return writer.path
