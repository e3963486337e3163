"""
Bags of offline runs (``bag.offline.write_run_bag``): readable, complete, byte-exact.

rosbags decodes them, the counts are the samples, and each message is byte for byte what the
node graph publishes for the same sample.
"""

import json
import os
from pathlib import Path
import re

import pytest

from mr_adaptive_control import scenario, strategies
from mr_adaptive_control.bag.offline import write_run_bag
from mr_adaptive_control.bag.reader import open_bag
from mr_adaptive_control.strategies import STRATEGIES

EL_CENTRO = {'excitation.time_scale': 5.0, 'excitation.delay': 0.1, 'control_start': 0.1}
SECONDS = 0.3
CONTROLLER_TOPICS = {
    'none': {'/damper/voltage'}, 'passive-off': {'/damper/voltage'},
    'passive-on': {'/damper/voltage'},
    'clipped-optimal': {'/damper/voltage', '/damper/force_command', '/lqg_controller/state'},
    'lqg': {'/damper/voltage', '/damper/force_command', '/lqg_controller/state',
            '/damper/estimate'},
    'adaptive': {'/damper/voltage', '/damper/force_command', '/reference_controller/state',
                 '/damper/estimate'},
}
SENSORS = {'/ground/acceleration', '/structure/state', '/structure/acceleration',
           '/damper/force', '/damper/applied_voltage'}


def _offline(strategy, overrides=EL_CENTRO, seconds=SECONDS):
    values = strategies.scenario_values(strategy, **overrides)
    values['duration'] = seconds
    _, result, _ = scenario.run_scenario(strategy, dict(overrides), seconds)
    return result, values


@pytest.mark.parametrize('strategy', STRATEGIES)
def test_run_bag_reads_back_with_rosbags(tmp_path, strategy):
    """Decode every message with rosbags; counts = samples; parameters and version are stored."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    result, values = _offline(strategy)
    path = write_run_bag(result, values, strategy, tmp_path)
    assert re.fullmatch(rf'el-centro-{strategy}-\d{{8}}T\d{{6}}Z', os.path.basename(path))
    samples = result.t.size
    counts = {}
    with AnyReader([Path(path)]) as reader:
        for connection, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            stamp = msg.clock if connection.topic == '/clock' else msg.header.stamp
            assert stamp.sec * 10**9 + stamp.nanosec == timestamp
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    assert set(counts) == SENSORS | CONTROLLER_TOPICS[strategy] | {'/clock'}
    assert all(counts[t] == samples for t in counts if t != '/clock')
    assert counts['/clock'] == samples // 10           # the plant node's 10 ms /clock
    bag = open_bag(path)
    assert bag.custom_data['strategy'] == strategy
    assert bag.custom_data['scenario'] == 'el-centro'
    assert json.loads(bag.custom_data['run_parameters']) == json.loads(json.dumps(values))
    assert bag.custom_data['mr_adaptive_control.version']
    mcap = [f for f in os.listdir(path) if f.endswith('.mcap')][0]
    with open(os.path.join(path, mcap), 'rb') as stream:
        records = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert records['mr_adaptive_control']['run_parameters'] == bag.custom_data[
        'run_parameters']
    assert 'rosbag2' in records


def test_run_bag_values_are_the_histories(tmp_path):
    """Decoded values are the runner's histories bit for bit (stamps k dt, applied voltage)."""
    import numpy as np
    from mr_adaptive_control.bag.series import read_series
    result, values = _offline('adaptive')
    bag = open_bag(write_run_bag(result, values, 'adaptive', tmp_path, name='run'))
    series = read_series(bag, SENSORS | {'/damper/estimate', '/reference_controller/state'})
    state = series['/structure/state']
    assert np.array_equal(state.ns, np.arange(result.t.size) * 1_000_000)
    assert np.array_equal(state.position[:, :3], result.x)
    assert np.array_equal(state.velocity[:, 3], result.stroke_rate)
    assert np.array_equal(series['/ground/acceleration'].value, result.ground_acc)
    assert np.array_equal(series['/damper/force'].value, result.force)
    assert np.array_equal(series['/damper/applied_voltage'].position[1:, 0],
                          result.voltage[:-1])
    assert np.array_equal(series['/damper/estimate'].column('theta_3'),
                          result.telemetry['theta_3'])
    assert np.array_equal(series['/reference_controller/state'].column('xi_1'),
                          result.telemetry['xi_1'])


@pytest.mark.ros
@pytest.mark.parametrize('strategy', ['adaptive', 'clipped-optimal'])
def test_offline_bag_is_byte_equal_to_the_graph_bag(tmp_path, strategy):
    """Same scenario offline and through the lockstep graph: every common message byte-equal."""
    from mr_adaptive_control import harness
    seconds = 0.5
    graph = open_bag(harness.run_graph(strategy, dict(EL_CENTRO), seconds,
                                       bag_dir=tmp_path / 'graph').bag)
    result, values = _offline(strategy, seconds=seconds)
    offline = open_bag(write_run_bag(result, values, strategy, tmp_path / 'offline'))

    def payloads(bag, topic):
        return {publish: bytes(data) for _, _, publish, data in bag.messages({topic})}
    compared = 0
    for topic in offline.topics:
        mine, theirs = payloads(offline, topic), payloads(graph, topic)
        assert len(mine) == offline.topics[topic].count
        common = sorted(set(mine) & set(theirs))
        assert len(common) >= len(mine) - 1, topic
        different = [k for k in common if mine[k] != theirs[k]]
        assert not different, f'{topic}: {len(different)} messages differ, first at ' \
                              f'{different[0]} ns'
        compared += len(common)
    assert compared >= 7 * 500
