"""
The node graph part of ``mrac bench``: lockstep speed, real time at 1/2/5 kHz, recorder.

Every figure comes with a floor measured in the same run where one exists (see
:mod:`.floors`, :mod:`.recorder`). Real time runs the fully adaptive graph at 1 kHz, then at
2 kHz and 5 kHz (shorter rows, so that the whole ``mrac bench`` fits its time budget),
composed and as four processes (skipped with the reason when the package is not built); the
highest rate meeting each goal of :data:`~.figures.GOALS` is reported. The real-time rows
run under SCHED_FIFO: ``MRAC_RT_PRIORITY`` if set (0: none), else priority 50 when root;
this process switches to it for those rows only and the children get it through the
environment; one row without it (1 kHz, four processes) shows what it buys. The recorder
process is measured under it and without it; the publishers feeding it never run under it.
The guest's halt polling is changed only with ``tune_host`` (``mrac bench --tune-host``);
otherwise the rows run under the machine's setting and the output says what the flag would
change.

Bounded: every loop has a wall-clock end, every child process is ended by PID, and rows that
would not fit the time budget are skipped with that reason in the table.
"""

import os
import shutil
import sys
import tempfile
import time

import rclpy.logging

from mr_adaptive_control.benchmarks import children, floors, host, lockstep, real_time
from mr_adaptive_control.benchmarks import recorder, tables
from mr_adaptive_control.benchmarks.figures import GOALS, meets, RATE_HZ, SETTLE_S
from mr_adaptive_control.benchmarks.real_time import CONTROLLERS, RATES_HZ
from mr_adaptive_control.benchmarks.real_time import SEPARATE_PROCESSES, VARIANTS


class Budget:
    """The wall-clock budget of the run: rows that would not fit are skipped."""

    def __init__(self, seconds):
        self.start = time.monotonic()
        self.end = self.start + seconds

    def left(self):
        """Return the seconds left."""
        return self.end - time.monotonic()

    def allows(self, estimate, reserve=0.0):
        """Return whether ``estimate`` s fit, keeping ``reserve`` s for later rows."""
        return self.left() - reserve >= estimate


def _quiet(names):
    """Show only FATAL from the in-process loggers ``names`` (the table stays readable)."""
    for name in names:
        rclpy.logging.set_logger_level(name, rclpy.logging.LoggingSeverity.FATAL)


def _durations(quick):
    """Return the measured seconds of each row kind."""
    if quick:
        return {'main': 3.0, 'floor': 2.0, 'fast': 2.0, 'fastest': 2.0, 'fast_floor': 1.0,
                'other': 2.0,
                'stage': 1.0, 'bag': 1.0, 'pingpong': 1.0, 'lockstep': 2.0, 'writer': 0.5}
    return {'main': 30.0, 'floor': 10.0, 'fast': 8.0, 'fastest': 5.0, 'fast_floor': 3.0,
            'other': 10.0,
            'stage': 3.0, 'bag': 5.0, 'pingpong': 2.0, 'lockstep': 5.0, 'writer': 1.0}


def run(quick=False, out=print, budget_s=None, tune_host=False):
    """
    Measure the graph figures; print the tables through ``out``; return the results dict.

    ``budget_s``: wall seconds this part may take (default 270, quick 120); rows that would
    not fit are skipped with the reason. ``tune_host``: set the guest's halt polling for the
    real-time rows (see :class:`~.host.HostTuning`).
    """
    budget = Budget(budget_s if budget_s is not None else (120.0 if quick else 270.0))
    d = _durations(quick)
    priority = host.rt_priority()
    prefix = children.install_prefix()
    tuning = host.HostTuning(tune_host)
    work = tempfile.mkdtemp(prefix='mrac-bench-')
    _quiet(['plant', 'recorder', 'harness_recorder'] + list(CONTROLLERS))
    results = {'cores': os.cpu_count(), 'rate_hz': RATE_HZ, 'rates_hz': list(RATES_HZ),
               'real_time_seconds': d['main'], 'rt_priority': priority or '',
               'fastdds_profile': os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', ''),
               'goals': {k: {'p99_ms': v[0], 'late_share': v[1]} for k, v in GOALS.items()},
               'host_tuned': tune_host}
    given = os.environ.get('MRAC_RT_PRIORITY')
    rt_text = 'SCHED_OTHER (not root, or MRAC_RT_PRIORITY=0)'
    if priority:
        rt_text = f'SCHED_FIFO priority {priority} (' + (
            f'MRAC_RT_PRIORITY={given})' if given else 'root, MRAC_RT_PRIORITY unset)')
    try:
        with tuning.idle_polling(host.halt_poll_ns()) as polled:
            results['guest_halt_poll'] = polled
            out(f'mrac bench, node graph: {results["cores"]} cores; real-time rows under '
                f'{rt_text}; guest halt polling {polled} (MRAC_HALT_POLL_NS); '
                f'FASTRTPS_DEFAULT_PROFILES_FILE={results["fastdds_profile"] or "unset"}')
            if not tune_host:
                out(tuning.note(host.halt_poll_ns()))
            lockstep.lockstep_rows(out, results, d['lockstep'], d['pingpong'])
            table = tables.RealTimeTable(out, results)
            out(f'real time, fully adaptive graph: {d["main"]:g} s at 1 kHz; {d["fast"]:g} s '
                f'at 2 kHz, {d["fastest"]:g} s at 5 kHz, the plain-rclpy floors '
                f'{d["floor"]:g} s at 1 kHz, {d["fast_floor"]:g} s above (shorter so that the '
                f'whole bench stays under 5 minutes); after {SETTLE_S:g} s of start-up, not '
                f'counted')
            table.header()
            # kept for the recorder rows: their estimated wall time
            reserve = 2 * (3 * (d['stage'] + 1.2) + 8) + d['bag'] + 5
            _real_time_rows(table, results, d, priority, prefix, work, budget, reserve,
                            tuning)
            tables.summary(out, results, RATES_HZ)
            recorder.recorder_rows(out, results, d, prefix, work, budget, priority)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    results['graph_wall_s'] = time.monotonic() - budget.start
    return results


