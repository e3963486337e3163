"""
The in-process graph: chosen nodes in one context and executor, their topics collected.

:class:`Graph` (see the package docstring) and what it collects (:class:`TopicData`).
The nodes are managed (``nodes/managed.py``) and configure and activate themselves when
created (``lifecycle.autostart``, default true), as under ``ros2 run``; their lifecycle
services are there for a test to drive. Lockstep start-up is race-free: the plant is created
with ``autostart: false`` (its own start of a run, not the lifecycle) and
:meth:`Graph.start` starts it only once every publisher in the graph is matched with every
subscription of the same topic in the graph (DDS discovery is asynchronous even in one
process). The plant then drives the run: each voltage stamped t_k steps it, so
:meth:`Graph.run` just spins until the plant reports ``finished``.
"""

from dataclasses import dataclass
import time

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

from mr_adaptive_control import topics as T
from mr_adaptive_control.core.runner import RunResult
from mr_adaptive_control.nodes import intra
from mr_adaptive_control.nodes.graph import NODE_CLASSES
from mr_adaptive_control.nodes.runner import make_executor


PACKAGE = 'mr_adaptive_control'


#: Node names the harness (and the ``graph`` executable) can build.
NODES = tuple(NODE_CLASSES)


@dataclass
class TopicData:
    """
    Collected samples of one topic, in arrival order.

    ``k``: sample index of each message's stamp (-1 if off the grid); ``t``: k dt;
    ``position``/``velocity``: JointState vectors (rows), or the scalar of an Accel/Wrench in
    ``position[:, 0]``; ``names``: JointState names of the first message.
    """

    k: np.ndarray
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    names: list

    def by_name(self, name):
        """Return the column of ``name`` (JointState topics)."""
        return self.position[:, self.names.index(name)]


class _Collector(Node):
    """Subscribes to chosen topics and stores every message's stamp and values."""

    def __init__(self, topic_names, clock, **kwargs):
        super().__init__('harness_collector', **kwargs)
        self.sample_clock = clock
        self.rows = {name: [] for name in topic_names}
        self.names = {}
        self.diagnostics = []
        for name in topic_names:
            topic = T.BY_NAME[name]
            cls = T.message_class(topic)
            # raw through nodes/intra.py: in a composed graph it gets every message directly
            intra.subscribe(self, cls, T.node_name_of(topic),
                            lambda data, name=name, cls=cls: self._store(
                                name, deserialize_message(data, cls)), topic.qos)

    def destroy_node(self):
        """Leave the intra-process registry, then destroy the node."""
        intra.release(self)
        return super().destroy_node()

    def _store(self, name, msg):
        if name == T.DIAGNOSTICS.name:
            for status in msg.status:
                self.diagnostics.append((time.monotonic(), status.name, int.from_bytes(
                    status.level, 'little') if isinstance(status.level, bytes)
                    else int(status.level), status.message))
            return
        if name == T.CLOCK.name:
            ns = T.stamp_to_ns(msg.clock)
            self.rows[name].append((ns, (ns * 1e-9,), ()))
            return
        ns = T.stamp_to_ns(msg.header.stamp)
        if hasattr(msg, 'position'):
            if name not in self.names:
                self.names[name] = list(msg.name)
            self.rows[name].append((ns, tuple(msg.position), tuple(msg.velocity)))
        elif hasattr(msg, 'wrench'):
            self.rows[name].append((ns, (msg.wrench.force.x,), ()))
        else:
            self.rows[name].append((ns, (msg.accel.linear.x,), ()))

    def data(self, name):
        rows = self.rows[name]
        clock = self.sample_clock
        ks = []
        for ns, _, _ in rows:
            k = clock.index(ns)
            ks.append(-1 if k is None else k)
        k = np.array(ks, dtype=np.int64)
        width = max((len(r[1]) for r in rows), default=0)
        vwidth = max((len(r[2]) for r in rows), default=0)
        pos = np.full((len(rows), width), np.nan)
        vel = np.full((len(rows), vwidth), np.nan)
        for i, (_, p, v) in enumerate(rows):
            pos[i, :len(p)] = p
            vel[i, :len(v)] = v
        return TopicData(k=k, t=k * clock.dt, position=pos, velocity=vel,
                         names=self.names.get(name, []))


def _parameters(values):
    return [Parameter(name, value=list(v) if isinstance(v, tuple) else v)
            for name, v in values.items()]


