"""
The example bags shipped in ``bags/``: how they are made (``make bags``) and how to check them.

Design note: ``regenerate(out)`` (``mrac bags regenerate``) writes three bags:

- ``el-centro-adaptive`` and ``el-centro-lqg``: the paper's El Centro scenario (x5 speed, 1 s of
  zeros, control from 1 s, paper-model damper) with the fully adaptive controller and with LQG +
  inverse, ``SECONDS`` simulated seconds each, recorded through the real node graph (the
  harness's lockstep graph with an in-process ``RecorderNode``: every contract topic, log time =
  simulated time), or from the offline runner (``graph=False``, ``bag.offline.write_run_bag``;
  the same bytes for the same samples, without /diagnostics);
- ``section-3c-identification``: the identification experiment of section III.C (figs 3-4):
  the paper-model damper driven by a prescribed stroke rate = the El Centro NS ground velocity
  (detrended) and a random voltage held for 50 ms, with the adaptive identifier on its force, as
  ``/structure/state`` (one entry, ``damper_stroke``), ``/damper/force``,
  ``/damper/applied_voltage``, ``/damper/voltage``, ``/damper/estimate`` and ``/clock``, built
  from core objects (no graph), so ``mrac identify`` reproduces it.

``compare(shipped, fresh)`` decodes both bags (rosbags) and returns the differences beyond
``series.SAME_RESULT`` (of each signal's peak over the run, ``series.peak_scaled_difference``)
as lines, [] when they match:
``test/test_shipped_bags.py`` regenerates into a temporary directory and fails with the lines
and the command to rerun when the numerics changed. ``/diagnostics`` (published on a
wall-clock period) and ``/clock`` (publishing period) are not compared.
"""

import json
import os
import shutil
import tempfile

import numpy as np
import rclpy
from rclpy.parameter import Parameter

from mr_adaptive_control import __version__, builders, harness, params, strategies
from mr_adaptive_control import topics as contract
from mr_adaptive_control.bag.offline import _Cdr, STROKE_NAME, VOLTAGE_NAME, write_run_bag
from mr_adaptive_control.bag.reader import open_bag
from mr_adaptive_control.bag.series import peak_scaled_difference, read_series, SAME_RESULT
from mr_adaptive_control.bag.writer import BagWriter
from mr_adaptive_control.core.dampers import PaperDamper
from mr_adaptive_control.core.ground_motion import el_centro
from mr_adaptive_control.core.identifier import ESTIMATE_FIELDS
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.nodes.recorder import RecorderNode
from mr_adaptive_control.scenario import EL_CENTRO, run_scenario

#: Simulated seconds of the closed-loop bags.
SECONDS = 3.0
#: Seconds of the section III.C experiment.
SECTION_3C_SECONDS = 6.0
CLOSED_LOOP = (('el-centro-adaptive', 'adaptive'), ('el-centro-lqg', 'lqg'))
SECTION_3C = 'section-3c-identification'
NAMES = tuple(name for name, _ in CLOSED_LOOP) + (SECTION_3C,)
#: The command that rewrites the shipped bags (printed by the test on a mismatch).
COMMAND = '.venv/bin/python -m mr_adaptive_control bags regenerate'
_SKIP = ('/diagnostics', '/clock')


def default_dir():
    """Return ``bags/`` of the repository this module is in, else ``./bags``."""
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if os.path.isfile(os.path.join(repo, 'package.xml')) and os.path.isdir(
            os.path.join(repo, 'bags')):
        return os.path.join(repo, 'bags')
    return os.path.abspath('bags')


def _replace(source, target):
    """Move bag directory ``source`` to ``target`` (same base name), replacing a bag there."""
    if os.path.isdir(target):
        shutil.rmtree(target)
    shutil.move(source, target)


def closed_loop_bag(strategy, work, name, graph=True):
    """Record the El Centro run of ``strategy`` as bag ``work/name``; return its path."""
    values = strategies.scenario_values(strategy, **EL_CENTRO)
    values['duration'] = SECONDS
    path = os.path.join(work, name)
    if not graph:
        _, result, _ = run_scenario(strategy, dict(EL_CENTRO), SECONDS)
        return write_run_bag(result, values, strategy, work, name=name,
                             scenario='el-centro-x5')
    nodes, node_params = strategies.graph(strategy, values)
    with harness.Graph(nodes, params=values, node_params=node_params, collect=[]) as graph:
        overrides = [Parameter('use_sim_time', value=True),
                     Parameter('scenario', value='el-centro-x5'),
                     Parameter('run_parameters', value=json.dumps(values, default=list))]
        rclpy.logging.set_logger_level('shipped_bag_recorder', rclpy.logging.LoggingSeverity.WARN)
        recorder = RecorderNode(
            'shipped_bag_recorder', out=path, context=graph.context,
            custom_data={'strategy': strategy,
                         'source': 'node graph (harness lockstep graph, RecorderNode)'},
            parameter_overrides=overrides, use_global_arguments=False,
            start_parameter_services=False)
        graph.add_node('shipped_bag_recorder', recorder)
        graph.run(timeout=120.0 + 30.0 * SECONDS)
        graph.spin(0.2)
        recorder.close()
    return path


