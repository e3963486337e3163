"""The real-time table of ``mrac bench``: one line per row as measured, then the summary."""

import math

from mr_adaptive_control.benchmarks.figures import GOALS, meets


def _latency_cells(row):
    return (f'{row["p50_ms"]:.3f} / {row["p99_ms"]:.3f} / {row["max_ms"]:.2f}',
            f'{row["jitter_p99_ms"]:.3f}', f'{100 * row["late_share"]:.3f} %',
            f'{row.get("missing", 0)}', f'{100 * row.get("host_steal_share", math.nan):.2f} %')


def _cpu_cell(row):
    return ', '.join(f'{name} {100 * share:.0f} %' for name, share in row['cpu'].items())


def _goal_cell(row, layout):
    p99, late = GOALS[layout]
    verdict = 'met' if meets(row, layout) else 'missed'
    return f'p99 < {p99:g} ms, < {100 * late:g} % late: {verdict}'


class RealTimeTable:
    """The real-time table: one line per row through ``out``, each row stored in ``results``."""

    def __init__(self, out, results):
        self.out = out
        self.results = results

    def header(self):
        self.out('| real time | scheduling | s | latency p50 / p99 / max (ms) '
                 '| period jitter p99 (ms) | late | missing | host steal | p99 ratio to floor '
                 '| goal | CPU |')
        self.out('|---|---|---|---|---|---|---|---|---|---|---|')

    def skip(self, key, label, reason):
        self.results[key] = {'skipped': reason}
        self.out(f'| {label} | skipped: {reason} | | | | | | | | | |')

    def row(self, key, label, policy, seconds, row, floor=None, layout=None):
        row = dict(row, scheduling=policy, seconds=seconds)
        ratio = '1.00 (floor)' if floor is None and layout is None else '-'
        if floor is not None and 'p99_ms' in floor:
            row['p99_ratio_to_floor'] = row['p99_ms'] / floor['p99_ms']
            ratio = f'{row["p99_ratio_to_floor"]:.2f}'
        goal = '-'
        if layout is not None:
            row['goal_met'] = meets(row, layout)
            goal = _goal_cell(row, layout)
        self.results[key] = row
        self.out(f'| {label} | {policy} | {seconds:g} | {" | ".join(_latency_cells(row))} | '
                 f'{ratio} | {goal} | {_cpu_cell(row)} |')
        return row


def summary(out, results, rates):
    """Print and store the highest of ``rates`` meeting each goal."""
    best = {}
    for layout in ('composed', 'processes'):
        met = [rate for rate in rates
               if results.get(f'real_time_{layout}_{rate / 1000:g}khz', {}).get('goal_met')]
        best[layout] = max(met) if met else None
    results['highest_rate_meeting_goal_hz'] = best

    def text(layout):
        p99, late = GOALS[layout]
        rate = best[layout]
        return (f'{rate:g} Hz' if rate else 'none of 1/2/5 kHz') + \
            f' (p99 < {p99:g} ms, < {100 * late:g} % late)'
    out(f'highest rate meeting the goal: one process {text("composed")}; four processes '
        f'{text("processes")}')
