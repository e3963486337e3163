"""
The parameter schema: every parameter of every node, once, without rclpy.

Design note. In the spirit of ros2_controllers' ``generate_parameter_library``, each
parameter is one :class:`Param` row: ROS name, default (which fixes the ROS type), unit, a
one-line description, bounds, a named validator for rules a range cannot say, and when a
change takes effect (:data:`CHANGE`). :data:`NODES` lists the rows each node declares. The ROS
layer turns rows into descriptors (``nodes/parameters.py``), the offline runner and ``mrac``
read the same rows (:func:`defaults`, :func:`validate`), and the README's parameter tables are
generated from them (:func:`markdown_table`; ``test_params.py`` fails when they drift).

A row validates a value once, naming the ROS parameter; the core constructors keep their own
checks for callers that build core objects directly, and a refusal of theirs is renamed to the
ROS parameter by :func:`ros_error`. The rows' defaults are the core constructors' defaults
(``test_params.py`` compares them), so an offline run and a node built from defaults agree.

The module is longer than the others because it is the table itself: one row per parameter
of every node, in one place, with the code that reads it around it.
"""

from dataclasses import dataclass
import json
import math
import os

from mr_adaptive_control.core.structure import PAPER_DAMPING, PAPER_MASSES, PAPER_STIFFNESS
from mr_adaptive_control.core.validation import ConfigError

#: When a change of a parameter takes effect. ``restart``: the node is built around it, so it is
#: read-only (``ros2 param set`` refuses it); ``next_run``: at the next run (the plant's stamps
#: back at 0, or a restart), as for initial values; ``live``: at once, and an algorithm keeps
#: what it has learned (its state is carried over, ``core.jit.carry_state``).
CHANGE = ('restart', 'next_run', 'live')

#: Damper models of the simulated plant.
DAMPER_MODELS = ('none', 'seed', 'bouc-wen', 'spencer')

#: Built-in ground motions (besides a record file or a bag).
RECORDS = ('el-centro', 'kanai-tajimi', 'chirp')


# -- validators: each raises ConfigError naming the parameter; ``rule`` says it in words -----
def one_of(*choices):
    """Return a validator accepting only ``choices``."""
    def check(name, value):
        if value not in choices:
            raise ConfigError(f'{name} must be one of {", ".join(map(str, choices))}, '
                              f'got {value!r}')
    check.rule = f'one of {", ".join(map(str, choices))}'
    return check


def length(n, positive=False):
    """Return a validator of a list of ``n`` finite numbers (all > 0 with ``positive``)."""
    def check(name, value):
        if len(value) != n or not all(isinstance(v, (int, float)) and math.isfinite(v)
                                      for v in value):
            raise ConfigError(f'{name} must be {n} finite numbers, got {value!r}')
        if positive and min(value) <= 0.0:
            raise ConfigError(f'{name} must be {n} numbers > 0, got {value!r}')
    check.rule = f'{n} finite numbers' + (', each > 0' if positive else '')
    return check


def floors(name, value):
    """Refuse anything but a non-empty list of distinct 1-based floor numbers."""
    if not value or len(set(value)) != len(value) or min(value) < 1:
        raise ConfigError(f'{name} must be a non-empty list of distinct floors >= 1, '
                          f'got {value!r}')


floors.rule = 'distinct floors >= 1, at least one'


def whole_nanoseconds(name, value):
    """Refuse a rate whose sample period is not a whole number of nanoseconds."""
    period_ns = 1e9 / value
    if abs(period_ns - round(period_ns)) > 1e-6:
        raise ConfigError(f'{name} must give a whole number of nanoseconds per sample '
                          f'(1e9/{name}), got {value!r}')


whole_nanoseconds.rule = '1e9 / value a whole number of nanoseconds'


def below(limit):
    """Return a validator of a number strictly below ``limit``."""
    def check(name, value):
        if not value < limit:
            raise ConfigError(f'{name} must be < {limit}, got {value!r}')
    check.rule = f'< {limit}'
    return check


def record(name, value):
    """Refuse anything but a built-in record, none, an existing record file or a bag."""
    if value in ('none', '') or value in RECORDS or os.path.isfile(value):
        return
    # here, not at the top: the bag package loads rosbags, which only a bag path needs
    from mr_adaptive_control.bag.excitation import is_bag_path
    if is_bag_path(value):
        return
    raise ConfigError(f'{name} must be {", ".join(RECORDS)}, none, an existing .at2/.csv '
                      f'file or a bag, got {value!r}')


record.rule = 'el-centro, kanai-tajimi, chirp, none, an existing .at2/.csv file or a bag'