def _real_time_rows(table, results, d, priority, prefix, work, budget, reserve, tuning):
    """Measure and print the real-time rows at each rate; the comparison rows last."""
    no_build = 'not built: run `make build` (needs install/mr_adaptive_control/lib/...)'
    for rate in RATES_HZ:
        tag = f'{rate / 1000:g} kHz'
        key = f'{rate / 1000:g}khz'
        seconds = {RATE_HZ: d['main'], RATES_HZ[-1]: d['fastest']}.get(rate, d['fast'])
        floor_s = d['floor'] if rate == RATE_HZ else d['fast_floor']
        for layout in ('composed', 'processes'):
            label = 'one process' if layout == 'composed' else 'four processes'
            graph_label = label if layout == 'composed' else (
                f'{label}, config/separate_processes.yaml')
            fkey, gkey = f'floor_pipeline_{layout}_{key}', f'real_time_{layout}_{key}'
            if layout == 'processes' and prefix is None:
                table.skip(gkey, f'{tag}, adaptive graph, {graph_label}', no_build)
                continue
            extra = 3.0 if layout == 'composed' else 10.0
            if not budget.allows(floor_s + seconds + 2 * extra, reserve):
                table.skip(gkey, f'{tag}, adaptive graph, {graph_label}',
                           f'the 5-minute budget ({budget.left():.0f} s left)')
                continue
            began = time.monotonic()
            with host.scheduling(priority) as policy:
                floor = floors.pipeline_floor(floor_s, rate, processes=layout == 'processes',
                                              priority=priority)
            floor['wall_s'] = time.monotonic() - began
            table.row(fkey, f'{tag}, plain-rclpy 4-hop pipeline, {label} (floor)', policy,
                      floor_s, floor)
            began = time.monotonic()
            try:
                with host.scheduling(priority) as policy:
                    if layout == 'composed':
                        graph = real_time.real_time_composed(seconds, rate)
                    else:
                        graph = real_time.real_time_processes(
                            seconds, prefix, rate, priority, work, *SEPARATE_PROCESSES)
            except RuntimeError as exc:
                table.skip(gkey, f'{tag}, adaptive graph, {graph_label}', str(exc))
                continue
            graph['wall_s'] = time.monotonic() - began
            table.row(gkey, f'{tag}, adaptive graph, {graph_label}', policy, seconds, graph,
                      floor, layout)
    comparisons = [
        ('1 kHz, adaptive graph, four processes, default transport: reliable, five sensor '
         'topics (comparison)', 'real_time_processes_1khz_default_transport', priority,
         ('reliable', False), None),
        ('1 kHz, adaptive graph, four processes, config/separate_processes.yaml, without '
         'guest halt polling (comparison)', 'real_time_processes_1khz_no_halt_poll', priority,
         SEPARATE_PROCESSES, 0)]
    if priority:
        comparisons.append(('1 kHz, adaptive graph, four processes, config/separate_processes'
                            '.yaml, without SCHED_FIFO (comparison)',
                            'real_time_processes_1khz_no_fifo', None, SEPARATE_PROCESSES,
                            None))
    for label, key, prio, (reliability, bundle), poll in comparisons:
        if prefix is None:
            table.skip(key, label, no_build)
            continue
        if not budget.allows(d['other'] + 10.0, reserve):
            table.skip(key, label, f'the 5-minute budget ({budget.left():.0f} s left)')
            continue
        try:
            with host.scheduling(prio) as policy, tuning.idle_polling(poll) as polled:
                graph = real_time.real_time_processes(d['other'], prefix, RATE_HZ, prio, work,
                                                      reliability, bundle)
        except RuntimeError as exc:
            table.skip(key, label, str(exc))
        else:
            floor = results.get('floor_pipeline_processes_1khz')
            table.row(key, label, policy if poll is None else f'{policy}, halt poll {polled}',
                      d['other'], graph, floor, 'processes')


