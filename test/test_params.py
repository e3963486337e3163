"""
The parameter schema (``params.py``) and what is built from it.

One row per parameter, the nodes' descriptors and live sets built from it, the core's
defaults equal to the rows', and the generated tables in sync.
"""

import inspect
import os
import re

import numpy as np
import pytest

from mr_adaptive_control import params
from mr_adaptive_control.core.identifier import AdaptiveIdentifier
from mr_adaptive_control.core.inverse import InverseVoltageController
from mr_adaptive_control.core.lqg import LQGForceCommand
from mr_adaptive_control.core.observer import StateObserver
from mr_adaptive_control.core.reference import AdaptiveReferenceController
from mr_adaptive_control.core.validation import ConfigError

ROOT = os.path.join(os.path.dirname(__file__), '..')
CORE = {'identifier': (AdaptiveIdentifier, ('dt',)),
        'reference': (AdaptiveReferenceController, ('dt',)),
        'inverse': (InverseVoltageController, ('v_max', 'fail_safe_voltage', 'dt')),
        # the lab sensor set's keywords come from sensors and observer.* (builders.build_lqg)
        'lqg': (LQGForceCommand, ('structure', 'dt', 'sensors', 'acceleration_noise_std',
                                  'stroke_noise_std', 'acceleration_bias_drift',
                                  'stroke_bias_drift', 'ground_zeroing')),
        'observer': (StateObserver, ('structure', 'dt', 'sensors'))}


@pytest.mark.parametrize('prefix', sorted(CORE))
def test_rows_are_the_core_constructors_keywords_with_their_defaults(prefix):
    cls, skip = CORE[prefix]
    keywords = {name: par.default for name, par in inspect.signature(cls.__init__).parameters
                .items() if par.default is not inspect.Parameter.empty and name not in skip}
    rows = params.prefixed(params.defaults(), prefix)
    assert set(rows) == set(keywords)
    for name, default in keywords.items():
        assert np.array_equal(np.asarray(rows[name], dtype=float),
                              np.asarray(default, dtype=float)), name


def test_the_lqg_laws_lab_filter_defaults_are_the_observers():
    keywords = inspect.signature(LQGForceCommand.__init__).parameters
    rows = params.prefixed(params.defaults(), 'observer')
    assert keywords['sensors'].default == params.PARAMETERS['sensors'].default
    for name in ('acceleration_noise_std', 'stroke_noise_std', 'acceleration_bias_drift',
                 'stroke_bias_drift', 'ground_zeroing'):
        assert keywords[name].default == rows[name], name


def test_every_row_is_complete_and_every_node_declares_known_rows():
    for name, row in params.PARAMETERS.items():
        assert row.name == name and row.description and row.change in params.CHANGE, name
        assert (row.low is None) == (row.high is None), name
        if row.low is not None:
            assert row.low <= row.default <= row.high, name
        assert row.validate(row.default) == row.default, name
    declared = [name for names in params.NODES.values() for name in names]
    assert set(declared) == set(params.PARAMETERS)         # no row nobody declares
    for node, names in params.NODES.items():
        assert len(set(names)) == len(names), node
    assert sum(name == 'v_max' for name in params.PARAMETERS) == 1


@pytest.mark.parametrize('name,value,message', [
    ('identifier.lambda_2', 2.0, 'identifier.lambda_2 must be < 2.0'),
    ('identifier.lambda_2', -1.0, r'identifier.lambda_2 must be in \[0.0, 2.0\]'),
    ('rate_hz', 3.0, 'rate_hz must give a whole number of nanoseconds'),
    ('reference.gain', [1.0, 2.0], 'reference.gain must be 5 finite numbers'),
    ('damper.model', 'magic', 'damper.model must be one of none, seed'),
    ('excitation', '/no/such.at2', 'excitation must be el-centro'),
    ('lockstep', 1, 'lockstep must be of type bool'),
    ('v_max', 'high', 'v_max must be a number'),
])
def test_a_row_refuses_with_the_ros_name_and_the_rule(name, value, message):
    with pytest.raises(ConfigError, match=message):
        params.validate({name: value})


