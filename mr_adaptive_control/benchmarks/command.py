"""
``mrac bench``: the offline part, the study rows, then the node-graph part; results as JSON.

Every figure is measured in this run, beside a floor measured in the same run (see
:mod:`.offline`, :mod:`.study` and :mod:`.graph`). ``--series N``, ``--startup N`` and
``--study`` run only their rows (:func:`.graph.series`, :mod:`.startup`, :mod:`.study`).
The host's settings are changed only with ``--tune-host``.
"""

import json
import os
import time

from mr_adaptive_control.benchmarks import graph, offline, startup, study

#: Wall seconds the whole ``mrac bench`` may take (under 5 minutes), with a margin for
#: start-up and the last row's overrun.
TOTAL_BUDGET_S = 280.0


def main(args):
    """Run the benchmarks ``args`` (of ``mrac bench``) ask for, print the tables, write JSON."""
    if args.series is not None:
        return _series(args)
    if args.startup is not None:
        return _startup(args)
    if args.study:
        results = {'cores': os.cpu_count()}
        study.study_rows(results, 20 if args.quick else 150)
        return _write(results, args.output)
    begin = time.monotonic()
    seconds = 3.0 if args.quick else 30.0
    results = {'cores': os.cpu_count(), 'simulated_seconds': seconds}
    offline.offline_rows(results, seconds, 2000 if args.quick else 20000)
    study.study_rows(results, 10 if args.quick else 60)
    # the whole run stays under 5 minutes: the graph part gets what the offline part left
    budget = None if args.quick else max(60.0, TOTAL_BUDGET_S - (time.monotonic() - begin))
    results['graph'] = graph.run(quick=args.quick, budget_s=budget, tune_host=args.tune_host)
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
    """``mrac bench --startup N``: start-up and discovery times (see :mod:`.startup`)."""
    if args.startup < 1:
        print('mrac bench: --startup needs a count of at least 1')
        return 2
    return _write(startup.run(args.startup), args.output)


def _series(args):
    """``mrac bench --series N``: the four-process row N times (see :func:`.graph.series`)."""
    if args.series < 1:
        print('mrac bench: --series needs a count of at least 1')
        return 2
    try:
        results = graph.series(args.series, 2.0 if args.quick else 10.0,
                               tune_host=args.tune_host, variants=not args.quick)
    except RuntimeError as exc:
        print(f'mrac bench: {exc}')
        return 2
    return _write(results, args.output)
