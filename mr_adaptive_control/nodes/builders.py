"""
ROS parameters -> core objects, in one place, for every node.

Design note. Nodes never construct core objects themselves: they declare the rows returned by
the ``*_table`` functions and call the matching ``build_*`` with the flat {name: value} dict
of their parameters. The offline runner's objects are built from the same values, so a test
can build the same scenario both ways (:func:`offline_plant`, and the controller builders).
When ``core.scenario.Scenario`` is available this module is the only place to switch over.

Algorithm parameters (identifier, reference controller, inverse controller, LQG) are not
listed by hand: :func:`kwargs_table` reads the keyword defaults of the core class's
constructor and declares one ROS parameter ``<prefix>.<keyword>`` per default of a ROS type,
so the nodes follow whatever the core exposes.
"""

import inspect

import numpy as np

from mr_adaptive_control.core import ground_motion as gm
from mr_adaptive_control.core.dampers import make_damper
from mr_adaptive_control.core.plant import Plant, SensorNoise, VoltageLink
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.structure import PAPER_DAMPING, PAPER_MASSES, PAPER_STIFFNESS
from mr_adaptive_control.core.structure import ShearBuilding
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.nodes.common import one_of, Param

DAMPER_MODELS = ('none', 'seed', 'bouc-wen', 'spencer')


def _record_check(name, value):
    """Accept a built-in record name (el-centro, kanai-tajimi, chirp), none or a path."""
    if value in ('none', ''):
        return
    if value not in ('el-centro', 'kanai-tajimi', 'chirp'):
        import os
        from mr_adaptive_control.bag.excitation import is_bag_path
        if not (os.path.isfile(value) or is_bag_path(value)):
            raise ConfigError(f'{name} must be el-centro, kanai-tajimi, chirp, none, an '
                              f'existing .at2/.csv file or a bag, got {value!r}')


def structure_table():
    """Nominal structure (shared by the plant and the model-based controllers)."""
    return [
        Param('structure.masses', list(PAPER_MASSES), 'floor masses m_i (kg), nominal'),
        Param('structure.damping', list(PAPER_DAMPING), 'story damping c_i (N s/m), nominal'),
        Param('structure.stiffness', list(PAPER_STIFFNESS), 'story stiffness k_i (N/m), '
              'nominal'),
        Param('structure.damper_floor', 1, 'floor (1-based) the damper acts below', 1, 1000),
        Param('v_max', 2.25, 'highest damper voltage (V)', 1e-6, 1000.0),
    ]


def plant_table():
    """Parameters of the plant node (beyond the shared ones)."""
    return structure_table() + [
        Param('damper.model', 'seed', 'damper model of the simulated plant',
              check=one_of(*DAMPER_MODELS)),
        Param('mismatch.mass', 1.0, 'true/nominal factor on every mass', 1e-3, 1e3),
        Param('mismatch.damping', 1.0, 'true/nominal factor on every story damping', 0.0, 1e3),
        Param('mismatch.stiffness', 1.0, 'true/nominal factor on every stiffness', 1e-3, 1e3),
        Param('excitation', 'el-centro', 'ground motion: el-centro, kanai-tajimi, chirp, none, '
              'an .at2/.csv path or a bag (its /ground/acceleration as recorded)',
              check=_record_check),
        Param('excitation.scale', 1.0, 'amplitude factor of the record', -1e3, 1e3),
        Param('excitation.time_scale', 1.0, 'play the record this many times faster',
              1e-3, 1e3),
        Param('excitation.delay', 0.0, 'seconds of zeros before the record', 0.0, 1e5),
        Param('duration', 0.0, 'simulated seconds to run (0: without end)', 0.0, 1e7),
        Param('control_start', 0.0, 'time (s) before which the plant applies the fail-safe '
              'voltage whatever it is sent', 0.0, 1e7),
        Param('substeps', 0, "RK4 substeps per sample (0: the damper model's default)",
              0, 100000),
        Param('noise.x', 0.0, 'displacement noise std (m)', 0.0, 1e3),
        Param('noise.xd', 0.0, 'velocity noise std (m/s)', 0.0, 1e3),
        Param('noise.abs_acc', 0.0, 'absolute acceleration noise std (m/s^2)', 0.0, 1e3),
        Param('noise.ground_acc', 0.0, 'ground acceleration noise std (m/s^2)', 0.0, 1e3),
        Param('noise.force', 0.0, 'damper force noise std (N)', 0.0, 1e9),
        Param('noise.seed', 0, 'seed of the sensor noise', 0, 2 ** 31 - 1),
        Param('fault.voltage_delay', 0, 'fault injection: samples between a voltage command '
              'and the damper acting on it', 0, 1000),
        Param('fault.voltage_drop', 0.0, 'fault injection: probability that a voltage command '
              'is lost (the damper holds the last one)', 0.0, 0.99),
        Param('fault.seed', 0, 'seed of the fault injection', 0, 2 ** 31 - 1),
        Param('lockstep_timeout', 2.0, 'lockstep: wall seconds to wait for the voltage of a '
              'sample before applying the fail-safe (reported)', 1e-3, 3600.0),
        Param('autostart', True, 'start by itself once the voltage publisher and the sensor '
              'subscribers are matched (the harness starts it explicitly)'),
        Param('start_delay', 0.5, 'wall seconds to wait after matching before the first '
              'sample, for the rest of the graph to discover', 0.0, 3600.0),
        Param('min_subscribers', 1, 'sensor subscribers to wait for before autostart', 0, 1000),
    ]