def test_validate_takes_an_integer_for_a_float_and_refuses_unknown_names():
    assert params.validate({'v_max': 2}) == {'v_max': 2.0}
    assert type(params.validate({'v_max': 2})['v_max']) is float
    with pytest.raises(ConfigError, match='unknown parameter.*: delta'):
        params.validate({'delta': 1.0})
    with pytest.raises(ConfigError, match='best_effort needs lockstep false'):
        params.validate({'lockstep': True, 'sample_reliability': 'best_effort'})


def test_a_core_refusal_is_renamed_to_the_ros_parameter():
    from mr_adaptive_control import builders
    values = params.defaults(params.NODES['damper_identifier'])
    values['identifier.sigma_1_max'] = 5.0                    # below sigma_1_min = 10
    with pytest.raises(ConfigError, match=r'^identifier.sigma_1_max must be > sigma_1_min'):
        builders.build_identifier(values, 1e-3)


def _generated(path, names):
    with open(os.path.join(ROOT, path)) as handle:
        text = handle.read()
    match = re.search(r'<!-- parameter table: generated from mr_adaptive_control/params.py, '
                      r'do not edit -->\n(.*?)<!-- end of parameter table -->', text, re.S)
    assert match, f'{path} has no generated parameter table'
    return match.group(1).strip(), params.markdown_table(names)


@pytest.mark.parametrize('path,names', [('README.md', params.README_TABLE),
                                        ('doc/parameters.md', params.ALGORITHM_TABLE)])
def test_the_documented_tables_are_generated_from_the_schema(path, names):
    written, generated = _generated(path, names)
    assert written == generated, (f'{path} is out of date: run '
                                  '`python -m mr_adaptive_control params --write`')
    assert set(params.README_TABLE) | set(params.ALGORITHM_TABLE) == set(params.PARAMETERS)


def test_every_node_descriptor_carries_unit_range_and_read_only():
    from mr_adaptive_control.nodes.parameters import descriptor
    rate = descriptor(params.PARAMETERS['rate_hz'])
    assert rate.read_only and '(Hz)' in rate.description
    assert rate.floating_point_range[0].to_value == 100000.0
    assert 'whole number of nanoseconds' in rate.additional_constraints
    gate = descriptor(params.PARAMETERS['identifier.force_max'])
    assert not gate.read_only and '(N)' in gate.description and 'at once' in gate.description
    assert descriptor(params.PARAMETERS['identifier.theta_0']).description.endswith(
        'takes effect at the next run')


# -- the schema on a running node: what ros2 param set does ----------------------------------
@pytest.fixture
def identifier_node():
    """Yield an identifier node in its own context that has learned from 300 samples."""
    import rclpy
    from mr_adaptive_control.nodes.damper_identifier import DamperIdentifierNode
    context = rclpy.Context()
    rclpy.init(context=context)
    node = DamperIdentifierNode(context=context, use_global_arguments=False)
    node.feed = lambda k: _feed(node, k)
    for k in range(300):
        node.feed(k)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def _feed(node, k, rate=1000.0):
    """Hand sample k of a 2 Hz stroke with a plausible damper force to the node."""
    from mr_adaptive_control import topics as T
    from mr_adaptive_control.core.signals import Measurement
    t = k / rate
    rate_ = 0.05 * np.cos(4 * np.pi * t)
    meas = Measurement(t=t, x=np.zeros(3), xd=np.array([rate_, 0.0, 0.0]), abs_acc=np.zeros(3),
                       ground_acc=0.0, force=800.0 * np.tanh(rate_ / 0.01) + 400.0 * rate_,
                       stroke=0.0, stroke_rate=rate_, voltage=1.0)
    for name, msg in T.measurement_messages(meas, T.ns_to_stamp(round(k * 1e9 / rate))).items():
        node.assembler.add(name, msg)


