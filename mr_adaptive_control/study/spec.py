"""
The study file: one YAML mapping that says which runs a study makes, checked as a whole.

Keys (all but ``records`` optional)::

    title: robustness                 # default: the file's name
    records: [el-centro, ...]         # see study.records
    time_scale: 5.0                   # default of the records' time_scale
    delay: 1.0                        # s of quiet before each record (excitation.delay)
    control_start: 1.0                # s (the plant applies the fail-safe voltage before)
    duration: 30.0                    # s per run; default: each record's length + 1 s
    amplitudes: [1.0]                 # factors on each record (excitation.scale), > 0
    strategies: [adaptive, lqg]       # names of strategies.STRATEGIES
    dampers: [seed]                   # damper models of the plant (params.DAMPER_MODELS)
    variants:                         # name -> changes; default {nominal: {}}
      nominal: {}
      noise 1 %: {noise: 0.01}        # variant keys (VARIANT_KEYS) or parameter names
    seeds: [0]                        # seeds of the sensor noise and the voltage faults
    parameters: {inverse.delta: 0.5}  # overrides of every run, by parameter name
    story_heights: [1.0, 1.0, 1.0]    # m, for the drift ratios
    criteria: [J_peak_accel, ...]     # what summary.md and the figures show (default: all;
                                      # the tables always have every criterion)
    tradeoff: [J_rms_drift, J_rms_accel]  # a figure and a table of one against the other
    out: out/study                    # default output folder

Numbers are YAML's: write ``3000.0`` or ``3.0e+3``, since PyYAML reads ``3.0e3`` as a string
(the error then names the parameter).

A study makes records x amplitudes x dampers x variants x seeds x strategies runs, plus the
uncontrolled run each of them is normalised by (one per distinct plant and record: the
controllers' parameters, sensor noise and voltage faults cannot change an uncontrolled
structure, so the variants that change only those share it). Any departure from this raises
one ConfigError naming the key and the rule.
"""

from dataclasses import dataclass
import hashlib
import json
import math
import os

import yaml

from mr_adaptive_control import __version__, builders, params, scenario, strategies
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.study.criteria import criterion_names
from mr_adaptive_control.study.records import load_records

STUDY_KEYS = ('title', 'records', 'time_scale', 'delay', 'control_start', 'duration',
              'amplitudes', 'strategies', 'dampers', 'variants', 'seeds', 'parameters',
              'story_heights', 'criteria', 'tradeoff', 'out')
#: Keys a variant may change besides parameters (as ``mrac simulate``'s options), and the
#: strategies it is run with (default: all of the study's).
VARIANT_KEYS = ('damper', 'structure_error', 'noise', 'voltage_delay', 'voltage_drop',
                'strategies')
#: The strategy every run is normalised by.
REFERENCE = 'none'
#: The parameters an uncontrolled run depends on: the plant's, without its sensor noise and
#: voltage faults.
PLANT_PARAMETERS = frozenset(name for name in params.NODES['plant']
                             if not name.startswith(('noise.', 'fault.')))


@dataclass(frozen=True)
class RunSpec:
    """One run: where it sits in the study, and everything needed to compute it anywhere."""

    index: int
    key: str
    record: str
    amplitude: float
    damper: str
    variant: str
    seed: int
    strategy: str
    values: dict
    noise: float
    duration: float
    dt: float
    reference: str

    def labels(self):
        """Return the run's place in the study, as table columns."""
        return {'key': self.key, 'index': self.index, 'record': self.record,
                'amplitude': self.amplitude, 'damper': self.damper, 'variant': self.variant,
                'seed': self.seed, 'strategy': self.strategy, 'noise': self.noise,
                'duration': self.duration, 'reference': self.reference}