# -- rows ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Param:
    """
    One parameter: ROS name, default, unit, description, bounds, validator, change.

    ``default`` fixes the ROS type (float, int, bool, str or a homogeneous list of them);
    ``low``/``high`` (both or neither) become the ROS range ``ros2 param describe`` shows;
    ``check(name, value)`` raises ConfigError for a rule a range cannot express, and its
    ``rule`` attribute says it in words; ``change`` is one of :data:`CHANGE`.
    """

    name: str
    default: object
    unit: str
    description: str
    low: object = None
    high: object = None
    check: object = None
    change: str = 'restart'

    @property
    def read_only(self):
        """Return whether the node must restart for a change (``ros2 param set`` refuses it)."""
        return self.change == 'restart'

    @property
    def rule(self):
        """Return the validator's rule in words ('' without one)."""
        return getattr(self.check, 'rule', '')

    def coerce(self, value):
        """Return ``value`` in this row's type where that loses nothing (YAML's 2 for 2.0)."""
        if isinstance(self.default, float) and _is_int(value):
            return float(value)
        if (isinstance(self.default, list) and self.default
                and isinstance(self.default[0], float) and isinstance(value, (list, tuple))
                and all(_is_int(v) for v in value)):
            return [float(v) for v in value]
        if isinstance(value, tuple) or type(value).__name__ == 'array':
            return list(value)
        return value

    def validate(self, value):
        """Return ``value`` (coerced) or raise ConfigError naming this parameter and the rule."""
        value = self.coerce(value)
        kind = type(self.default)
        if kind is float and not isinstance(value, float):
            raise ConfigError(f'{self.name} must be a number, got {value!r}')
        if kind in (int, bool, str) and type(value) is not kind:
            raise ConfigError(f'{self.name} must be of type {kind.__name__}, got {value!r}')
        if kind is list and not isinstance(value, list):
            raise ConfigError(f'{self.name} must be a list, got {value!r}')
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f'{self.name} must be finite, got {value!r}')
        if self.low is not None and not self.low <= value <= self.high:
            raise ConfigError(f'{self.name} must be in [{self.low}, {self.high}], '
                              f'got {value!r}')
        if self.check is not None:
            self.check(self.name, value)
        return value


def node_names(name, value):
    """Refuse an empty list or a name that is not a node of this package."""
    unknown = [n for n in value if n not in NODES or n in TOOL_NODES]
    if not value or unknown:
        raise ConfigError(f'{name} must be a non-empty list of '
                          f'{", ".join(n for n in NODES if n not in TOOL_NODES)}, got {value!r}')


node_names.rule = 'a non-empty list of the graph nodes'


def json_object(name, value):
    """Refuse text that is not a JSON object."""
    try:
        ok = isinstance(json.loads(value), dict)
    except ValueError:
        ok = False
    if not ok:
        raise ConfigError(f'{name} must be a JSON object, got {value!r}')


json_object.rule = 'a JSON object'


def remaps(name, value):
    """Refuse an entry that is not FROM:=TO (empty entries are ignored)."""
    for item in value:
        source, sep, target = item.partition(':=')
        if item and (not sep or not source or not target):
            raise ConfigError(f'{name}: bad entry {item!r} (expected FROM:=TO)')


remaps.rule = 'FROM:=TO entries'


def _is_int(value):
    return isinstance(value, int) and not isinstance(value, bool)


def _rows(*rows):
    return {row.name: row for row in rows}