def _set(node, name, value):
    from rclpy.parameter import Parameter
    return node.set_parameters([Parameter(name, value=value)])[0]


@pytest.mark.ros
def test_a_live_change_takes_effect_at_once_and_keeps_the_learned_estimate(identifier_node):
    node = identifier_node
    learned = node.core.estimate.as_vector()
    assert np.any(learned[:5] != 0.0)                   # it has learned something
    assert _set(node, 'identifier.epsilon_max', 300).successful      # an integer: coerced
    assert node.get_parameter('identifier.epsilon_max').value == 300.0
    assert node.core.epsilon_max == 300.0               # in the algorithm at once
    assert np.array_equal(node.core.estimate.as_vector(), learned)    # nothing reset
    node.feed(300)
    assert node.core.estimate.as_vector()[0] != 0.0


@pytest.mark.ros
def test_a_next_run_change_waits_for_the_next_run(identifier_node):
    node = identifier_node
    learned = node.core.estimate.as_vector()
    theta_0 = [1.0, 2.0, 3.0, 4.0, 5.0]
    assert _set(node, 'identifier.theta_0', theta_0).successful
    assert np.array_equal(node.core.estimate.as_vector(), learned)
    core = node.core
    assert list(core.theta_0) == [0.0] * 5
    node.feed(0)                                        # the plant's stamps back at 0: new run
    assert node.core is not core and list(node.core.theta_0) == theta_0


@pytest.mark.ros
@pytest.mark.parametrize('name,value,reason', [
    ('rate_hz', 500.0, 'read-only parameter: rate_hz'),
    ('v_max', 2, 'read-only parameter: v_max'),
    ('identifier.lambda_2', 2.5, 'identifier.lambda_2'),
    ('identifier.sigma_1_max', 5.0, 'identifier.sigma_1_max must be > sigma_1_min'),
    ('identifier.theta_0', [1.0], 'identifier.theta_0 must be 5 finite numbers'),
])
def test_a_refused_set_names_the_ros_parameter_and_changes_nothing(
        identifier_node, name, value, reason):
    node = identifier_node
    before = node.get_parameter(name).value
    core = node.core
    result = _set(node, name, value)
    assert not result.successful and reason in result.reason, result.reason
    assert node.core is core
    assert node.get_parameter(name).value == before


@pytest.mark.ros
def test_the_diagnostics_period_is_live_on_the_plant_and_plant_physics_is_read_only():
    import rclpy
    from mr_adaptive_control.nodes.plant import PlantNode
    context = rclpy.Context()
    rclpy.init(context=context)
    node = PlantNode(context=context, use_global_arguments=False)
    try:
        assert _set(node, 'diagnostics_period', 0.25).successful
        assert node.diag.period == 0.25
        result = _set(node, 'duration', 3.0)
        assert not result.successful and 'read-only' in result.reason
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def _params_files():
    import glob
    import yaml
    for path in sorted(glob.glob(os.path.join(ROOT, 'config', '*.yaml'))):
        with open(path) as handle:
            yield os.path.basename(path), yaml.safe_load(handle)


@pytest.mark.parametrize('name,content', list(_params_files()))
def test_every_key_of_a_shipped_params_file_is_a_parameter_of_a_node_it_reaches(name, content):
    """ROS ignores a key no node declares: a typo would silently be the default."""
    from mr_adaptive_control.scenario import EL_CENTRO
    for section, body in content.items():
        node = section.rsplit('/', 1)[-1]
        keys = set(body['ros__parameters'])
        if node == 'graph':
            assert keys == {'nodes'} and set(body['ros__parameters']['nodes']) <= set(
                params.NODES), (name, section)
            continue
        reached = params.NODES[node] if node != '**' else params.PARAMETERS
        assert keys <= set(reached), (name, section, sorted(keys - set(reached)))
        params.validate(body['ros__parameters'])
        if node == 'plant' and name.startswith('el_centro_'):
            assert {k: body['ros__parameters'][k] for k in EL_CENTRO} == EL_CENTRO, name