def run_key(strategy, values, noise, record_digest, duration, dt):
    """Return a run's key: a hash of its full parameter set and the package version."""
    text = json.dumps({'version': __version__, 'strategy': strategy, 'values': values,
                       'noise': noise, 'record': record_digest, 'duration': duration,
                       'dt': dt}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


@dataclass
class Study:
    """A checked study file: its records and axes; :meth:`runs` lists its runs."""

    title: str
    records: list
    amplitudes: list
    strategies: list
    dampers: list
    variants: dict
    seeds: list
    parameters: dict
    delay: float
    control_start: float
    duration: float
    story_heights: list
    criteria: list
    tradeoff: list
    out: str

    def runs(self):
        """
        Return the RunSpecs, in a fixed order.

        For each record, amplitude, damper, variant and seed: its uncontrolled reference
        (once per distinct one), then each strategy's run.
        """
        specs, keys = [], set()
        for record in self.records:
            for amplitude in self.amplitudes:
                for damper in self.dampers:
                    for variant, changes in self.variants.items():
                        for seed in self.seeds:
                            group = self._group(record, amplitude, damper, variant, changes,
                                                seed, len(specs))
                            for spec in group:
                                if spec.key not in keys:
                                    keys.add(spec.key)
                                    specs.append(spec)
        return [RunSpec(**{**vars(s), 'index': i}) for i, s in enumerate(specs)]

    def _group(self, record, amplitude, damper, variant, changes, seed, index):
        options = {k: v for k, v in changes.items() if k in VARIANT_KEYS}
        overrides = scenario.scenario_overrides(
            damper=options.get('damper', damper),
            excitation=record.source,
            scale=amplitude, time_scale=record.time_scale, delay=self.delay,
            control_start=self.control_start,
            structure_error=options.get('structure_error', 0.0), seed=seed,
            voltage_delay=options.get('voltage_delay', 0),
            voltage_drop=options.get('voltage_drop', 0.0))
        overrides.update(self.parameters)
        overrides.update({k: v for k, v in changes.items() if k not in VARIANT_KEYS})
        where = f'variants.{variant}' if changes else 'parameters'
        chosen = changes.get('strategies', self.strategies)
        try:
            values = {s: strategies.scenario_values(s, **overrides)
                      for s in [REFERENCE] + chosen}
        except ConfigError as exc:
            raise ConfigError(f'{where}: {exc}') from None
        dt = 1.0 / values[REFERENCE]['rate_hz']
        duration = self.duration or self._default_duration(values[REFERENCE], record, dt)
        noise = float(options.get('noise', 0.0))
        # The uncontrolled run is the plant's alone: the controllers' parameters, sensor
        # noise and voltage faults cannot move it, so the variants that change only those
        # share one reference.
        defaults = strategies.default_values()
        quiet = {k: v if k in PLANT_PARAMETERS else defaults[k]
                 for k, v in values[REFERENCE].items()}
        reference = run_key(REFERENCE, quiet, 0.0, record.digest, duration, dt)
        labels = {'record': record.name, 'amplitude': float(amplitude),
                  'damper': overrides['damper.model'], 'variant': variant, 'seed': seed,
                  'duration': duration, 'dt': dt, 'reference': reference}
        group = [RunSpec(index=index, key=reference, strategy=REFERENCE, values=quiet,
                         noise=0.0, **labels)]
        for strategy in chosen:
            key = run_key(strategy, values[strategy], noise, record.digest, duration, dt)
            group.append(RunSpec(index=index, key=key, strategy=strategy,
                                 values=values[strategy], noise=noise, **labels))
        return group

    @staticmethod
    def _default_duration(values, record, dt):
        played = builders.ground_motion(values, record.motion)
        return float(math.floor(float(played.time[-1]) + 1.0))

    def record_of(self, name):
        """Return the Record named ``name``."""
        return next(r for r in self.records if r.name == name)


def study_path(name):
    """
    Return the path of the study file ``name``: a file, or a shipped study's name.

    The shipped studies are ``config/studies/<name>.yaml``: installed in the package's share
    directory, or in the source tree beside the package.
    """
    if os.path.exists(name) or name.endswith(('.yaml', '.yml')) or os.sep in name:
        return name
    folders = [os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                            os.pardir, 'config', 'studies')]
    try:
        # here, not at the top: the ament index is there only in a ROS install
        from ament_index_python.packages import get_package_share_directory
        folders.insert(0, os.path.join(get_package_share_directory('mr_adaptive_control'),
                                       'config', 'studies'))
    except (ImportError, LookupError, ValueError, OSError):
        pass
    for folder in folders:
        path = os.path.join(folder, name + '.yaml')
        if os.path.isfile(path):
            return os.path.normpath(path)
    raise ConfigError(f'{name}: no such study file, and no shipped study of that name '
                      f'(config/studies/*.yaml)')


