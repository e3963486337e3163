"""
What the graph rows share: scenario, rate, start-up left out, latency statistics and goals.

A real-time row meets its goal when its p99 sample-to-voltage latency and its late share are
both under :data:`GOALS` of its layout; late is the share of plant samples stepped without
their own voltage (held or fail-safe).
"""

import numpy as np

from mr_adaptive_control.scenario import EL_CENTRO

#: The lockstep rows' rate (the nodes' default ``rate_hz``) and the main real-time rate.
RATE_HZ = 1000.0
#: Seconds of start-up left out of every real-time row's statistics.
SETTLE_S = 1.0
SCENARIO = dict(EL_CENTRO, **{'excitation.delay': 0.0, 'control_start': 0.2})
#: (p99 latency ms, late share) goals: one process (composed), four processes.
GOALS = {'composed': (0.5, 0.001), 'processes': (1.0, 0.01)}


def latency_stats(latency_s):
    """Return p50, p99 and max (ms) of latencies in seconds (NaN when empty)."""
    lat = np.asarray(latency_s, dtype=float) * 1e3
    lat = lat[np.isfinite(lat)]
    if not lat.size:
        return {'p50_ms': float('nan'), 'p99_ms': float('nan'), 'max_ms': float('nan')}
    return {'p50_ms': float(np.percentile(lat, 50)), 'p99_ms': float(np.percentile(lat, 99)),
            'max_ms': float(lat.max())}


def jitter_p99(stamps_s, period):
    """Return the p99 of |interval - period| (ms) of a series of wall times."""
    stamps = np.asarray(stamps_s, dtype=float)
    stamps = stamps[np.isfinite(stamps)]
    if stamps.size < 3:
        return float('nan')
    return float(np.percentile(np.abs(np.diff(stamps) - period), 99) * 1e3)


def meets(row, layout):
    """Return whether a real-time row meets the goal of ``layout`` (see :data:`GOALS`)."""
    p99, late = GOALS[layout]
    return bool(row.get('p99_ms', float('nan')) < p99
                and row.get('late_share', float('nan')) < late)
