"""Intra-process delivery (nodes/intra.py): once, in order, keep-last, DDS only for others."""

import os
import time

import numpy as np
import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from mr_adaptive_control import cdr
from mr_adaptive_control import topics as T
from mr_adaptive_control.harness import Graph
from mr_adaptive_control.nodes import intra
from mr_adaptive_control.nodes.constant_voltage import ConstantVoltageNode
from mr_adaptive_control.nodes.plant import PlantNode
from mr_adaptive_control.nodes.runner import make_executor
from mr_adaptive_control.strategies import GRAPH_NODES

pytestmark = pytest.mark.ros

TOPIC = 'intra_test'
ENCODE = cdr.JointStateEncoder(['v']).encode


class _Context:
    """A context with nodes on one executor, torn down by :meth:`close`."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.executor = make_executor(self.context)
        self.nodes = []

    def node(self, name, intra_process=True):
        overrides = [Parameter('intra_process', value=intra_process)]
        node = Node(name, context=self.context, parameter_overrides=overrides,
                    start_parameter_services=False, use_global_arguments=False,
                    automatically_declare_parameters_from_overrides=True)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spin_until(self, predicate, timeout=10.0):
        end = time.monotonic() + timeout
        while not predicate() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def close(self):
        self.executor.shutdown(timeout_sec=2.0)
        for node in self.nodes:
            intra.release(node)
            node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def ctx():
    contexts = []

    def make():
        contexts.append(_Context())
        return contexts[-1]
    yield make
    for c in contexts:
        c.close()


def _stamps(received):
    decode = cdr.JointStateDecoder().decode
    return [decode(data)[0] for data in received]


def test_local_subscription_gets_every_message_once_in_order_and_dds_is_skipped(ctx):
    c = ctx()
    pub = intra.publisher(c.node('a'), JointState, TOPIC, T.SAMPLE_QOS)
    got = []
    intra.subscribe(c.node('b'), JointState, TOPIC, got.append, T.SAMPLE_QOS)
    assert c.spin_until(lambda: pub.get_subscription_count() == 1)
    for k in range(40):
        pub.publish(ENCODE(k, (float(k),)))
    assert c.spin_until(lambda: len(got) >= 40)
    c.spin_until(lambda: False, timeout=0.2)          # a duplicate would come now
    assert _stamps(got) == list(range(40))
    assert isinstance(pub, intra.LocalPublisher) and pub.dds_writes == 0


def test_a_reader_in_another_context_gets_dds_and_the_local_one_no_duplicate(ctx):
    c, other = ctx(), ctx()
    pub = intra.publisher(c.node('a'), JointState, TOPIC, T.SAMPLE_QOS)
    got, remote = [], []
    intra.subscribe(c.node('b'), JointState, TOPIC, got.append, T.SAMPLE_QOS)
    intra.subscribe(other.node('far'), JointState, TOPIC, remote.append, T.SAMPLE_QOS)
    assert c.spin_until(lambda: pub.get_subscription_count() == 2)
    for k in range(40):
        pub.publish(ENCODE(k, (float(k),)))
    assert c.spin_until(lambda: len(got) >= 40)
    assert other.spin_until(lambda: len(remote) >= 40)
    c.spin_until(lambda: False, timeout=0.2)
    assert _stamps(got) == list(range(40)), 'the DDS copy reached the local subscription'
    assert _stamps(remote) == list(range(40)) and pub.dds_writes == 40


def test_a_value_goes_decoded_to_takers_and_as_cdr_to_raw_and_remote_readers(ctx):
    """publish_value: no CDR for value takers alone; bytes that decode to it for the rest."""
    c, other = ctx(), ctx()
    pub = intra.publisher(c.node('a'), JointState, TOPIC, T.SAMPLE_QOS)
    encoded = []
    encoder = cdr.JointStateEncoder(['v'])

    def encode(ns, message):
        encoded.append(ns)
        return encoder.encode_message(ns, message)
    taken, raw, remote = [], [], []
    intra.subscribe(c.node('b'), JointState, TOPIC, raw.append, T.SAMPLE_QOS,
                    take=lambda ns, value: taken.append((ns, value)))
    assert c.spin_until(lambda: pub.get_subscription_count() == 1)
    messages = [((k / 3.0,), ()) for k in range(20)]
    for k in range(10):
        intra.publish_value(pub, k, messages[k], encode)
    assert c.spin_until(lambda: len(taken) >= 10)
    assert taken == list(enumerate(messages[:10])) and not raw and not encoded
    assert pub.dds_writes == 0
    intra.subscribe(c.node('c'), JointState, TOPIC, raw.append, T.SAMPLE_QOS)
    intra.subscribe(other.node('far'), JointState, TOPIC, remote.append, T.SAMPLE_QOS)
    assert c.spin_until(lambda: pub.get_subscription_count() == 3)
    for k in range(10, 20):
        intra.publish_value(pub, k, messages[k], encode)
    assert c.spin_until(lambda: len(taken) >= 20 and len(raw) >= 10)
    assert other.spin_until(lambda: len(remote) >= 10)
    c.spin_until(lambda: False, timeout=0.2)          # a duplicate would come now
    assert taken == list(enumerate(messages)) and encoded == list(range(10, 20))
    decode = cdr.JointStateDecoder().decode
    for received in (raw, remote):
        assert [decode(data) for data in received] == [
            (k, *messages[k]) for k in range(10, 20)]
    assert pub.dds_writes == 10


def test_a_topic_nobody_reads_costs_no_dds_write_until_a_reader_matches(ctx):
    c, other = ctx(), ctx()
    pub = intra.publisher(c.node('a'), JointState, TOPIC, T.SAMPLE_QOS)
    for k in range(10):
        pub.publish(ENCODE(k, (float(k),)))
    assert pub.dds_writes == 0
    remote = []
    intra.subscribe(other.node('far'), JointState, TOPIC, remote.append, T.SAMPLE_QOS)
    assert c.spin_until(lambda: pub.get_subscription_count() == 1)
    for k in range(10, 20):
        pub.publish(ENCODE(k, (float(k),)))
    assert other.spin_until(lambda: len(remote) >= 10)
    assert _stamps(remote) == list(range(10, 20)) and pub.dds_writes == 10


def test_keep_last_depth_holds_for_local_delivery(ctx):
    c = ctx()
    pub = intra.publisher(c.node('a'), JointState, TOPIC, T.SAMPLE_QOS)
    got = []
    intra.subscribe(c.node('b'), JointState, TOPIC, got.append, T.SAMPLE_QOS)
    depth = T.SAMPLE_QOS.depth
    for k in range(depth + 30):               # nobody spins meanwhile
        pub.publish(ENCODE(k, (float(k),)))
    assert c.spin_until(lambda: len(got) >= depth)
    c.spin_until(lambda: False, timeout=0.1)
    assert _stamps(got) == list(range(30, depth + 30))


def test_intra_process_false_uses_plain_dds(ctx):
    c = ctx()
    pub = intra.publisher(c.node('a', intra_process=False), JointState, TOPIC, T.SAMPLE_QOS)
    got = []
    intra.subscribe(c.node('b', intra_process=False), JointState, TOPIC, got.append,
                    T.SAMPLE_QOS)
    assert not isinstance(pub, intra.LocalPublisher)
    assert c.spin_until(lambda: pub.get_subscription_count() == 1)
    for k in range(10):
        pub.publish(ENCODE(k, (float(k),)))
    assert c.spin_until(lambda: len(got) >= 10)
    assert _stamps(got) == list(range(10))


def test_an_endless_chain_yields_to_the_executor(ctx):
    """A callback that always republishes must not keep one spin_once forever."""
    c = ctx()
    node = c.node('a')
    pub = intra.publisher(node, JointState, TOPIC, T.SAMPLE_QOS)
    count = [0]

    def again(data):
        count[0] += 1
        pub.publish(data)
    intra.subscribe(node, JointState, TOPIC, again, T.SAMPLE_QOS)
    ticks = []
    node.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    pub.publish(ENCODE(0, (0.0,)))
    end = time.monotonic() + 1.0
    longest = 0.0
    while time.monotonic() < end:
        begin = time.monotonic()
        c.executor.spin_once(timeout_sec=0.05)
        longest = max(longest, time.monotonic() - begin)
    print(f'\n{count[0]} deliveries in 1 s, {len(ticks)} timer ticks, longest spin_once '
          f'{longest * 1e3:.2f} ms')
    assert count[0] > 1000 and len(ticks) > 50
    assert longest < 20 * intra.DRAIN_BUDGET_S


def _wake_topics(node):
    """Return the hidden wake topics of this process that ``node``'s graph shows."""
    prefix = f'/_mrac_intra/wake_{os.getpid()}_'
    return sorted(name for name, _ in node.get_topic_names_and_types()
                  if name.startswith(prefix))