#: Every parameter, by ROS name.
PARAMETERS = _rows(
    # -- every node: sample grid, time mode, fail-safe, transport
    Param('rate_hz', 1000.0, 'Hz', 'sample rate of the plant and the graph', 1.0, 100000.0,
          check=whole_nanoseconds),
    Param('lockstep', False, '', 'lockstep simulated time: process a sample only when every '
          'input of its stamp has arrived (use with use_sim_time)'),
    Param('timeout_periods', 3, 'samples', 'inputs older than this are stale: fail-safe',
          1, 100000),
    Param('fail_safe_voltage', 0.0, 'V', 'voltage applied or published on stale, malformed or '
          'non-finite input (0 V = passive-off)', 0.0, 1000.0),
    Param('diagnostics_period', 1.0, 's', 'period (wall clock) of the /diagnostics reports',
          0.01, 3600.0, change='live'),
    Param('intra_process', True, '', 'deliver contract topics between nodes composed in one '
          'process directly, writing to DDS only for readers elsewhere'),
    Param('sample_reliability', 'reliable', '', 'QoS reliability of the sample-rate topics: '
          'reliable (nothing lost; lockstep needs it) or best_effort (real time only)',
          check=one_of('reliable', 'best_effort')),
    Param('sensor_bundle', False, '', 'the plant also publishes the five sensor topics of a '
          'sample as one /structure/measurement, and controllers read that instead'),
    Param('max_stamp_jump', 0.1, 's', 'a stamp this far (at least timeout_periods samples) '
          'past the last sample is implausible: rejected, counted, WARN; a plant stamp back '
          'within it of 0 starts a new run', 0.0, 3600.0, change='live'),
    Param('lifecycle.autostart', True, '', 'configure and activate the managed node at start '
          '(false: it waits in unconfigured for a lifecycle manager or ros2 lifecycle set)'),
    Param('v_max', 2.25, 'V', 'highest damper voltage', 1e-6, 1000.0),
    Param('sensors', 'ideal', '', 'the sensor set: ideal (every floor state and the stroke '
          "rate measured, the paper's) or lab (accelerometers, stroke, load cell: the plant "
          'publishes those only, lab.*; the controllers estimate the rest, observer.*)',
          check=one_of('ideal', 'lab')),
    Param('observe_ideal_sensors', False, '', 'with sensors: ideal, the identifier, reference '
          "and inverse read the state observer's estimates of x, x' and the stroke rate, "
          "filtered from every floor's measured x and x' (observer.displacement_noise_std, "
          "observer.velocity_noise_std), not the readings (false: the paper's); the LQG law "
          'filters the sensors itself'),
    # -- the state observer of the lab sensor set, or of the ideal one (core.observer)
    Param('observer.process_noise_std', 0.3, 'm/s^2', 'state observer: white acceleration '
          'of each floor (standard deviation); the LQG filter uses it with sensors: lab',
          1e-12, 1e6),
    Param('observer.acceleration_noise_std', 0.02, 'm/s^2', 'state observer: accelerometer '
          'noise (standard deviation)', 1e-12, 1e6),
    Param('observer.stroke_noise_std', 5e-6, 'm', 'state observer: stroke noise (standard '
          'deviation)', 1e-15, 1e3),
    Param('observer.displacement_noise_std', 1e-4, 'm', 'state observer of the ideal set: '
          'floor displacement noise (standard deviation; about 3 % of the El Centro x5 peaks)',
          1e-15, 1e3),
    Param('observer.velocity_noise_std', 3e-3, 'm/s', 'state observer of the ideal set: floor '
          'velocity noise (standard deviation)', 1e-15, 1e3),
    Param('observer.acceleration_bias_drift', 0.01, 'm/s^2/sqrt(s)', 'state observer: '
          'random-walk drift of each accelerometer offset it estimates (0, with '
          'stroke_bias_drift 0: no offset states)', 0.0, 1e6),
    Param('observer.stroke_bias_drift', 1e-5, 'm/sqrt(s)', 'state observer: random-walk '
          'drift of the stroke offset it estimates', 0.0, 1e3),
    Param('observer.ground_zeroing', 0.0, 's', 'state observer: the table accelerometer '
          'reading is taken less its mean over this many seconds after reset, a zero-offset '
          'calibration that needs the table at rest then (at most excitation.delay; 0: off)',
          0.0, 3600.0),
    # -- the nominal structure (plant, LQG)
    Param('structure.masses', list(PAPER_MASSES), 'kg', 'floor masses m_i, nominal',
          check=length(len(PAPER_MASSES), positive=True)),
    Param('structure.damping', list(PAPER_DAMPING), 'N s/m', 'story damping c_i, nominal',
          check=length(len(PAPER_DAMPING))),
    Param('structure.stiffness', list(PAPER_STIFFNESS), 'N/m', 'story stiffness k_i, nominal',
          check=length(len(PAPER_STIFFNESS), positive=True)),
    Param('structure.damper_floor', 1, '', 'floor (1-based) the damper acts below', 1, 1000),
    # -- the simulated plant
    Param('damper.model', 'seed', '', 'damper model of the simulated plant',
          check=one_of(*DAMPER_MODELS)),
    Param('mismatch.mass', 1.0, '', 'true/nominal factor on every mass', 1e-3, 1e3),
    Param('mismatch.damping', 1.0, '', 'true/nominal factor on every story damping', 0.0, 1e3),
    Param('mismatch.stiffness', 1.0, '', 'true/nominal factor on every stiffness', 1e-3, 1e3),
    Param('excitation', 'el-centro', '', 'ground motion: el-centro, kanai-tajimi, chirp, '
          'none, an .at2/.csv path or a bag (its /ground/acceleration as recorded)',
          check=record),
    Param('excitation.scale', 1.0, '', 'amplitude factor of the record', -1e3, 1e3),
    Param('excitation.time_scale', 1.0, '', 'play the record this many times faster',
          1e-3, 1e3),
    Param('excitation.delay', 0.0, 's', 'zeros before the record', 0.0, 1e5),
    Param('duration', 0.0, 's', 'simulated time to run (0: without end)', 0.0, 1e7),
    Param('control_start', 0.0, 's', 'before this time the plant applies the fail-safe '
          'voltage whatever it is sent', 0.0, 1e7),
    Param('substeps', 0, '', "RK4 substeps per sample (0: the damper model's default)",
          0, 100000),
    Param('noise.x', 0.0, 'm', 'displacement sensor noise (standard deviation)', 0.0, 1e3),
    Param('noise.xd', 0.0, 'm/s', 'velocity sensor noise (standard deviation)', 0.0, 1e3),
    Param('noise.abs_acc', 0.0, 'm/s^2', 'absolute acceleration sensor noise (standard '
          'deviation)', 0.0, 1e3),
    Param('noise.ground_acc', 0.0, 'm/s^2', 'ground acceleration sensor noise (standard '
          'deviation)', 0.0, 1e3),
    Param('noise.force', 0.0, 'N', 'damper force sensor noise (standard deviation)', 0.0, 1e9),
    Param('noise.seed', 0, '', 'seed of the sensor noise (either sensor set)', 0,
          2 ** 31 - 1),
    Param('lab.noise.abs_acc', 0.02, 'm/s^2', 'lab sensors: floor accelerometer noise '
          '(standard deviation)', 0.0, 1e3),
    Param('lab.noise.stroke', 5e-6, 'm', 'lab sensors: stroke transducer noise (standard '
          'deviation)', 0.0, 1e3),
    Param('lab.noise.force', 2.0, 'N', 'lab sensors: load cell noise (standard deviation)',
          0.0, 1e9),
    Param('lab.noise.ground_acc', 0.02, 'm/s^2', 'lab sensors: table accelerometer noise '
          '(standard deviation)', 0.0, 1e3),
    Param('lab.resolution.abs_acc', 6e-4, 'm/s^2', 'lab sensors: floor accelerometer '
          'resolution (16 bits over +-20 m/s^2; 0: not rounded)', 0.0, 1e3),
    Param('lab.resolution.stroke', 1e-6, 'm', 'lab sensors: stroke transducer resolution '
          '(16 bits over +-33 mm)', 0.0, 1e3),
    Param('lab.resolution.force', 0.1, 'N', 'lab sensors: load cell resolution (16 bits '
          'over +-3.3 kN)', 0.0, 1e9),
    Param('lab.resolution.ground_acc', 6e-4, 'm/s^2', 'lab sensors: table accelerometer '
          'resolution', 0.0, 1e3),
    Param('lab.bias.abs_acc', 0.01, 'm/s^2', 'lab sensors: floor accelerometer bias', -1e3,
          1e3),
    Param('lab.bias.stroke', 1e-5, 'm', 'lab sensors: stroke transducer zero offset', -1e3,
          1e3),
    Param('lab.bias.force', 1.0, 'N', 'lab sensors: load cell zero offset', -1e9, 1e9),
    Param('lab.bias.ground_acc', 0.01, 'm/s^2', 'lab sensors: table accelerometer bias',
          -1e3, 1e3),
    Param('fault.voltage_delay', 0, 'samples', 'fault injection: delay between a voltage '
          'command and the damper acting on it', 0, 1000),
    Param('fault.voltage_drop', 0.0, '', 'fault injection: probability that a voltage command '
          'is lost (the damper holds the last one)', 0.0, 0.99),
    Param('fault.seed', 0, '', 'seed of the fault injection', 0, 2 ** 31 - 1),
    Param('lockstep_timeout', 2.0, 's', 'lockstep: wall time to wait for the voltage of a '
          'sample before applying the fail-safe (reported)', 1e-3, 3600.0),
    Param('autostart', True, '', 'start the run once active and the voltage publisher and '
          'the sensor subscribers are matched (the harness starts the plant itself)'),
    Param('start_delay', 0.5, 's', 'wall time to wait after matching before the first '
          'sample, for the rest of the graph to discover', 0.0, 3600.0),
    Param('min_subscribers', 1, '', 'sensor subscribers to wait for before autostart',
          0, 1000),
    Param('clock_period', 0.01, 's', 'lockstep: simulated time between /clock messages (0: '
          'every sample)', 0.0, 3600.0),
    # -- the adaptive identifier (8)-(13)
    Param('identifier.sigma_2', 440.0, 'N s/m', 'the known viscous coefficient sigma_2 '
          '(assumption i); the inverse controller needs it to decode /damper/estimate',
          0.0, 1e12, change='live'),
    Param('identifier.theta_0', [0.0] * 5, '', 'initial theta_M_hat (scaled as the '
          'estimate fields)', check=length(5), change='next_run'),
    Param('identifier.gamma_0', 1.0e4, '', 'initial adaptation gain Gamma_s (scalar, scaled '
          'coordinates)', 1e-12, 1e12, change='next_run'),
    Param('identifier.lambda_1', 0.5, '1/s', 'forgetting factor lambda_1 of (13)', 0.0, 1e6,
          change='live'),
    Param('identifier.lambda_2', 1.0, '', 'gain normalisation lambda_2 of (13), < 2',
          0.0, 2.0, check=below(2.0), change='live'),
    Param('identifier.rho', 1.0, '', 'normalisation rho of (10), > 0', 1e-12, 1e12,
          change='live'),
    Param('identifier.observer_gain', 0.0, 'm/(N s)', 'observer gain L of (9), at most '
          '1/sigma_1_max', 0.0, 1e3, change='live'),
    Param('identifier.sigma_1_min', 10.0, 'N s/m', 'lower bound of sigma_1_hat', 1e-12, 1e12,
          change='live'),
    Param('identifier.sigma_1_max', 1.0e4, 'N s/m', 'upper bound of sigma_1_hat, '
          '> sigma_1_min', 1e-12, 1e12, change='live'),
    Param('identifier.s0a0_min', 50.0, '1/m', 'lower bound of (sigma_0 a_0)_hat', 1e-12, 1e12,
          change='live'),
    Param('identifier.s0a0_max', 1200.0, '1/m', 'upper bound of (sigma_0 a_0)_hat '
          '(projection of theta_3 when known_s0a0 is 0), > s0a0_min', 1e-12, 1e12,
          change='live'),
    Param('identifier.scale', [1e-3, 1e-3, 1e-4, 0.1, 0.1], '', 'regressor scales',
          check=length(5, positive=True), change='next_run'),
    Param('identifier.trace_max', 1.0e6, '', 'cap on trace(Gamma_s), >= trace of gamma_0',
          1e-12, 1e15, change='next_run'),
    Param('identifier.known_s0a0', 600.0, '1/m', 'sigma_0 a_0 taken as known (0: estimated, '
          "the paper's literal law)", 0.0, 1e12, change='next_run'),
    Param('identifier.voltage_lag', 0.0, '1/s', 'rate of a first-order filter on the measured '
          'voltage before the regressor, for a coil current that lags the command (0: off)',
          0.0, 1e6, change='next_run'),
    Param('identifier.sigma_a_max', 1.5e6, 'N/m', 'upper bound of sigma_a_hat = theta_1 '
          '(projection; about 10 x the nominal 1.3e5)', 1e-12, 1e15, change='live'),
    Param('identifier.sigma_0_max', 6.0e6, 'N/(m V)', 'upper bound of sigma_0_hat = theta_2 '
          '(projection; about 10 x the nominal 6.0e5)', 1e-12, 1e15, change='live'),
    Param('identifier.sigma_b_max', 5.0e4, 'N s/(m V)', 'upper bound of sigma_b_hat = '
          'theta_5 (projection; about 10 x the nominal 4400)', 1e-12, 1e15, change='live'),
    Param('identifier.force_max', 5.0e4, 'N', 'plausibility gate: a sample with a larger '
          '|damper force| is rejected and counted, the estimate held', 1e-12, 1e15,
          change='live'),
    Param('identifier.stroke_rate_max', 2.0, 'm/s', 'plausibility gate: a sample with a '
          'larger |stroke rate| is rejected and counted', 1e-12, 1e6, change='live'),
    Param('identifier.stroke_accel_max', 50.0, 'm/s^2', 'plausibility gate: a stroke-rate '
          'change faster than this since the last accepted sample is rejected and counted',
          1e-12, 1e9, change='live'),
    Param('identifier.epsilon_max', 500.0, 'N', 'bounded step: the output error one sample '
          'feeds the law (12) and the observer (9) is clipped to +-epsilon_max',
          1e-12, 1e15, change='live'),
    Param('identifier.regression_filter', 0.0, 's', 'time constant of one first-order '
          'low-pass applied to both the regressor phi_M and its target force before the law '
          '(12)-(13), so stroke-rate noise above its corner does not bias the estimate (0: off)',
          0.0, 10.0, change='next_run'),
    # -- the adaptive reference controller (16)-(26)
    Param('reference.omega', 0.5, 'rad/s', 'reference model frequency omega of (16)',
          1e-12, 1e6, change='live'),
    Param('reference.zeta', 0.7, '', 'reference model damping ratio zeta of (16)',
          1e-12, 1e6, change='live'),
    Param('reference.washout', 0.0, 'rad/s', 'corner omega_w of a Butterworth high-pass on '
          'the ground acceleration the reference model (16) isolates floor 1 from; below it '
          "floor 1 follows the ground (0: off, the paper's (16); a choice: below the "
          "structure's first natural frequency)", 0.0, 1e6, change='live'),
    Param('reference.kappa', 1.0e4, 'N s/m', 'sliding gain kappa (> 3/2 for the stability '
          'condition (33))', 1e-12, 1e15, change='live'),
    Param('reference.gain', [1e11, 1e11, 1e5, 1e5, 1e5], '', 'adaptation gain P (diagonal)',
          check=length(5, positive=True), change='live'),
    Param('reference.theta_0', [0.0] * 5, '', 'initial theta_S_hat (the paper: zeros), '
          'inside [theta_min, theta_max]', check=length(5), change='next_run'),
    Param('reference.theta_min', [0.0, -1368000.0, 0.0, -100.0, 0.0], '', 'lower corner of '
          "the projection box of theta_S_hat (default: [0, 2 theta] of the paper's structure)",
          check=length(5), change='live'),
    Param('reference.theta_max', [2420000.0, 0.0, 350.0, 0.0, 196.6], '', 'upper corner of '
          'the projection box of theta_S_hat', check=length(5), change='live'),
    Param('reference.leakage', 1.0, '1/s', 'leakage of theta_S_hat towards theta_prior',
          0.0, 1e6, change='live'),
    Param('reference.theta_prior', [0.0] * 5, '', 'leakage target of theta_S_hat',
          check=length(5), change='live'),
    Param('reference.m1_nominal', 98.3, 'kg', 'nominal floor-1 mass of the augmented error '
          '(0: off)', 0.0, 1e9, change='next_run'),
    Param('reference.force_limit', 0.0, 'N', '|f_c| is clipped to it (0: no clip)', 0.0, 1e12,
          change='live'),
    Param('reference.command_limit', False, '', 'clip f_c into the forces the identified '
          'damper can give over the next sample (the inverse (14) with v in [0, v_max]; the '
          'node then also reads /damper/estimate)'),
    Param('reference.anti_windup', False, '', 'hold theta_S_hat while f_c is beyond those '
          'forces and (23) would push it further (reads /damper/estimate too)'),
    # -- the inverse voltage controller (14)
    Param('inverse.delta', 10.0, 'N/V', 'dead band delta of (14) (the unit of beta)',
          1e-12, 1e12, change='live'),
    Param('inverse.observer_gain', 0.0, 'm/(N s)', "observer gain L of (9), the identifier's",
          0.0, 1e3, change='live'),
    Param('inverse.voltage_filter', 0.0, 's', 'time constant of a first-order lag on the '
          'voltage sent (0: off); smooths the switching sensor noise causes', 0.0, 10.0,
          change='live'),
    # -- the LQG baseline
    Param('lqg.acc_weight', 1.0, '(m/s^2)^-2', 'weight of the absolute floor accelerations',
          1e-12, 1e12, change='live'),
    Param('lqg.force_weight', 2e-6, 'N^-2', 'weight of the damper force', 1e-18, 1e12,
          change='live'),
    Param('lqg.drift_weight', 0.0, 'm^-2', 'weight of the story drifts', 0.0, 1e12,
          change='live'),
    Param('lqg.measured_floors', [1, 2], '', 'floors (1-based) whose displacement and '
          'velocity the Kalman filter reads', check=floors, change='live'),
    Param('lqg.process_noise_std', 0.5, 'm/s^2', 'Kalman filter: ground acceleration noise '
          '(standard deviation)', 1e-12, 1e6, change='live'),
    Param('lqg.displacement_noise_std', 1e-5, 'm', 'Kalman filter: displacement noise '
          '(standard deviation)', 1e-15, 1e3, change='live'),
    Param('lqg.velocity_noise_std', 1e-3, 'm/s', 'Kalman filter: velocity noise (standard '
          'deviation)', 1e-15, 1e3, change='live'),
    Param('voltage_law', 'none', '', 'none: publish f_c only (for inverse_controller); '
          'clipped_optimal: also publish the clipped-optimal voltage',
          check=one_of('none', 'clipped_optimal')),
    # -- the constant-voltage node
    Param('voltage', 0.0, 'V', 'the constant voltage (passive-off 0, passive-on v_max)',
          0.0, 1000.0, change='live'),
    # -- the graph executable (nodes composed in one process)
    Param('nodes', ['plant', 'damper_identifier', 'reference_controller',
                    'inverse_controller'], '', 'the nodes the graph process composes',
          check=node_names),
    # -- the recorder (mrac record) and the replay
    Param('out', '', '', 'bag directory to write (empty: <scenario>-<UTC time>)'),
    Param('topics', [''], '', "topics to record or replay ('': every contract topic, or "
          'every topic of the bag)'),
    Param('compression', 'zstd', '', 'MCAP chunk compression',
          check=one_of('zstd', 'lz4', 'none')),
    Param('max_bag_size', 0, 'bytes', 'split the bag into files of at most this size (0: one '
          'file)', 0, 2 ** 62),
    Param('max_bag_duration', 0.0, 's', 'split the bag into files of at most this log-time '
          'span (0: one file)', 0.0, 1e9),
    Param('flush_interval', 0.5, 's', 'a chunk is written to the file at least this often '
          '(wall or log time): what a crash can lose', 1e-3, 3600.0),
    Param('queue_depth', 0, 'messages', 'subscription queue of each recorded topic: 0 keeps '
          'all (nothing dropped while the writer is busy), > 0 keeps the last this many',
          0, 1000000),
    Param('scenario', 'record', '', "the bag's scenario name (custom data, and the default "
          'bag name)'),
    Param('run_parameters', '{}', '', "the run's parameters as JSON (custom data; mrac "
          'identify reads the identifier ones)', check=json_object),
    Param('bag', '', '', 'the bag (directory or .mcap) to replay; required'),
    Param('rate', 1.0, '', 'replay speed factor', 1e-6, 1e6),
    Param('start', 0.0, 's', "replay from this far into the bag's log time", 0.0, 1e9),
    Param('remap', [''], '', 'FROM:=TO topic renames of the replay', check=remaps),
    Param('loop', False, '', 'replay again from the start when the bag ends'),
    Param('clock', False, '', 'publish /clock from the bag log time (for use_sim_time nodes)'),
    Param('clock_hz', 100.0, 'Hz', 'rate of the replayed /clock', 1e-3, 1e6),
    Param('wait_for_subscribers', 0.0, 's', 'wait this long for subscribers before the first '
          'message', 0.0, 3600.0),
    Param('pace_topic', '', '', "lockstep replay: wait for this contract topic's message "
          "stamped t before sending the sample after t ('': paced by the clock)"),
    Param('pace_timeout', 2.0, 's', 'with pace_topic: wall time to wait for an answer before '
          'going on (counted)', 1e-3, 3600.0),
)