def nominal_structure(values):
    """Return the nominal ShearBuilding of the parameters."""
    return ShearBuilding(values['structure.masses'], values['structure.damping'],
                         values['structure.stiffness'], values['structure.damper_floor'])


def ground_motion(values):
    """
    Return the plant's GroundMotion (None for 'none').

    A bag (directory or .mcap) gives its recorded ``/ground/acceleration``: the motion as that
    run played it, so ``excitation.time_scale`` and ``excitation.delay`` are not applied again
    (``excitation.scale`` is).
    """
    name = values['excitation']
    if name in ('none', ''):
        return None
    from mr_adaptive_control.bag.excitation import is_bag_path, record_from_bag
    if is_bag_path(name):
        return record_from_bag(name).scaled(values['excitation.scale'], 1.0)
    record = gm.load(name)
    record = record.scaled(values['excitation.scale'], values['excitation.time_scale'])
    if values['excitation.delay'] > 0.0:
        record = record.delayed(values['excitation.delay'])
    return record


def build_plant(values, dt):
    """Return the core Plant of the plant node's parameters."""
    structure = nominal_structure(values).scaled(values['mismatch.mass'],
                                                 values['mismatch.damping'],
                                                 values['mismatch.stiffness'])
    damper = make_damper(values['damper.model'], v_max=values['v_max'])
    noise = SensorNoise({c: values[f'noise.{c}'] for c in SensorNoise.CHANNELS},
                        seed=values['noise.seed'])
    substeps = values['substeps'] or None
    link = VoltageLink(values['fault.voltage_delay'], values['fault.voltage_drop'],
                       values['fault.seed'])
    plant = Plant(structure, damper, ground_motion(values), dt, substeps=substeps, noise=noise,
                  fail_safe_voltage=values['fail_safe_voltage'],
                  control_start=values['control_start'], link=link)
    plant.step(0.0)             # loads the compiled integrator now, not at the first sample
    plant.reset()
    return plant


def _ros_default(value):
    """Return ``value`` as a ROS parameter default, or None if ROS cannot hold it."""
    if isinstance(value, bool) or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value)
    if isinstance(value, (tuple, list)) and value:
        kinds = {type(v) for v in value}
        if kinds <= {int} or kinds <= {float} or kinds <= {str} or kinds <= {bool}:
            return list(value)
        if kinds <= {int, float}:
            return [float(v) for v in value]
    return None


#: Parameters declared as YAML strings because their core default is None ('' = None).
YAML_PARAMS = set()


def _yaml_check(name, value):
    """YAML text of the value ('' for None)."""
    if value == '':
        return
    import yaml
    try:
        yaml.safe_load(value)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{name} must be YAML text ('' for none): "
                          f'{str(exc).splitlines()[0]}') from None


