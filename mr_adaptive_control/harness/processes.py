"""
Nodes as separate processes, started as ``ros2 run`` does, and the test side of such runs.

:class:`Processes` starts ``<prefix>/lib/mr_adaptive_control/<exe>`` (prefix from the ament
index unless given) and ends every process by PID; :class:`Probe` is a node in its own
context that records and publishes contract topics.
"""

import math
import os
import signal
import struct
import subprocess
import tempfile
import threading
import time

from ament_index_python.packages import get_package_prefix
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile

from mr_adaptive_control import topics as T
from mr_adaptive_control.harness.graph import PACKAGE
from mr_adaptive_control.nodes.runner import make_executor


def package_prefix():
    """Return the install prefix of the package from the ament index (as ``ros2 run`` does)."""
    return get_package_prefix(PACKAGE)


def _yaml_value(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ('.nan' if value != value else (
            '.inf' if value > 0 else '-.inf'))
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_yaml_value(v) for v in value) + ']'
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return str(value)


class Processes:
    """
    Start package executables as separate processes and end them by PID.

    ``prefix``: install prefix (default: from the ament index); ``env``: environment (default:
    this process's). Use as a context manager: every process still running at the end is sent
    SIGINT, then SIGKILL after ``grace`` seconds.

    Each process's stdout and stderr go to ``<log_dir>/<name>.log`` (:meth:`log` reads it);
    without ``log_dir``, to a temporary directory removed by :meth:`close`. Never to a pipe:
    nobody reads one while a run lasts, and a node that has logged a pipe's 64 kB would
    block in its next log call (a real-time run froze that way).
    """

    def __init__(self, prefix=None, env=None, log_dir=None, grace=5.0):
        self.prefix = prefix or package_prefix()
        self.env = dict(os.environ if env is None else env)
        self._tmp = None if log_dir else tempfile.TemporaryDirectory(prefix='mrac-logs-')
        self.log_dir = str(log_dir) if log_dir else self._tmp.name
        self.grace = grace
        self.procs = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def executable(self, exe):
        """Return ``<prefix>/lib/mr_adaptive_control/<exe>``."""
        return os.path.join(self.prefix, 'lib', PACKAGE, exe)

    def start(self, exe, params=None, params_file=None, ros_args=(), name=None):
        """Start ``exe`` with ``-p`` overrides / a params file; return the Popen."""
        cmd = [self.executable(exe), '--ros-args']
        if params_file:
            cmd += ['--params-file', str(params_file)]
        for key, value in (params or {}).items():
            cmd += ['-p', f'{key}:={_yaml_value(value)}']
        cmd += list(ros_args)
        name = name or exe
        os.makedirs(self.log_dir, exist_ok=True)
        with open(self.log_path(name), 'ab') as out:    # a restart appends
            proc = subprocess.Popen(cmd, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                                    start_new_session=True)
        self.procs[name] = proc
        return proc

    def log_path(self, name):
        """Return the file that holds process ``name``'s output."""
        return os.path.join(self.log_dir, f'{name}.log')

    def log(self, name):
        """Return what process ``name`` has written so far (stdout and stderr)."""
        with open(self.log_path(name), encoding='utf-8', errors='replace') as f:
            return f.read()

    def stop(self, name, sig=signal.SIGINT, timeout=None):
        """Send ``sig`` to process ``name`` (by PID), wait; return its exit code."""
        return end_process(self.procs[name], sig, self.grace if timeout is None else timeout)

    def close(self):
        """End every process started here (SIGINT, then SIGKILL), by PID."""
        for name in list(self.procs):
            try:
                self.stop(name)
            except Exception:  # noqa: B902
                pass
            self.procs.pop(name)
        if self._tmp is not None:
            self._tmp.cleanup()


#: Header stamp of a little-endian CDR message (after the 4-byte encapsulation header).
_STAMP = struct.Struct('<iI')


