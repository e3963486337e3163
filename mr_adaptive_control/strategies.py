"""
The control strategies of the paper's comparison, built from one flat parameter dict.

The values dict has the same keys as the nodes' ROS parameters (the rows of
:mod:`mr_adaptive_control.params`, which validate them; :mod:`mr_adaptive_control.builders`
maps them to core objects), so an offline run and a graph run of the same scenario build the
very same core objects from the very same values.
"""

from mr_adaptive_control import builders, params
from mr_adaptive_control.core.adaptive import InverseControlLoop
from mr_adaptive_control.core.signals import ConstantVoltage
from mr_adaptive_control.core.validation import ConfigError

#: Strategy names, in the order the comparison table lists them.
STRATEGIES = ('none', 'passive-off', 'passive-on', 'lqg', 'clipped-optimal', 'adaptive')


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


def build(strategy, values, dt):
    """Return (plant, controller) of ``strategy`` from ``values``."""
    plant = builders.build_plant(values, dt)
    v_max = plant.damper.v_max
    if strategy in ('none', 'passive-off'):
        return plant, ConstantVoltage(0.0)
    if strategy == 'passive-on':
        return plant, ConstantVoltage(v_max)
    if strategy == 'clipped-optimal':
        _, clipped = builders.build_lqg(values, dt)
        return plant, clipped
    identifier = builders.build_identifier(values, dt)
    inverse = builders.build_inverse(values)
    if strategy == 'lqg':
        force_law, _ = builders.build_lqg(values, dt)
    else:
        force_law = builders.build_reference(values, dt)
    return plant, InverseControlLoop(force_law, identifier, inverse)