_EVERY_NODE = ('rate_hz', 'lockstep', 'timeout_periods', 'fail_safe_voltage',
               'diagnostics_period', 'intra_process', 'sample_reliability', 'sensor_bundle',
               'lifecycle.autostart')
_SAMPLE_NODE = _EVERY_NODE + ('max_stamp_jump',)
_STRUCTURE = ('structure.masses', 'structure.damping', 'structure.stiffness',
              'structure.damper_floor', 'v_max')


def _prefixed(prefix):
    return tuple(name for name in PARAMETERS if name.startswith(prefix + '.'))


# the sensor set and the observer (the lab set's, or the ideal set's; on the nominal structure)
_OBSERVER = ('sensors', 'observe_ideal_sensors') + _prefixed('observer')
_OBSERVED = _OBSERVER + _STRUCTURE[:4]

_PLANT_ONLY = ('damper.model', 'mismatch.mass', 'mismatch.damping', 'mismatch.stiffness',
               'excitation', 'excitation.scale', 'excitation.time_scale', 'excitation.delay',
               'duration', 'control_start', 'substeps', 'sensors') + _prefixed('noise') \
    + _prefixed('lab') + _prefixed('fault') + ('lockstep_timeout', 'autostart', 'start_delay',
                                               'min_subscribers', 'clock_period')