class Probe:
    """
    A test-side node in its own context: records and publishes contract topics.

    For multi-process tests: ``topics`` (contract names) are subscribed with the contract's
    QoS (``reliability``: the graph's ``sample_reliability``, for its data topics) and every
    message is kept with its arrival time (``time.monotonic_ns``);
    ``publish`` (contract names) get publishers, e.g. to feed a controller process or to
    inject a bad sample. Nothing spins by itself: call :meth:`spin` / :meth:`spin_until`.
    ``domain_id`` defaults to ROS_DOMAIN_ID; ``namespace`` applies to every topic.

    For high rates: ``depth`` (e.g. 20000) deepens the subscriptions' queues beyond the
    contract's, so a probe that falls behind for a while loses nothing; ``raw=True`` keeps
    the serialized bytes (no deserialisation in the callback) of every topic but
    /diagnostics: :meth:`stamps` reads their header stamps, :meth:`messages` gives bytes.
    """

    def __init__(self, topics=(), publish=(), domain_id=None, namespace=None, name='probe',
                 depth=None, raw=False, reliability='reliable'):
        self.reliability = reliability
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.executor = None
        self.node = None
        try:
            kwargs = {'namespace': namespace} if namespace else {}
            self.node = Node(name, context=self.context, use_global_arguments=False,
                             start_parameter_services=False, **kwargs)
            self.records = {}
            self.subscriptions = {}
            self.raw = set()
            for topic_name in topics:
                topic = T.BY_NAME[topic_name]
                if raw and topic.name != T.DIAGNOSTICS.name:
                    self.raw.add(topic.name)
                self._subscribe(topic, depth, topic.name in self.raw)
            self.publishers = {}
            for topic_name in publish:
                topic = T.BY_NAME[topic_name]
                self.publishers[topic_name] = self.node.create_publisher(
                    T.message_class(topic), T.node_name_of(topic),
                    T.sample_qos(topic, reliability))
            self.executor = make_executor(self.context)
            self.executor.add_node(self.node)
        except BaseException:
            self.close()
            raise

    def _subscribe(self, topic, depth, raw):
        rows = self.records.setdefault(topic.name, [])
        now = time.monotonic_ns
        qos = T.sample_qos(topic, self.reliability)
        if depth:
            qos = QoSProfile(history=qos.history, depth=max(int(depth), qos.depth),
                             reliability=qos.reliability, durability=qos.durability)

        def callback(msg, rows=rows):
            rows.append((now(), msg))

        self.subscriptions[topic.name] = self.node.create_subscription(
            T.message_class(topic), T.node_name_of(topic), callback, qos, raw=raw)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def spin(self, seconds):
        """Spin for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def spin_until(self, predicate, timeout, poll=0.01):
        """
        Spin until ``predicate()`` is true or ``timeout`` wall seconds passed; return it.

        The predicate is evaluated every ``poll`` seconds (not after every message).
        """
        end = time.monotonic() + timeout
        while not predicate():
            now = time.monotonic()
            if now > end:
                return bool(predicate())
            self.spin(min(poll, end - now))
        return True

    def publish(self, topic_name, msg):
        """Publish ``msg`` on the contract topic ``topic_name``."""
        self.publishers[topic_name].publish(msg)

    def publisher_count(self, topic_name):
        """Return how many publishers the subscription of ``topic_name`` is matched with."""
        return self.subscriptions[topic_name].get_publisher_count()

    def subscription_count(self, topic_name):
        """Return how many subscriptions the publisher of ``topic_name`` is matched with."""
        return self.publishers[topic_name].get_subscription_count()

    def messages(self, topic_name, since_ns=0):
        """Return [(arrival monotonic ns, message)] of ``topic_name`` arrived at/after since."""
        rows = self.records[topic_name]
        return [row for row in rows if row[0] >= since_ns] if since_ns else list(rows)

    def count(self, topic_name):
        """Return how many messages of ``topic_name`` arrived."""
        return len(self.records[topic_name])

    def stamps(self, topic_name, since_ns=0):
        """Return (arrival ns, header stamp ns) arrays of ``topic_name``."""
        rows = self.messages(topic_name, since_ns)
        arrival = np.array([r[0] for r in rows], dtype=np.int64)
        if topic_name in self.raw:
            # CDR: 4 bytes of encapsulation, then the header's stamp (int32 s, uint32 ns)
            stamp = np.array([_STAMP.unpack_from(r[1], 4) for r in rows],
                             dtype=np.int64).reshape(-1, 2)
            stamp = stamp[:, 0] * 1_000_000_000 + stamp[:, 1]
        else:
            stamp = np.array([T.stamp_to_ns(r[1].header.stamp) for r in rows],
                             dtype=np.int64)
        return arrival, stamp

    def diagnostics(self, since_ns=0):
        """Return [(arrival ns, node name, level, message, {key: value})] of /diagnostics."""
        out = []
        for arrival, msg in self.messages(T.DIAGNOSTICS.name, since_ns):
            for status in msg.status:
                level = status.level
                level = int.from_bytes(level, 'little') if isinstance(level, bytes) else int(
                    level)
                out.append((arrival, status.name, level, status.message,
                            {kv.key: kv.value for kv in status.values}))
        return out

    def clear(self):
        """Forget every message received so far."""
        for rows in self.records.values():
            rows.clear()

    def close(self):
        """Destroy the executor, the node and the context (idempotent, best effort)."""
        steps = (('executor', lambda e: e.shutdown(timeout_sec=2.0)),
                 ('node', lambda n: n.destroy_node()),
                 ('context', lambda c: c.try_shutdown()))
        for attribute, finish in steps:
            value = getattr(self, attribute)
            if value is not None:
                try:
                    finish(value)
                except Exception:  # noqa: B902 - teardown must reach the next step
                    pass
                setattr(self, attribute, None)


def end_process(proc, sig=signal.SIGINT, timeout=5.0):
    """Send ``sig`` to ``proc`` by PID, wait, SIGKILL after ``timeout``; return its exit code."""
    if proc.poll() is None:
        try:
            os.kill(proc.pid, sig)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            try:
                os.kill(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout)
    return proc.returncode


def live_threads():
    """Names of the live non-daemon threads other than the main one (for leak checks)."""
    return [t.name for t in threading.enumerate()
            if t is not threading.main_thread() and t.is_alive() and not t.daemon]