class Graph:
    """
    A node graph spun in this process; see the module docstring.

    ``nodes``: names from :data:`NODES` (or ``(name, node_name)`` pairs to run a node under
    another name); ``params``: overrides given to every node (nodes ignore keys they do not
    declare); ``node_params``: {name: overrides} for one node; ``lockstep``: lockstep simulated
    time (sets ``lockstep`` and, for the controllers, ``use_sim_time``); ``collect``: topic
    names to record (default: every data topic of the contract and /diagnostics);
    ``domain_id``: ROS domain (default: ROS_DOMAIN_ID); ``namespace``: for every node.
    """

    def __init__(self, nodes, params=None, node_params=None, lockstep=True, collect=None,
                 domain_id=None, namespace=None):
        self.lockstep = bool(lockstep)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.nodes = {}
        self.executor = None
        shared = dict(params or {})
        shared['lockstep'] = self.lockstep
        try:
            for entry in nodes:
                kind, name = entry if isinstance(entry, tuple) else (entry, entry)
                if kind not in NODE_CLASSES:
                    raise ValueError(f'unknown node {kind!r}: expected one of '
                                     f'{", ".join(sorted(NODE_CLASSES))}')
                values = dict(shared)
                if kind == 'plant':
                    values['autostart'] = False
                elif self.lockstep:
                    values['use_sim_time'] = True
                values.update((node_params or {}).get(name, {}))
                kwargs = {'context': self.context, 'parameter_overrides': _parameters(values),
                          'use_global_arguments': False, 'start_parameter_services': False}
                if namespace:
                    kwargs['namespace'] = namespace
                self.nodes[name] = NODE_CLASSES[kind](name, **kwargs)
            rate = float(shared.get('rate_hz', 1000.0))
            self.sample_clock = T.SampleClock.from_rate(rate)
            if collect is None:
                collect = [t.name for t in T.CONTRACT if t.name != T.CLOCK.name]
            ns_kwargs = {'namespace': namespace} if namespace else {}
            self.collector = _Collector(list(collect), self.sample_clock, context=self.context,
                                        use_global_arguments=False,
                                        start_parameter_services=False, **ns_kwargs)
            self.executor = make_executor(self.context)
            for node in list(self.nodes.values()) + [self.collector]:
                self.executor.add_node(node)
        except BaseException:
            self.close()
            raise
        self.started = False

    def add_node(self, name, node):
        """
        Add ``node`` (created with ``context=graph.context``, e.g. a RecorderNode) to the graph.

        It is spun by the graph's executor, its subscriptions count in :meth:`matched` (so
        :meth:`start` waits for it) and :meth:`close` destroys it.
        """
        if name in self.nodes:
            raise ValueError(f'the graph already has a node {name!r}')
        self.nodes[name] = node
        self.executor.add_node(node)
        return node

    # context manager -----------------------------------------------------------------------
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def plant(self):
        """Return the PlantNode of the graph (None if the graph has none)."""
        return next((n for n in self.nodes.values() if type(n).__name__ == 'PlantNode'), None)

    def spin(self, seconds):
        """Spin the executor for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def matched(self):
        """Whether every publisher is matched with every same-topic subscription of the graph."""
        all_nodes = list(self.nodes.values()) + [self.collector]
        subs = {}
        for node in all_nodes:
            for sub in node.subscriptions:
                subs[sub.topic_name] = subs.get(sub.topic_name, 0) + 1
        for node in all_nodes:
            for pub in node.publishers:
                want = subs.get(pub.topic_name, 0)
                if pub.topic_name in ('/rosout', '/parameter_events'):
                    continue
                if pub.get_subscription_count() < want:
                    return False
        return True

    def start(self, timeout=20.0):
        """Wait until the graph is matched (bounded), then start the plant."""
        end = time.monotonic() + timeout
        while not self.matched():
            if time.monotonic() > end:
                raise TimeoutError(f'graph not matched within {timeout} s')
            self.spin(0.02)
        self.spin(0.05)
        if self.plant is not None:
            self.plant.start()
        self.started = True

    def run(self, duration=None, timeout=600.0):
        """
        Run the graph; return the wall seconds spent after start.

        Lockstep: until the plant has finished its ``duration`` parameter (``timeout`` wall
        seconds at most, then TimeoutError). Real time: for ``duration`` wall seconds, or until
        the plant finishes if ``duration`` is None.
        """
        if not self.started:
            self.start()
        plant = self.plant
        begin = time.monotonic()
        if self.lockstep or duration is None:
            if plant is None or not plant.steps:
                raise ValueError('run() without a duration needs a plant with a duration')
            end = begin + timeout
            while not plant.finished:
                if time.monotonic() > end:
                    raise TimeoutError(f'plant at sample {plant.plant.k} of {plant.steps} '
                                       f'after {timeout} s')
                self.executor.spin_once(timeout_sec=0.05)
            elapsed = time.monotonic() - begin
            self.spin(0.1)   # let the last messages reach the collector
            return elapsed
        self.spin(duration)
        return time.monotonic() - begin

    # results -------------------------------------------------------------------------------
    def topic(self, name):
        """Return the :class:`TopicData` collected on topic ``name``."""
        return self.collector.data(name)

    @property
    def diagnostics(self):
        """List of (wall time, node name, level, message) received on /diagnostics."""
        return list(self.collector.diagnostics)

    def result(self, telemetry_topics=(T.FORCE_COMMAND.name,)):
        """
        Return the run as a core RunResult, aligned sample for sample with core.runner.run.

        Rows are samples 0..N-1 (N = the plant's steps); ``voltage[k]`` is the voltage the
        plant applied over [t_k, t_k+1] (``/damper/applied_voltage`` stamped t_k+1);
        telemetry holds ``force_command`` and the named entries of the state topics collected.
        With the lab sensor set the histories are the lab's readings, as the topics carry
        them: x, xd and stroke_rate NaN (not measured).
        """
        plant = self.plant
        steps = plant.steps
        n = plant.plant.structure.n

        def rows(name):
            data = self.topic(name)
            out = np.full((steps + 1, data.position.shape[1] if data.position.size else 1),
                          np.nan)
            vel = np.full((steps + 1, max(data.velocity.shape[1], 1)), np.nan)
            ok = (data.k >= 0) & (data.k <= steps)
            out[data.k[ok]] = data.position[ok]
            if data.velocity.size:
                vel[data.k[ok], :data.velocity.shape[1]] = data.velocity[ok]
            return out, vel, data.names

        state, state_vel, _ = rows(T.STRUCTURE_STATE.name)
        acc, _, _ = rows(T.STRUCTURE_ACCELERATION.name)
        ground, _, _ = rows(T.GROUND_ACCELERATION.name)
        force, _, _ = rows(T.DAMPER_FORCE.name)
        applied, _, _ = rows(T.APPLIED_VOLTAGE.name)
        telemetry = {}
        for name in telemetry_topics:
            if name not in self.collector.rows or not self.collector.rows[name]:
                continue
            values, _, names = rows(name)
            if name == T.FORCE_COMMAND.name:
                telemetry['force_command'] = values[:steps, 0]
            else:
                for i, key in enumerate(names):
                    telemetry[key] = values[:steps, i]
        t = np.arange(steps) * plant.sample_clock.dt
        if plant.params['sensors'] == 'lab':
            # the stroke alone on /structure/state: the floors' columns are not measured
            state = np.hstack((np.full((steps + 1, n), np.nan), state[:, -1:]))
            state_vel = np.full((steps + 1, n + 1), np.nan)
        return RunResult(t=t, x=state[:steps, :n], xd=state_vel[:steps, :n],
                         abs_acc=acc[:steps, :n], ground_acc=ground[:steps, 0],
                         force=force[:steps, 0], voltage=applied[1:steps + 1, 0],
                         stroke=state[:steps, n], stroke_rate=state_vel[:steps, n],
                         telemetry=telemetry, control_start=plant.plant.control_start)

    def close(self):
        """Destroy every node, the executor and the context (idempotent)."""
        if self.executor is not None:
            try:
                self.executor.shutdown(timeout_sec=2.0)
            except Exception:  # noqa: B902
                pass
            self.executor = None
        for node in list(getattr(self, 'nodes', {}).values()) + [
                getattr(self, 'collector', None)]:
            if node is not None:
                try:
                    node.destroy_node()
                except Exception:  # noqa: B902
                    pass
        self.nodes = {}
        self.collector = None
        if self.context is not None:
            try:
                if self.context.ok():
                    rclpy.shutdown(context=self.context)
            except Exception:  # noqa: B902
                pass
            self.context = None