def load_study(name):
    """Read and check the study file ``name`` (a path or a shipped study's name)."""
    path = study_path(name)
    try:
        with open(path) as handle:
            data = yaml.safe_load(handle)
    except OSError as exc:
        raise ConfigError(f'{path}: {exc.strerror or exc}') from None
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not YAML: {str(exc).splitlines()[0]}') from None
    try:
        return parse_study(data, os.path.dirname(os.path.abspath(path)),
                           os.path.splitext(os.path.basename(path))[0])
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from None


def parse_study(data, base_dir, default_title):
    """Return the Study of a parsed study file (relative paths from ``base_dir``)."""
    if not isinstance(data, dict):
        raise ConfigError('a study file is a mapping of the keys ' + ', '.join(STUDY_KEYS))
    unknown = sorted(set(data) - set(STUDY_KEYS))
    if unknown:
        raise ConfigError(f'{unknown[0]}: unknown key (use {", ".join(STUDY_KEYS)})')
    if 'records' not in data:
        raise ConfigError('records: missing (a list of records)')
    time_scale = _number(data, 'time_scale', 1.0, 'a number > 0', lambda v: v > 0.0)
    study = Study(
        title=str(data.get('title', default_title)),
        records=load_records(data['records'], time_scale, base_dir),
        amplitudes=_numbers(data, 'amplitudes', [1.0], 'a number > 0', lambda v: v > 0.0),
        strategies=_names(data, 'strategies', ['adaptive'], strategies.STRATEGIES),
        dampers=_names(data, 'dampers', ['seed'], params.DAMPER_MODELS),
        variants=_variants(data.get('variants', {'nominal': {}})),
        seeds=_numbers(data, 'seeds', [0], 'an integer >= 0',
                       lambda v: isinstance(v, int) and v >= 0),
        parameters=_parameters(data.get('parameters', {}), 'parameters'),
        delay=_number(data, 'delay', scenario.DEFAULT_CONTROL_START, 'a number >= 0 (s)',
                      lambda v: v >= 0.0),
        control_start=_number(data, 'control_start', scenario.DEFAULT_CONTROL_START,
                              'a number >= 0 (s)', lambda v: v >= 0.0),
        duration=_number(data, 'duration', 0.0, 'a number > 0 (s), or absent for each '
                         "record's length + 1 s", lambda v: v > 0.0 or v == 0.0 and
                         'duration' not in data),
        story_heights=_numbers(data, 'story_heights', [1.0, 1.0, 1.0], 'a height > 0 (m)',
                               lambda v: v > 0.0, unique=False),
        criteria=[], tradeoff=None,
        out=str(data.get('out', os.path.join('out', default_title))))
    floors = len(study.story_heights)
    study.criteria = _names(data, 'criteria', criterion_names(floors), criterion_names(floors))
    if 'tradeoff' in data:
        study.tradeoff = _names(data, 'tradeoff', None, criterion_names(floors))
        if len(study.tradeoff) != 2:
            raise ConfigError(f'tradeoff: must be two criteria (x, y), got {study.tradeoff!r}')
    for name, changes in study.variants.items():
        unknown = [s for s in changes.get('strategies', ()) if s not in study.strategies]
        if unknown:
            raise ConfigError(f'variants.{name}.strategies: {unknown[0]!r} is not one of the '
                              f"study's strategies ({', '.join(study.strategies)})")
    return study