def test_a_node_alone_in_its_process_makes_no_wake_topic_a_composed_pair_does(ctx):
    """Wake topics come with the first local route: none for the plant alone, one per node."""
    c = ctx()
    kwargs = {'context': c.context, 'use_global_arguments': False,
              'start_parameter_services': False}
    plant = PlantNode(**kwargs)                     # autostart: configured and active
    c.executor.add_node(plant)
    c.nodes.append(plant)
    c.spin_until(lambda: False, timeout=0.5)
    assert plant.pubs and plant.voltage_sub and not _wake_topics(plant)
    voltage = ConstantVoltageNode(**kwargs)
    c.executor.add_node(voltage)
    c.nodes.append(voltage)
    assert c.spin_until(lambda: len(_wake_topics(plant)) == 2), _wake_topics(plant)


def _graph_run(intra_process):
    params = {'duration': 0.5, 'excitation.time_scale': 5.0, 'control_start': 0.1,
              'intra_process': intra_process}
    with Graph(GRAPH_NODES['adaptive'], params=params) as graph:
        graph.run(timeout=120.0)
        result = graph.result()
        writes = {name: [p.dds_writes for p in getattr(node, 'pubs', {}).values()
                         if isinstance(p, intra.LocalPublisher)]
                  for name, node in graph.nodes.items()}
        return result, graph.plant.counters(), writes