def section_3c_inputs(dt=1e-3, seconds=SECTION_3C_SECONDS):
    """Return (t, stroke rate, voltage) of the section III.C experiment."""
    record = el_centro()
    t = np.arange(0.0, seconds, dt)
    velocity = np.interp(t, record.time[1:], np.cumsum(record.acceleration[1:]) * record.dt)
    velocity -= np.linspace(0.0, velocity[-1], velocity.size)      # no drift of the stroke
    voltage = np.repeat(np.random.default_rng(1).uniform(0.0, 2.25, t.size // 50 + 1),
                        50)[:t.size]
    return t, velocity, voltage


def section_3c_bag(out, name=SECTION_3C, dt=1e-3, seconds=SECTION_3C_SECONDS, substeps=10):
    """Write the section III.C identification experiment as a bag; return its path."""
    t, velocity, voltage = section_3c_inputs(dt, seconds)
    values = params.defaults(params.NODES['damper_identifier'])
    values.update({'rate_hz': 1.0 / dt, 'damper.model': 'seed'})
    identifier = builders.build_identifier(values, dt)
    damper = PaperDamper()
    z = damper.initial_state()
    stroke = 0.0
    dt_ns = int(round(dt * 1e9))
    cdr = _Cdr()
    data = {'mr_adaptive_control.version': __version__, 'scenario': 'section-3c',
            'strategy': 'identification',
            'source': 'core objects: PaperDamper with a prescribed stroke rate (El Centro NS'
                      ' ground velocity) and random voltage, AdaptiveIdentifier',
            'run_parameters': json.dumps(values)}
    topics = ('/clock', '/structure/state', '/damper/force', '/damper/applied_voltage',
              '/damper/voltage', '/damper/estimate')
    path = os.path.join(os.fspath(out), name)
    with BagWriter(path, custom_data=data) as writer:
        for topic in topics:
            writer.add_topic(topic, contract.BY_NAME[topic].type, [contract.BY_NAME[topic].qos])
        for k in range(velocity.size - 1):
            ns = k * dt_ns
            applied = voltage[k - 1] if k else 0.0
            force, _ = damper.force(z, 0.0, velocity[k], applied)
            meas = Measurement(t=k * dt, x=np.zeros(1), xd=np.zeros(1), abs_acc=np.zeros(1),
                               ground_acc=0.0, force=force, stroke=stroke,
                               stroke_rate=velocity[k], voltage=applied)
            estimate = identifier.update(meas)
            writer.write('/clock', cdr.clock(ns), ns)
            writer.write('/structure/state', cdr.joint_state(
                ns, [STROKE_NAME], [stroke], [velocity[k]], 'ground'), ns)
            writer.write('/damper/force', cdr.wrench(ns, force), ns)
            writer.write('/damper/applied_voltage',
                         cdr.joint_state(ns, [VOLTAGE_NAME], [applied]), ns)
            writer.write('/damper/voltage', cdr.joint_state(ns, [VOLTAGE_NAME], [voltage[k]]),
                         ns)
            writer.write('/damper/estimate', cdr.joint_state(
                ns, list(ESTIMATE_FIELDS), estimate.as_vector()), ns)
            z = damper.advance(z, velocity[k], velocity[k + 1], voltage[k], dt, substeps)
            stroke += 0.5 * (velocity[k] + velocity[k + 1]) * dt
    return writer.path


def regenerate(out=None, graph=True, say=None):
    """Write the shipped bags into ``out`` (default :func:`default_dir`); return their paths."""
    out = os.path.abspath(out or default_dir())
    os.makedirs(out, exist_ok=True)
    paths = []
    with tempfile.TemporaryDirectory(dir=out, prefix='.regenerate-') as work:
        for name, strategy in CLOSED_LOOP:
            if say:
                say(f'{name}: {strategy}, El Centro x5, {SECONDS:g} s, via the '
                    + ('node graph (lockstep, recorder)' if graph else 'offline runner'))
            source = closed_loop_bag(strategy, work, name, graph=graph)
            target = os.path.join(out, name)
            _replace(source, target)
            paths.append(target)
        if say:
            say(f'{SECTION_3C}: section III.C identification experiment, '
                f'{SECTION_3C_SECONDS:g} s')
        source = section_3c_bag(work)
        target = os.path.join(out, SECTION_3C)
        _replace(source, target)
        paths.append(target)
    return paths


def _decoded(path):
    """Return {topic: Series} of every compared topic of a bag."""
    bag = open_bag(path)
    return read_series(bag, [t for t in bag.topics if t not in _SKIP])


def compare(shipped, fresh, tolerance=SAME_RESULT):
    """Return lines describing where bag ``fresh`` differs from ``shipped`` ([] if nowhere)."""
    old, new = _decoded(shipped), _decoded(fresh)
    problems = []
    for topic in sorted(set(old) | set(new)):
        if topic not in old or topic not in new:
            problems.append(f'{topic}: only in the {"fresh" if topic in new else "shipped"} bag')
            continue
        a, b = old[topic], new[topic]
        if len(a) != len(b) or not np.array_equal(a.ns, b.ns):
            problems.append(f'{topic}: {len(a)} messages shipped, {len(b)} now (or other stamps)')
            continue
        if a.names != b.names:
            problems.append(f'{topic}: names {a.names} shipped, {b.names} now')
            continue
        for field in ('position', 'velocity', 'value'):
            x, y = getattr(a, field), getattr(b, field)
            if x is None or y is None or x.size == 0:
                continue
            if x.shape != y.shape:
                problems.append(f'{topic} {field}: shape {x.shape} shipped, {y.shape} now')
                continue
            if not np.array_equal(np.isfinite(x), np.isfinite(y)):
                problems.append(f'{topic} {field}: non-finite values differ')
            scaled = peak_scaled_difference(x, y)
            worst = int(np.argmax(scaled))
            if scaled[worst] > tolerance:
                name = a.names[worst] if field != 'value' and worst < len(a.names) else field
                problems.append(f'{topic} {field} {name}: max difference {scaled[worst]:.3g}'
                                ' of its peak')
    return problems