def _is_number(value):
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and math.isfinite(value))


def _number(data, key, default, rule, ok):
    value = data.get(key, default)
    if value is None:
        value = default
    if not _is_number(value) or not ok(value):
        raise ConfigError(f'{key}: must be {rule}, got {value!r}')
    return float(value)


def _numbers(data, key, default, rule, ok, unique=True):
    values = data.get(key, default)
    if not isinstance(values, list) or not values:
        raise ConfigError(f'{key}: must be a non-empty list, got {values!r}')
    for i, value in enumerate(values):
        if not _is_number(value) or not ok(value):
            raise ConfigError(f'{key}[{i}]: must be {rule}, got {value!r}')
    if unique and len(set(values)) != len(values):
        raise ConfigError(f'{key}: a value is given twice')
    return list(values)


def _names(data, key, default, allowed):
    values = data.get(key, default)
    if not isinstance(values, list) or not values:
        raise ConfigError(f'{key}: must be a non-empty list, got {values!r}')
    for i, value in enumerate(values):
        if value not in allowed or value == REFERENCE and key == 'strategies':
            choices = [a for a in allowed if not (key == 'strategies' and a == REFERENCE)]
            raise ConfigError(f'{key}[{i}]: must be one of {", ".join(choices)}, '
                              f'got {value!r}')
    if len(set(values)) != len(values):
        raise ConfigError(f'{key}: a value is given twice')
    return list(values)


def _parameters(values, where):
    if not isinstance(values, dict):
        raise ConfigError(f'{where}: must be a mapping of parameter names to values')
    unknown = sorted(set(values) - set(params.PARAMETERS))
    if unknown:
        keys = f'a variant key ({", ".join(VARIANT_KEYS)}) or ' if where != 'parameters' else ''
        raise ConfigError(f'{where}.{unknown[0]}: not {keys}a parameter name (mrac params '
                          'lists them)')
    try:
        return params.validate(values)
    except ConfigError as exc:
        raise ConfigError(f'{where}: {exc}') from None


def _variants(variants):
    if not isinstance(variants, dict) or not variants:
        raise ConfigError('variants: must be a mapping of variant names to changes')
    checked = {}
    for name, changes in variants.items():
        where = f'variants.{name}'
        changes = {} if changes is None else changes
        if not isinstance(changes, dict):
            raise ConfigError(f'{where}: must be a mapping of changes, got {changes!r}')
        options = {k: v for k, v in changes.items() if k in VARIANT_KEYS}
        for key, value in options.items():
            _check_option(f'{where}.{key}', key, value)
        checked[str(name)] = {**options, **_parameters(
            {k: v for k, v in changes.items() if k not in VARIANT_KEYS}, where)}
    return checked


def _check_option(where, key, value):
    rules = {'damper': (lambda v: v in params.DAMPER_MODELS,
                        'one of ' + ', '.join(params.DAMPER_MODELS)),
             'structure_error': (lambda v: _is_number(v) and v > -1.0, 'a number > -1'),
             'noise': (lambda v: _is_number(v) and 0.0 <= v < 1.0, 'a number in [0, 1)'),
             'voltage_delay': (lambda v: isinstance(v, int) and not isinstance(v, bool)
                               and v >= 0, 'an integer >= 0'),
             'voltage_drop': (lambda v: _is_number(v) and 0.0 <= v <= 1.0,
                              'a number in [0, 1]'),
             'strategies': (lambda v: isinstance(v, list) and bool(v),
                            "a non-empty list of the study's strategies")}
    ok, rule = rules[key]
    if not ok(value):
        raise ConfigError(f'{where}: must be {rule}, got {value!r}')