def rotated(items, i):
    """Return ``items`` started ``i`` places later (so no row always runs first or last)."""
    i %= len(items)
    return items[i:] + items[:i]


def series(runs, seconds=10.0, out=print, tune_host=False, variants=True):
    """
    Repeat the 1 kHz four-process row ``runs`` times, each after its plain-rclpy floor.

    ``variants`` False measures only the floor and the default graph (a smoke run).

    Each run measures the floor, the graph, the graph in each of :data:`~.real_time.VARIANTS`
    and the graph without guest halt polling, back to back (each run starting one row later
    than the one before), all else under the guest halt polling of :func:`~.host.halt_poll_ns`
    if ``tune_host``, else under the machine's. On a virtual machine one row says little: the
    host's steal changes from minute to minute. This prints every row with its steal, then
    how many rows of each kind met the goal. Returns {'runs': [{'floor': row, 'graph': row,
    'graph, best_effort': row, ...}, ...], 'met': {kind: count}, 'guest_halt_poll': text}.
    """
    prefix = children.install_prefix()
    if prefix is None:
        raise RuntimeError('not built: run `make build` first')
    priority = host.rt_priority()
    tuning = host.HostTuning(tune_host)
    work = tempfile.mkdtemp(prefix='mrac-series-')
    _quiet(['plant'] + list(CONTROLLERS))
    measured = []

    def graph(reliability='reliable', bundle=False, poll=None):
        def measure():
            with tuning.idle_polling(poll) as polled:
                row = real_time.real_time_processes(seconds, prefix, RATE_HZ, priority, work,
                                                    reliability, bundle)
            row['guest_halt_poll'] = polled
            return row
        return measure
    to_measure = {'floor': lambda: floors.pipeline_floor(seconds, RATE_HZ, processes=True,
                                                         priority=priority),
                  'graph': graph()}
    if variants:
        to_measure.update((f'graph, {name}', graph(*variant))
                          for name, variant in VARIANTS.items())
        to_measure['graph, no halt polling'] = graph(poll=0)
    kinds = list(to_measure)
    try:
        with tuning.idle_polling(host.halt_poll_ns()) as polled:
            out(f'{runs} x ({seconds:g} s plain-rclpy four-process floor, then {seconds:g} s '
                f'each of the adaptive graph as four processes: default, '
                f'{", ".join(VARIANTS)}, default without halt polling) at 1 kHz, '
                f'{os.cpu_count()} cores, guest halt polling {polled}')
            if not tune_host:
                out(tuning.note(host.halt_poll_ns()))
            out('| run | row | host steal | latency p50 / p99 / max (ms) | late | goal |')
            out('|---|---|---|---|---|---|')
            for i in range(runs):
                with host.scheduling(priority):
                    this_run = {name: to_measure[name]() for name in rotated(kinds, i)}
                rows = {name: this_run[name] for name in kinds}
                for name, row in rows.items():
                    row['goal_met'] = meets(row, 'processes')
                    out(f'| {i + 1} | {name} | {100 * row["host_steal_share"]:.2f} % | '
                        f'{row["p50_ms"]:.3f} / {row["p99_ms"]:.3f} / {row["max_ms"]:.2f} | '
                        f'{100 * row["late_share"]:.2f} % | '
                        f'{"met" if row["goal_met"] else "missed"} |')
                measured.append(rows)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    met = {name: sum(rows[name]['goal_met'] for rows in measured) for name in measured[0]}
    out(f'goal (p99 < {GOALS["processes"][0]:g} ms, < {100 * GOALS["processes"][1]:g} % late) '
        f'met: ' + ', '.join(f'{name} {count} of {runs}' for name, count in met.items()))
    return {'runs': measured, 'met': met, 'seconds': seconds, 'cores': os.cpu_count(),
            'guest_halt_poll': polled, 'host_tuned': tune_host}


def main(argv=None):
    """Run the graph part alone: ``python -m mr_adaptive_control.benchmarks.graph [--quick]``."""
    argv = sys.argv[1:] if argv is None else argv
    run(quick='--quick' in argv, tune_host='--tune-host' in argv)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
