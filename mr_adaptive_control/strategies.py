"""
The control strategies of the paper's comparison, built from one flat parameter dict.

The values dict has the same keys as the nodes' ROS parameters (the rows of
:mod:`mr_adaptive_control.params`, which validate them; :mod:`mr_adaptive_control.builders`
maps them to core objects), so an offline run and a graph run of the same scenario build the
very same core objects from the very same values.
"""

from mr_adaptive_control import builders, params
from mr_adaptive_control.core.adaptive import InverseControlLoop
from mr_adaptive_control.core.observer import ObservedController
from mr_adaptive_control.core.signals import ConstantVoltage
from mr_adaptive_control.core.validation import ConfigError

#: The strategies of the paper's comparison, in the order its table lists them: name -> the
#: nodes of its graph (:func:`build` makes the same core objects for the offline runner).
GRAPH_NODES = {
    'none': ('plant', 'constant_voltage'),                  # the damper model 'none'
    'passive-off': ('plant', 'constant_voltage'),
    'passive-on': ('plant', 'constant_voltage'),
    'lqg': ('plant', 'lqg_controller', 'damper_identifier', 'inverse_controller'),
    'clipped-optimal': ('plant', 'lqg_controller'),
    'adaptive': ('plant', 'damper_identifier', 'reference_controller', 'inverse_controller'),
}
#: Strategy names, in the order the comparison table lists them.
STRATEGIES = tuple(GRAPH_NODES)


def default_values():
    """Every parameter of every node at its default (one dict, shared keys once)."""
    return params.defaults()


def scenario_values(strategy, **overrides):
    """Return the values for ``strategy`` with ``overrides`` (keys as the ROS parameters)."""
    if strategy not in STRATEGIES:
        raise ConfigError(f'controller must be one of {", ".join(STRATEGIES)}, '
                          f'got {strategy!r}')
    values = default_values()
    values.update(params.validate(overrides))
    if strategy == 'none':
        values['damper.model'] = 'none'
    if strategy == 'clipped-optimal':
        values['voltage_law'] = 'clipped_optimal'
    return values


def graph(strategy, values):
    """
    Return (node names, per-node overrides) of ``strategy``'s graph with ``values``.

    The passive strategies and the uncontrolled structure are a constant-voltage node at 0 V
    or ``v_max`` (for 'none' the values' damper model is 'none', :func:`scenario_values`).
    """
    if strategy not in GRAPH_NODES:
        raise ConfigError(f'strategy must be one of {", ".join(STRATEGIES)}, got {strategy!r}')
    node_params = {}
    if strategy == 'passive-on':
        node_params['constant_voltage'] = {'voltage': float(values['v_max'])}
    elif strategy in ('none', 'passive-off'):
        node_params['constant_voltage'] = {'voltage': 0.0}
    return list(GRAPH_NODES[strategy]), node_params


def build(strategy, values, dt, record=None):
    """
    Return (plant, controller) of ``strategy`` from ``values``.

    ``record``, a GroundMotion, replaces the one ``excitation`` names
    (:func:`builders.ground_motion`).
    """
    plant = builders.build_plant(values, dt, record)
    v_max = plant.damper.v_max
    if strategy in ('none', 'passive-off'):
        return plant, ConstantVoltage(0.0)
    if strategy == 'passive-on':
        return plant, ConstantVoltage(v_max)
    if strategy == 'clipped-optimal':
        _, clipped = builders.build_lqg(values, dt)
        return plant, clipped
    identifier = builders.build_identifier(values, dt)
    inverse = builders.build_inverse(values, dt)
    if strategy == 'lqg':
        force_law, _ = builders.build_lqg(values, dt)
    else:
        force_law = builders.build_reference(values, dt)
    loop = InverseControlLoop(force_law, identifier, inverse)
    observer = builders.build_observer(values, dt)
    # with the lab sensor set (or observe_ideal_sensors) the identifier, reference and inverse
    # read the observer's estimates, as their nodes do (the LQG law filters the lab's sensors
    # itself)
    return plant, loop if observer is None else ObservedController(observer, loop)