def kwargs_table(cls, prefix, skip=()):
    """
    Return one Param per keyword default of ``cls.__init__``.

    Defaults of a ROS type keep it, described by the class's ``PARAMETER_HELP`` entry if it has
    one; a None default becomes a YAML string parameter whose empty value means None (e.g.
    ``reference.theta_max: '[1e4, 1e4, 1e3, 1e3, 1e3]'``).
    """
    rows = []
    for name, par in inspect.signature(cls.__init__).parameters.items():
        if name == 'self' or name in skip or par.default is inspect.Parameter.empty:
            continue
        full = f'{prefix}.{name}'
        if par.default is None:
            YAML_PARAMS.add(full)
            rows.append(Param(full, '', f'{cls.__name__} argument {name} as YAML text '
                              f"('' = None; see its docstring)", check=_yaml_check))
            continue
        default = _ros_default(par.default)
        if default is None:
            continue
        description = getattr(cls, 'PARAMETER_HELP', {}).get(
            name, f'{cls.__name__} argument {name} (see its docstring)')
        rows.append(Param(full, default, description))
    return rows


def kwargs_of(values, prefix):
    """Return {keyword: value} of the ``prefix.*`` parameters (YAML ones parsed)."""
    import yaml
    start = prefix + '.'
    out = {}
    for key, value in values.items():
        if not key.startswith(start):
            continue
        if key in YAML_PARAMS:
            if value == '':
                continue
            value = yaml.safe_load(value)
        out[key[len(start):]] = value
    return out


# -- controllers -----------------------------------------------------------------------------
def lqg_classes():
    """Return (LQGForceCommand, ClippedOptimalController)."""
    from mr_adaptive_control.core.lqg import ClippedOptimalController, LQGForceCommand
    return LQGForceCommand, ClippedOptimalController


def lqg_table():
    """Parameters of the LQG controller node."""
    command, _ = lqg_classes()
    return structure_table() + kwargs_table(command, 'lqg', skip=('structure', 'dt')) + [
        Param('voltage_law', 'none', 'none: publish fc only (for inverse_controller); '
              'clipped_optimal: also publish the clipped-optimal voltage',
              check=one_of('none', 'clipped_optimal'))]


def build_lqg(values, dt):
    """Return (LQGForceCommand, ClippedOptimalController or None)."""
    command_cls, clipped_cls = lqg_classes()
    command = command_cls(nominal_structure(values), dt, **kwargs_of(values, 'lqg'))
    clipped = None
    if values['voltage_law'] == 'clipped_optimal':
        clipped = clipped_cls(command, values['v_max'])
    return command, clipped


def _core(module, name):
    try:
        mod = __import__(f'mr_adaptive_control.core.{module}', fromlist=[name])
        return getattr(mod, name)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f'core.{module}.{name} is not available in this build ({exc})') from None


def identifier_table():
    """Parameters of the damper identifier node."""
    return [Param('v_max', 2.25, 'highest damper voltage (V)', 1e-6, 1000.0)] + kwargs_table(
        _core('identifier', 'AdaptiveIdentifier'), 'identifier', skip=('dt',))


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
    return warmed_up(_core('identifier', 'AdaptiveIdentifier')(
        dt, **kwargs_of(values, 'identifier')))


def reference_table():
    """Parameters of the reference controller node."""
    return kwargs_table(_core('reference', 'AdaptiveReferenceController'), 'reference',
                        skip=('dt',))


def build_reference(values, dt):
    """Return the core AdaptiveReferenceController."""
    return warmed_up(_core('reference', 'AdaptiveReferenceController')(
        dt, **kwargs_of(values, 'reference')))


def inverse_table():
    """Parameters of the inverse controller node (sigma_2 is the identifier's, shared)."""
    return [Param('v_max', 2.25, 'highest damper voltage (V)', 1e-6, 1000.0),
            Param('identifier.sigma_2', 440.0, "the identifier's known sigma_2 (N s/m), "
                  'needed to decode /damper/estimate', 0.0, 1e12)] + kwargs_table(
        _core('inverse', 'InverseVoltageController'), 'inverse',
        skip=('v_max', 'fail_safe_voltage'))


def build_inverse(values):
    """Return the core InverseVoltageController."""
    return _core('inverse', 'InverseVoltageController')(
        values['v_max'], fail_safe_voltage=values['fail_safe_voltage'],
        **kwargs_of(values, 'inverse'))
