"""
Parameter values -> core objects, in one place, for every node and the offline runner.

Design note. Nodes never construct core objects themselves: they call the matching
``build_*`` with the flat {name: value} dict of their parameters (the rows of
:mod:`mr_adaptive_control.params`), and the offline runner builds its objects from the same
values, so an offline run and a graph run of one scenario build the very same core objects.
A core refusal (ConfigError) is renamed to the ROS parameter (:func:`params.ros_error`).
"""

from contextlib import contextmanager

import numpy as np

from mr_adaptive_control import params
from mr_adaptive_control.core import ground_motion as gm
from mr_adaptive_control.core.dampers import make_damper
from mr_adaptive_control.core.identifier import AdaptiveIdentifier
from mr_adaptive_control.core.inverse import InverseVoltageController
from mr_adaptive_control.core.plant import LabSensors, Plant, SensorNoise, VoltageLink
from mr_adaptive_control.core.reference import AdaptiveReferenceController
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.structure import ShearBuilding
from mr_adaptive_control.core.validation import ConfigError


@contextmanager
def named(prefix):
    """Re-raise a core ConfigError naming the ROS parameter ``prefix.<keyword>``."""
    try:
        yield
    except ConfigError as exc:
        raise ConfigError(params.ros_error(prefix, exc)) from None


def nominal_structure(values):
    """Return the nominal ShearBuilding of the parameters."""
    return ShearBuilding(values['structure.masses'], values['structure.damping'],
                         values['structure.stiffness'], values['structure.damper_floor'])


def ground_motion(values, record=None):
    """
    Return the plant's GroundMotion (None for 'none').

    ``record``, a GroundMotion, replaces the one ``excitation`` names (a study loads its
    records once, where the files are, and hands the motion to the runs); ``excitation.scale``,
    ``excitation.time_scale`` and ``excitation.delay`` apply to it all the same. A bag
    (directory or .mcap) gives its recorded ``/ground/acceleration``: the motion as that run
    played it, so ``excitation.time_scale`` and ``excitation.delay`` are not applied again
    (``excitation.scale`` is).
    """
    name = values['excitation']
    if record is None and name in ('none', ''):
        return None
    if record is not None:
        return _played(record, values)
    # here, not at the top: the bag package loads rosbags, which only a bag path needs
    from mr_adaptive_control.bag.excitation import is_bag_path, record_from_bag
    if is_bag_path(name):
        return record_from_bag(name).scaled(values['excitation.scale'], 1.0)
    return _played(gm.load(name), values)


def _played(record, values):
    """Return ``record`` as the plant plays it: scaled, time-scaled, delayed."""
    record = record.scaled(values['excitation.scale'], values['excitation.time_scale'])
    if values['excitation.delay'] > 0.0:
        record = record.delayed(values['excitation.delay'])
    return record


def build_plant(values, dt, record=None):
    """Return the core Plant of the plant node's parameters (``record``: see ground_motion)."""
    structure = nominal_structure(values).scaled(values['mismatch.mass'],
                                                 values['mismatch.damping'],
                                                 values['mismatch.stiffness'])
    damper = make_damper(values['damper.model'], v_max=values['v_max'])
    if values['sensors'] == 'lab':
        noise = LabSensors(*({c: values[f'lab.{kind}.{c}'] for c in LabSensors.CHANNELS}
                             for kind in ('noise', 'resolution', 'bias')),
                           seed=values['noise.seed'])
    else:
        noise = SensorNoise({c: values[f'noise.{c}'] for c in SensorNoise.CHANNELS},
                            seed=values['noise.seed'])
    substeps = values['substeps'] or None
    link = VoltageLink(values['fault.voltage_delay'], values['fault.voltage_drop'],
                       values['fault.seed'])
    plant = Plant(structure, damper, ground_motion(values, record), dt, substeps=substeps,
                  noise=noise, fail_safe_voltage=values['fail_safe_voltage'],
                  control_start=values['control_start'], link=link)
    plant.step(0.0)             # loads the compiled integrator now, not at the first sample
    plant.reset()
    return plant


# -- controllers -----------------------------------------------------------------------------
def build_lqg(values, dt):
    """Return (LQGForceCommand, ClippedOptimalController or None)."""
    # here, not at the top: core.lqg loads scipy, which only the LQG node needs at start-up
    from mr_adaptive_control.core.lqg import ClippedOptimalController, LQGForceCommand
    from mr_adaptive_control.core.observer import LAB_FILTER_KEYWORDS
    keywords = params.prefixed(values, 'lqg')
    if values['sensors'] == 'lab':
        # the lab set's filter is the state observer's (core.lqg)
        observer = params.prefixed(values, 'observer')
        keywords.update({name: observer[name] for name in LAB_FILTER_KEYWORDS}, sensors='lab')
    with named('lqg'):
        command = LQGForceCommand(nominal_structure(values), dt, **keywords)
    clipped = None
    if values['voltage_law'] == 'clipped_optimal':
        clipped = ClippedOptimalController(command, values['v_max'])
    return command, clipped


def build_observer(values, dt):
    """
    Return the StateObserver the identifier, reference and inverse read through, or None.

    One of the lab sensor set, or of the ideal set with ``observe_ideal_sensors``; None with
    the ideal set's readings as they are.
    """
    if values['sensors'] != 'lab' and not values['observe_ideal_sensors']:
        return None
    # here, not at the top: core.observer loads scipy, which only an observer needs
    from mr_adaptive_control.core.observer import StateObserver
    with named('observer'):
        return StateObserver(nominal_structure(values), dt, sensors=values['sensors'],
                             **params.prefixed(values, 'observer'))


def warmed_up(core_object, floors=3):
    """
    Return ``core_object`` after one update on a quiet sample and a reset.

    The first call of a compiled (numba) kernel loads it from the cache, which takes longer
    than a sample period; doing it here, at start-up, keeps it out of the first samples. The
    reset returns the object to exactly its initial state.
    """
    quiet = Measurement(t=0.0, x=np.zeros(floors), xd=np.zeros(floors),
                        abs_acc=np.zeros(floors), ground_acc=0.0, force=0.0, stroke=0.0,
                        stroke_rate=0.0, voltage=0.0)
    core_object.update(quiet)
    core_object.reset()
    return core_object


def build_identifier(values, dt):
    """Return the core AdaptiveIdentifier."""
    with named('identifier'):
        return warmed_up(AdaptiveIdentifier(dt, **params.prefixed(values, 'identifier')))


def build_reference(values, dt):
    """Return the core AdaptiveReferenceController."""
    with named('reference'):
        keywords = params.prefixed(values, 'reference')
        return warmed_up(AdaptiveReferenceController(dt, **keywords))


def build_inverse(values, dt):
    """Return the core InverseVoltageController."""
    with named('inverse'):
        return InverseVoltageController(values['v_max'],
                                        fail_safe_voltage=values['fail_safe_voltage'], dt=dt,
                                        **params.prefixed(values, 'inverse'))
