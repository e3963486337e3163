"""
Lockstep node graph == offline runner (1e-9 relative) for the adaptive loop and LQG.

The proof that no sample is lost, reordered or mis-stamped between the nodes: every time
history of the graph (plant sensors, applied voltage, f_c, estimates, controller state) equals
core.runner.run on the same core objects, built from the nodes' own parameter values.
"""

import os
import re

import numpy as np
import pytest

from mr_adaptive_control import strategies
from mr_adaptive_control.core import runner
from mr_adaptive_control.harness import Graph
from mr_adaptive_control.strategies import GRAPH_NODES

DT = 1e-3
DURATION = 0.8
SCENARIO = {'duration': DURATION, 'excitation.time_scale': 5.0, 'control_start': 0.2}
FIELDS = ('x', 'xd', 'abs_acc', 'ground_acc', 'force', 'voltage', 'stroke', 'stroke_rate')
TELEMETRY = ['/damper/force_command', '/reference_controller/state', '/lqg_controller/state',
             '/damper/estimate']


def _offline(strategy, params):
    """
    Return (plant, controller) of the one offline mapping, from the graph's own parameters.

    The nodes' parameter values are merged into one flat dict (a key several nodes declare
    must have one value) and given to ``strategies.build``, as the offline CLI does.
    """
    values = {}
    for node_params in params.values():
        for key, value in node_params.items():
            assert values.get(key, value) == value, f'{key} differs between nodes'
            values[key] = value
    return strategies.build(strategy, values, DT)


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize('strategy,bundle,options', [
    ('adaptive', False, {}), ('lqg', False, {}), ('clipped-optimal', False, {}),
    ('adaptive', True, {}), ('lqg', True, {}),
    ('adaptive', False, {'reference.command_limit': True, 'reference.anti_windup': True,
                         'inverse.voltage_filter': 0.02}),
    ('adaptive', False, {'sensors': 'lab'}), ('lqg', True, {'sensors': 'lab'}),
    ('clipped-optimal', False, {'sensors': 'lab'}),
    ('adaptive', False, {'observe_ideal_sensors': True}),
    ('adaptive', True, {'observe_ideal_sensors': True}),
    ('lqg', False, {'observe_ideal_sensors': True, 'inverse.voltage_filter': 0.005}),
    ('lqg', True, {'sensors': 'lab', 'observer.ground_zeroing': 0.5})])
def test_lockstep_graph_equals_offline_runner(strategy, bundle, options):
    """
    Also with sensor_bundle, the reference's limits, the voltage lag, the lab set, the observer.

    The observer: the ideal set read through it (observe_ideal_sensors), by the adaptive loop
    and by LQG + inverse's identifier and inverse (the LQG law reads the sensors), and the lab
    set's table accelerometer zeroing, which LQG's own filter does once.

    With ``sensor_bundle`` the controllers read /structure/measurement only; with the damper
    limits the reference controller reads /damper/estimate too. With the lab set the topics
    carry the lab's readings: the graph's equal those of the offline plant driven by the
    offline run's voltages (x, x' and the stroke rate are not published).
    """
    node_params = ({'lqg_controller': {'voltage_law': 'clipped_optimal'}}
                   if strategy == 'clipped-optimal' else {})
    with Graph(GRAPH_NODES[strategy], params=dict(SCENARIO, sensor_bundle=bundle, **options),
               node_params=node_params) as graph:
        graph.run(timeout=300.0)
        result = graph.result(telemetry_topics=TELEMETRY)
        params = {name: dict(node.params) for name, node in graph.nodes.items()}
        counters = graph.plant.counters()
    assert counters['timeouts'] == 0 and counters['on_time'] == round(DURATION / DT)
    plant, controller = _offline(strategy, params)
    offline = runner.run(plant, controller, DURATION)
    assert np.max(offline.voltage) > 0.0        # the loop did act
    fields = FIELDS
    expected = {field: getattr(offline, field) for field in FIELDS}
    if options.get('sensors') == 'lab':
        fields = ('abs_acc', 'ground_acc', 'force', 'voltage', 'stroke')
        expected.update(_lab_readings(plant, offline.voltage))
    worst = max(float(np.max(np.abs(getattr(result, f) - expected[f]))) for f in fields)
    print(f'{strategy}: largest |graph - offline| over the histories: {worst}')
    for field in fields:
        a, b = getattr(result, field), expected[field]
        scale = max(float(np.max(np.abs(b))), 1e-300)
        assert float(np.max(np.abs(a - b))) <= 1e-9 * scale, field
    shared = [key for key in offline.telemetry if key in result.telemetry]
    assert 'force_command' in shared
    for key in shared:
        a, b = result.telemetry[key], offline.telemetry[key]
        scale = max(float(np.max(np.abs(b))), 1e-300)
        assert float(np.max(np.abs(a - b))) <= 1e-9 * scale, key


def _lab_readings(plant, voltages):
    """Return the lab's readings of ``plant`` driven again from rest by ``voltages``."""
    plant.reset()
    readings = []
    for voltage in voltages:
        readings.append(plant.measure())
        plant.step(voltage)
    return {'abs_acc': np.array([m.abs_acc for m in readings]),
            **{f: np.array([getattr(m, f) for m in readings])
               for f in ('ground_acc', 'force', 'stroke')}}


SHORT = {'excitation.time_scale': 5.0, 'excitation.delay': 0.1, 'control_start': 0.1}


@pytest.mark.ros
@pytest.mark.parametrize('strategy', strategies.STRATEGIES)
def test_simulate_graph_metrics_equal_the_offline_run_scenario(strategy):
    """Every strategy of the comparison ('none' is the harness's 'uncontrolled')."""
    from mr_adaptive_control import harness, scenario
    _, _, offline = scenario.run_scenario(strategy, SHORT, 0.5)
    run = harness.run_graph(strategy, SHORT, 0.5)
    assert run.counters['timeouts'] == 0 and run.counters['on_time'] == 500
    assert set(run.metrics) == set(offline)
    for key, b in offline.items():
        a = run.metrics[key]
        if b is None:
            assert a is None, key
            continue
        b = np.asarray(b, dtype=float)
        scale = max(float(np.max(np.abs(b))), 1e-300)
        assert float(np.max(np.abs(np.asarray(a, dtype=float) - b))) <= 1e-9 * scale, key


@pytest.mark.ros
def test_simulate_graph_records_a_bag_of_the_run(tmp_path):
    from mr_adaptive_control import harness
    from mr_adaptive_control.bag.reader import open_bag
    run = harness.run_graph('passive-on', SHORT, 0.2, bag_dir=tmp_path)
    assert os.path.dirname(str(run.bag)) == str(tmp_path)
    assert re.fullmatch(r'el-centro-passive-on-\d{8}T\d{6}Z', os.path.basename(str(run.bag)))
    assert os.path.isfile(os.path.join(str(run.bag), 'metadata.yaml'))
    counts = {}
    for topic, _, _, _ in open_bag(run.bag).messages({'/structure/state', '/damper/voltage'}):
        counts[topic] = counts.get(topic, 0) + 1
    # samples 0..200 of the plant (200 closes the record), the controller answers each
    assert counts == {'/structure/state': 201, '/damper/voltage': 201}
