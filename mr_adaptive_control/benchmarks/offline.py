"""
The offline part of ``mrac bench``: simulated seconds per wall second and per-update costs.

Each loop's speed stands beside a floor measured in the same run: the bare structure step
(exact ZOH matrix-vector product, numpy). The offline loops run through
``core.runner.run``, i.e. its compiled loop; the per-update costs are those of the classes'
``update`` (what a node calls), each on samples it has not seen before.
"""

import dataclasses
import time

import numpy as np

from mr_adaptive_control import strategies
from mr_adaptive_control.core.runner import run
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.structure import ShearBuilding
from mr_adaptive_control.scenario import EL_CENTRO


def _timed(func, repeat):
    """Best wall time of ``repeat`` calls of func (seconds)."""
    best = float('inf')
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        best = min(best, time.perf_counter() - start)
    return best


def structure_floor(seconds, dt=1e-3):
    """Return simulated s per wall s of the bare structure step (numpy) at ``dt``."""
    ad, bd = ShearBuilding().discretise(dt)
    s = np.zeros(ad.shape[0])
    u = np.array([0.0, 1.0])
    steps = int(seconds / dt)

    def loop():
        nonlocal s
        for _ in range(steps):
            s = ad @ s + bd @ u
    return seconds / _timed(loop, 3)


def offline_speed(strategy, damper, seconds):
    """Return simulated s per wall s of the offline loop of ``strategy`` with ``damper``."""
    values = strategies.scenario_values(strategy, **EL_CENTRO, **{'damper.model': damper})
    plant, controller = strategies.build(strategy, values, 1e-3)
    run(plant, controller, 0.05)                      # compile/warm up
    return seconds / _timed(lambda: run(plant, controller, seconds), 3)


def update_costs(samples):
    """Microseconds per update of each algorithm on a realistic sample stream."""
    values = strategies.scenario_values('adaptive')
    plant, loop = strategies.build('adaptive', values, 1e-3)
    _, lqg_loop = strategies.build('lqg', values, 1e-3)
    rng = np.random.default_rng(0)
    stream = [Measurement(t=k * 1e-3, x=rng.normal(0, 1e-3, 3), xd=rng.normal(0, 0.05, 3),
                          abs_acc=rng.normal(0, 1, 3), ground_acc=float(rng.normal(0, 1)),
                          force=float(rng.normal(0, 300)), stroke=0.0,
                          stroke_rate=float(rng.normal(0, 0.05)),
                          voltage=float(rng.uniform(0, 2.25))) for k in range(samples)]
    estimate = loop.identifier.update(stream[0])
    parts = {
        'identifier (8)-(13)': lambda m: loop.identifier.update(m),
        'reference controller (18)-(26)': lambda m: loop.force_law.update(m),
        'inverse controller (14)': lambda m: loop.inverse.update(100.0, m, estimate),
        'LQG force law': lambda m: lqg_loop.force_law.update(m),
        'fully adaptive loop': lambda m: loop.update(m),
    }
    out = {}
    for name, func in parts.items():
        best = float('inf')
        for _ in range(3):
            # fresh samples: a Measurement keeps its sample vector once made
            fresh = [dataclasses.replace(m) for m in stream]
            start = time.perf_counter()
            for m in fresh:
                func(m)
            best = min(best, time.perf_counter() - start)
        out[name] = best / samples * 1e6
    return out


def offline_rows(results, seconds, samples, out=print):
    """Measure the offline loops and per-update costs into ``results``; print two tables."""
    floor = structure_floor(seconds)
    results['floor_bare_structure_step'] = floor
    rows = [('bare numpy structure step (floor)', floor, 1.0)]
    for damper in ('seed', 'bouc-wen', 'spencer'):
        speed = offline_speed('passive-off', damper, seconds)
        results[f'offline_passive_{damper}'] = speed
        rows.append((f'offline loop, passive-off, {damper} damper', speed, speed / floor))
    for strategy in ('adaptive', 'lqg', 'clipped-optimal'):
        speed = offline_speed(strategy, 'seed', seconds)
        results[f'offline_{strategy}_seed'] = speed
        rows.append((f'offline loop, {strategy}, seed damper', speed, speed / floor))
    out(f'mrac bench: {results["cores"]} cores, {seconds:g} s of El Centro x5 at 1 kHz')
    out('| what | simulated s per wall s | ratio to floor |')
    out('|---|---|---|')
    for name, speed, ratio in rows:
        out(f'| {name} | {speed:.1f} | {ratio:.3f} |')
    costs = update_costs(samples)
    results['update_cost_us'] = costs
    out('| update | microseconds per sample |')
    out('|---|---|')
    for name, micro in costs.items():
        out(f'| {name} | {micro:.1f} |')
