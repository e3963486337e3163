"""
``mrac bench``: simulated seconds per wall second and per-update costs, one table.

Every figure is measured in this run, beside a floor measured in the same run: the bare
structure step (exact ZOH matrix-vector product, numpy) for the offline loops. The offline
loops run through ``core.runner.run``, i.e. its compiled loop; the per-update costs are those
of the classes' ``update`` (what a node calls), each on samples it has not seen before. The
results also go to ``bench-results.json``. This is a benchmark, not a test: nothing here
asserts.
"""

import dataclasses
import json
import os
import time

import numpy as np

from mr_adaptive_control.core.signals import Measurement

#: Wall seconds the whole ``make bench`` may take (the issue: under 5 minutes), with a margin
#: for start-up and the last row's overrun.
TOTAL_BUDGET_S = 280.0


def _timed(func, repeat):
    """Best wall time of ``repeat`` calls of func (seconds)."""
    best = float('inf')
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        best = min(best, time.perf_counter() - start)
    return best


def _structure_floor(seconds, dt=1e-3):
    from mr_adaptive_control.core.structure import ShearBuilding
    ad, bd = ShearBuilding().discretise(dt)
    s = np.zeros(ad.shape[0])
    u = np.array([0.0, 1.0])
    steps = int(seconds / dt)

    def loop():
        nonlocal s
        for _ in range(steps):
            s = ad @ s + bd @ u
    return seconds / _timed(loop, 3)


def _offline(strategy, damper, seconds):
    from mr_adaptive_control import strategies
    from mr_adaptive_control.scenario import DEFAULT_CONTROL_START, DEFAULT_TIME_SCALE
    from mr_adaptive_control.core.runner import run
    values = strategies.scenario_values(strategy, **{
        'damper.model': damper, 'excitation.time_scale': DEFAULT_TIME_SCALE,
        'excitation.delay': DEFAULT_CONTROL_START, 'control_start': DEFAULT_CONTROL_START})
    plant, controller = strategies.build(strategy, values, 1e-3)
    run(plant, controller, 0.05)                      # compile/warm up
    return seconds / _timed(lambda: run(plant, controller, seconds), 3)


def _update_costs(samples):
    """Microseconds per update of each algorithm on a realistic sample stream."""
    from mr_adaptive_control import strategies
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


def main(args):
    """Run the benchmarks, print one table, write JSON."""
    if args.series is not None:
        return _series(args)
    if args.startup is not None:
        return _startup(args)
    begin = time.monotonic()
    seconds = 3.0 if args.quick else 30.0
    results = {'cores': os.cpu_count(), 'simulated_seconds': seconds}
    floor = _structure_floor(seconds)
    results['floor_bare_structure_step'] = floor
    rows = [('bare numpy structure step (floor)', floor, 1.0)]
    for damper in ('seed', 'bouc-wen', 'spencer'):
        speed = _offline('passive-off', damper, seconds)
        results[f'offline_passive_{damper}'] = speed
        rows.append((f'offline loop, passive-off, {damper} damper', speed, speed / floor))
    for strategy in ('adaptive', 'lqg', 'clipped-optimal'):
        speed = _offline(strategy, 'seed', seconds)
        results[f'offline_{strategy}_seed'] = speed
        rows.append((f'offline loop, {strategy}, seed damper', speed, speed / floor))
    print(f'mrac bench: {results["cores"]} cores, {seconds:g} s of El Centro x5 at 1 kHz')
    print('| what | simulated s per wall s | ratio to floor |')
    print('|---|---|---|')
    for name, speed, ratio in rows:
        print(f'| {name} | {speed:.1f} | {ratio:.3f} |')
    costs = _update_costs(2000 if args.quick else 20000)
    results['update_cost_us'] = costs
    print('| update | microseconds per sample |')
    print('|---|---|')
    for name, micro in costs.items():
        print(f'| {name} | {micro:.1f} |')
    from mr_adaptive_control import bench_graph
    # the whole run stays under 5 minutes: the graph part gets what the offline part left
    budget = None if args.quick else max(60.0, TOTAL_BUDGET_S - (time.monotonic() - begin))
    results['graph'] = bench_graph.run(quick=args.quick, budget_s=budget)
    results['wall_s'] = time.monotonic() - begin
    print(f'whole run: {results["wall_s"]:.0f} s wall on {results["cores"]} cores')
    return _write(results, args.output)


def _write(results, path):
    """Write ``results`` as JSON to ``path``, say so; return exit code 0."""
    with open(path, 'w') as handle:
        json.dump(results, handle, indent=2)
    print(f'written: {path}')
    return 0


def _startup(args):
    """``mrac bench --startup N``: start-up and discovery times (see bench_startup)."""
    from mr_adaptive_control import bench_startup
    if args.startup < 1:
        print('mrac bench: --startup needs a count of at least 1')
        return 2
    return _write(bench_startup.run(args.startup), args.output)


def _series(args):
    """``mrac bench --series N``: the four-process row N times (see bench_graph.series)."""
    from mr_adaptive_control import bench_graph
    if args.series < 1:
        print('mrac bench: --series needs a count of at least 1')
        return 2
    try:
        results = bench_graph.series(args.series, 2.0 if args.quick else 10.0)
    except RuntimeError as exc:
        print(f'mrac bench: {exc}')
        return 2
    return _write(results, args.output)
