"""
The shipped params files apply under any namespace, as ROS matches them.

ROS matches a params file's node sections against the node's fully qualified name: a
``plant:`` section is ``/plant`` and no longer applies to ``/building_a/plant``, ``/**/plant``
applies to a ``plant`` in any namespace. The first test asks rcl itself (the overrides a node
receives) for every section of every shipped file; the second runs a namespaced graph from a
shipped file in real time and checks what the plant's own section says (quiet before 1 s,
control from 1 s, the end of the run) on the namespaced topics.
"""

import glob
import os
import signal

import numpy as np
import pytest
import rclpy
from rclpy.node import Node
import yaml

from mr_adaptive_control.harness import Probe, Processes

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG_FILES = sorted(glob.glob(os.path.join(REPO, 'config', '*.yaml')))
NAMESPACES = ('/building_a', '/lab/rig_2')


def _overrides(context, name, namespace):
    """Return the parameter overrides rcl gives node ``name`` in ``namespace``."""
    node = Node(name, namespace=namespace, context=context, start_parameter_services=False)
    try:
        return {key: value.value for key, value in node._parameter_overrides.items()}
    finally:
        node.destroy_node()


@pytest.mark.parametrize('params_file', CONFIG_FILES, ids=os.path.basename)
def test_every_section_applies_under_a_namespace(params_file):
    """Each node of a shipped file gets the same values in any namespace as at the root."""
    with open(params_file) as handle:
        sections = yaml.safe_load(handle)
    names = {key.rsplit('/', 1)[-1] for key in sections if key != '/**'} | {'plant'}
    # one context (one DDS participant) per file: the nodes only read their overrides
    context = rclpy.Context()
    rclpy.init(context=context, args=['test', '--ros-args', '--params-file', params_file],
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        for name in sorted(names):
            at_root = _overrides(context, name, '/')
            assert at_root, f'{name}: no values at the root'
            for namespace in NAMESPACES:
                assert _overrides(context, name, namespace) == at_root, \
                    f'{os.path.basename(params_file)}: {namespace}/{name} misses its section'
    finally:
        rclpy.shutdown(context=context)


@pytest.mark.ros
def test_a_namespaced_graph_runs_the_shipped_scenario(install_prefix, ros_env, tmp_path):
    """`graph` under -r __ns:=/building_a from el_centro_adaptive.yaml runs the file's scenario."""
    ns = '/building_a'
    short = tmp_path / 'short.yaml'
    # a second file overrides the first under any namespace (a plain -p would lose to the
    # file's own /**/plant section)
    # the plant starts once the three controllers and this probe read /structure/state: a
    # run that started before the probe matched would be over before it saw a sample
    short.write_text('/**/plant:\n  ros__parameters:\n    duration: 2.0\n'
                     '    min_subscribers: 4\n')
    topics = ('/ground/acceleration', '/damper/applied_voltage', '/structure/state')
    with Processes(prefix=install_prefix, env=ros_env, log_dir=tmp_path) as procs, \
            Probe(topics=topics, namespace=ns, depth=5000) as probe:
        procs.start('graph', params_file=os.path.join(REPO, 'config', 'el_centro_adaptive.yaml'),
                    ros_args=['--params-file', str(short), '-r', f'__ns:={ns}'])
        # bounded: start-up, discovery and the 2 s run on a loaded machine
        done = probe.spin_until(lambda: _last_stamp(probe, topics[0]) >= 1.999, timeout=60.0)
        assert done, f'{probe.count(topics[0])} samples seen\n' + procs.log('graph')[-2000:]
        probe.spin(0.5)
        t, ground = _values(probe, topics[0], lambda m: m.accel.linear.x)
        t_v, applied = _values(probe, topics[1], lambda m: m.position[0])
        procs.stop('graph', sig=signal.SIGINT, timeout=10.0)
    # excitation.delay 1.0: quiet before 1 s; then El Centro, its first 0.1 s x5 faster
    assert np.all(ground[t < 0.999] == 0.0) and np.any(ground[t > 1.0] != 0.0)
    # control_start 1.0: no voltage before 1 s, the adaptive loop's after it
    assert np.all(applied[t_v < 0.999] == 0.0) and np.any(applied[t_v > 1.1] > 0.0)
    # duration 2.0 from the second file: no sample after 2 s
    assert t.max() <= 2.0 + 1e-9


def _last_stamp(probe, topic):
    _, stamps = probe.stamps(topic)
    return stamps.max() / 1e9 if stamps.size else -1.0


def _values(probe, topic, get):
    rows = probe.messages(topic)
    stamps = np.array([r[1].header.stamp.sec + r[1].header.stamp.nanosec * 1e-9 for r in rows])
    return stamps, np.array([get(r[1]) for r in rows])
