"""
The lab sensor set in the node graph: what the plant publishes, and a node left on ideal.

The graph's numbers with the lab set equal the offline run's (``test_lockstep_equivalence``);
here the messages' shape and the fail-safe of a controller that expects every state.
"""

import math

import numpy as np
import pytest

from mr_adaptive_control import topics as T
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.harness import Graph
from mr_adaptive_control.harness.runs import run_graph
from mr_adaptive_control.nodes.diagnostics import ERROR

SCENARIO = {'excitation.time_scale': 5.0, 'control_start': 0.05, 'duration': 0.1}


@pytest.mark.ros
def test_the_lab_plant_publishes_the_stroke_only_on_the_state_topic():
    with Graph(['plant', 'constant_voltage'], params=dict(SCENARIO, sensors='lab'),
               node_params={'constant_voltage': {'voltage': 2.25}}) as graph:
        graph.run(timeout=60.0)
        state = graph.topic(T.STRUCTURE_STATE.name)
        acc = graph.topic(T.STRUCTURE_ACCELERATION.name)
        node = graph.nodes['constant_voltage']
        applied = graph.result().voltage
    assert list(state.names) == [T.STROKE_NAME]
    assert state.position.shape[1] == 1 and state.velocity.size == 0
    assert acc.position.shape[1] == 3 and np.all(np.isfinite(acc.position))
    # the lab's readings are rounded to the stroke transducer's 1 um
    steps = np.round(state.position[:, 0] / 1e-6)
    assert np.allclose(state.position[:, 0], steps * 1e-6, rtol=0.0, atol=1e-12)
    # the passive node (sensors: lab too) answers every sample: passive-on after the start
    assert node.fail_safe_samples == 0
    assert np.all(applied[60:] == 2.25)


@pytest.mark.ros
def test_a_controller_left_on_ideal_sensors_fails_safe_and_says_why():
    with Graph(['plant', 'constant_voltage'], params=dict(SCENARIO),
               node_params={'plant': {'sensors': 'lab'},
                            'constant_voltage': {'voltage': 2.25}}) as graph:
        graph.run(timeout=60.0)
        graph.spin(0.2)
        node = graph.nodes['constant_voltage']
        samples, failed = node.samples, node.fail_safe_samples
        applied = graph.result().voltage
        diagnostics = graph.diagnostics
    assert samples > 0 and failed == samples
    assert np.all(applied == 0.0)                     # the fail-safe voltage, every sample
    assert any(level == ERROR[0] and name.endswith('constant_voltage')
               and 'the plant has the lab sensor set (set sensors: lab here too)' in message
               for _, name, level, message in diagnostics)


def test_the_graph_run_refuses_the_lab_set_with_one_error():
    with pytest.raises(ConfigError, match="sensors: lab: the graph's topics carry"):
        run_graph('adaptive', {'sensors': 'lab'}, duration=0.1)


def test_a_lab_sample_decodes_with_nan_where_nothing_is_measured():
    parts = {T.STRUCTURE_STATE.name: ((1e-3,), ()),
             T.STRUCTURE_ACCELERATION.name: ((0.1, 0.2, 0.3), ()),
             T.GROUND_ACCELERATION.name: 0.5, T.DAMPER_FORCE.name: 12.0,
             T.APPLIED_VOLTAGE.name: ((1.0,), ())}
    meas = T.lab_measurement_from_values(0.25, parts)
    assert (meas.t, meas.stroke, meas.force, meas.ground_acc, meas.voltage) == (
        0.25, 1e-3, 12.0, 0.5, 1.0)
    assert meas.abs_acc.tolist() == [0.1, 0.2, 0.3]
    assert np.all(np.isnan(meas.x)) and np.all(np.isnan(meas.xd))
    assert math.isnan(meas.stroke_rate)
    # a non-finite reading, or a missing sensor topic, is refused with the topic named
    bad = dict(parts, **{T.DAMPER_FORCE.name: math.nan})
    assert T.lab_measurement_from_values(0.25, bad) is None
    assert T.lab_measurement_problem(bad) == f'non-finite value in {T.DAMPER_FORCE.name}'
    missing = {k: v for k, v in parts.items() if k != T.STRUCTURE_ACCELERATION.name}
    assert T.lab_measurement_from_values(0.25, missing) is None
    assert T.lab_measurement_problem(missing) == (
        f'the lab sensor set needs {T.STRUCTURE_ACCELERATION.name} too')