#: The parameters each node declares, by node name.
NODES = {
    'plant': _EVERY_NODE + _STRUCTURE + _PLANT_ONLY,
    'damper_identifier': _SAMPLE_NODE + ('v_max',) + _prefixed('identifier') + _OBSERVED,
    # v_max, sigma_2 and the inverse's: the damper's force range (reference.command_limit)
    'reference_controller': _SAMPLE_NODE + ('v_max', 'identifier.sigma_2')
    + _prefixed('reference') + _prefixed('inverse') + _OBSERVED,
    'inverse_controller': _SAMPLE_NODE + ('v_max', 'identifier.sigma_2')
    + _prefixed('inverse') + _OBSERVED,
    'lqg_controller': _SAMPLE_NODE + _STRUCTURE + _prefixed('lqg') + ('voltage_law',)
    + _OBSERVER,
    'constant_voltage': _SAMPLE_NODE + ('voltage', 'v_max', 'sensors'),
    'graph': ('nodes',),
    'recorder': ('out', 'topics', 'compression', 'max_bag_size', 'max_bag_duration',
                 'flush_interval', 'queue_depth', 'scenario', 'run_parameters',
                 'sample_reliability'),
    'replay': ('bag', 'rate', 'start', 'topics', 'remap', 'loop', 'clock', 'clock_hz',
               'wait_for_subscribers', 'pace_topic', 'pace_timeout'),
}
#: Nodes of the tools (not composed by the graph executable).
TOOL_NODES = ('graph', 'recorder', 'replay')