def test_lockstep_graph_is_the_same_with_and_without_intra_process():
    direct, counters, writes = _graph_run(True)
    dds, dds_counters, _ = _graph_run(False)
    assert counters['on_time'] == dds_counters['on_time'] == 500
    assert writes['plant'], 'the plant did not use intra-process publishers'
    for field in ('x', 'xd', 'abs_acc', 'force', 'voltage'):
        assert np.array_equal(getattr(direct, field), getattr(dds, field)), field


def test_lockstep_graph_with_a_reader_elsewhere_delivers_every_message_once(ctx, tmp_path):
    """
    A reader in another context makes every publisher also write DDS: no duplicates here.

    The graph's collector (KEEP_LAST) and recorder (KEEP_ALL: the DDS copies of a long
    lockstep run must all be recognised, however late they come) are local subscriptions.
    """
    from mr_adaptive_control.bag import open_bag
    from mr_adaptive_control.harness import run_graph
    other = ctx()
    far = other.node('far_reader')
    names = (T.STRUCTURE_STATE.name, T.DAMPER_ESTIMATE.name, T.VOLTAGE.name)
    for name in names:
        far.create_subscription(JointState, name, lambda msg: None, T.SAMPLE_QOS, raw=True)
    overrides = {'excitation.time_scale': 5.0, 'control_start': 0.1, 'excitation.delay': 0.1}
    run = run_graph('adaptive', overrides, duration=3.0, bag_dir=tmp_path)
    assert run.counters['on_time'] == 3000
    stamps = {name: [] for name in names}
    for topic, _, _, data in open_bag(run.bag).messages(set(names)):
        stamps[topic].append(cdr.JointStateDecoder().decode(bytes(data))[0])
    for name, got in stamps.items():
        assert len(got) == len(set(got)), f'{name}: {len(got) - len(set(got))} duplicates'
        assert len(got) >= 3000, f'{name}: {len(got)} messages'