def rows(node):
    """Return the rows ``node`` declares, in declaration order."""
    return [PARAMETERS[name] for name in NODES[node]]


def defaults(names=None):
    """Return {name: default} of ``names`` (every parameter without)."""
    names = PARAMETERS if names is None else names
    return {name: _copy(PARAMETERS[name].default) for name in names}


def _copy(value):
    return list(value) if isinstance(value, list) else value


def validate(values):
    """
    Return ``values`` validated and coerced, or raise ConfigError naming the first bad one.

    Unknown names are refused too; cross-parameter rules of :func:`check_together` apply.
    """
    unknown = sorted(set(values) - set(PARAMETERS))
    if unknown:
        raise ConfigError(f'unknown parameter(s): {", ".join(unknown)}')
    out = {name: PARAMETERS[name].validate(value) for name, value in values.items()}
    check_together(out)
    return out


def check_together(values):
    """Raise ConfigError for values that are each valid but not together."""
    if values.get('sensors') == 'lab':
        noisy = [name for name in _prefixed('noise') if name != 'noise.seed' and values.get(name)]
        if noisy:
            raise ConfigError(f'{", ".join(noisy)} apply to the ideal sensors only: with '
                              'sensors: lab the lab.* parameters give the sensor errors')
    if values.get('lockstep') and values.get('sample_reliability') == 'best_effort':
        raise ConfigError('sample_reliability: best_effort needs lockstep false (lockstep '
                          'waits for every sample, so a lost one would stall the graph)')


def prefixed(values, prefix):
    """Return {keyword: value} of the ``prefix.*`` entries of ``values``."""
    start = prefix + '.'
    return {name[len(start):]: value for name, value in values.items()
            if name.startswith(start)}


def ros_error(prefix, exc):
    """
    Return ``exc`` (a core ConfigError) as a message naming the ROS parameter.

    The core names its keyword (``delta must be > 0``); a node's user knows ``inverse.delta``.
    """
    message = str(exc)
    word = message.split(' ', 1)[0]
    if f'{prefix}.{word}' in PARAMETERS:
        return f'{prefix}.{message}'
    return f'{prefix}.*: {message}'


def range_text(row):
    """Return the row's bounds and rule in words ('' when it has neither)."""
    parts = []
    if row.low is not None:
        parts.append(f'[{row.low:g}, {row.high:g}]')
    if row.rule:
        parts.append(row.rule)
    return '; '.join(parts)


def markdown_table(names):
    """Return the Markdown table of ``names``: parameter, default, unit, range, change, nodes."""
    control = [node for node in NODES if node not in TOOL_NODES]
    used_by = {}
    for node, declared in NODES.items():
        for name in declared:
            used_by.setdefault(name, []).append(node)
    lines = ['| parameter | default | unit | range / rule | change | nodes | description |',
             '|---|---|---|---|---|---|---|']
    for name in names:
        row = PARAMETERS[name]
        nodes = used_by[name]
        if set(control) <= set(nodes):
            nodes = ['all'] + [node for node in nodes if node in TOOL_NODES]
        default = str(row.default).lower() if isinstance(row.default, bool) else row.default
        lines.append(f'| `{name}` | `{default}` | {row.unit} | {range_text(row)} | '
                     f'{row.change} | {", ".join(nodes)} | {row.description} |')
    return '\n'.join(lines)


#: The README's table: what a scenario sets (the algorithm's own rows are in doc/).
README_TABLE = _EVERY_NODE + ('max_stamp_jump',) + _STRUCTURE + _PLANT_ONLY + (
    'voltage_law', 'voltage', 'nodes')
#: doc/parameters.md's table: the algorithms' rows, then the recorder's and the replay's.
ALGORITHM_TABLE = (_prefixed('identifier') + _prefixed('reference') + _prefixed('inverse')
                   + _prefixed('lqg') + ('observe_ideal_sensors',) + _prefixed('observer')
                   + tuple(name for name in dict.fromkeys(NODES['recorder'] + NODES['replay'])
                           if name != 'sample_reliability'))
