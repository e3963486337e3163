"""
The fully adaptive graph in real time: sample-to-voltage latency, jitter, late share, CPU.

Composed: :class:`~mr_adaptive_control.harness.Graph`, one process, one executor, no
collector. Four processes: the plant in this process, the three controllers as the installed
executables that ``ros2 run`` starts. Each row's statistics leave out the first
:data:`~.figures.SETTLE_S` (start-up) and report the host's steal meanwhile.
"""

import gc
import time

import numpy as np

from mr_adaptive_control import topics as T
from mr_adaptive_control.benchmarks import host
from mr_adaptive_control.benchmarks.children import installed_env
from mr_adaptive_control.benchmarks.figures import jitter_p99, latency_stats
from mr_adaptive_control.benchmarks.figures import RATE_HZ, SCENARIO, SETTLE_S
from mr_adaptive_control.harness import Graph, Processes
from mr_adaptive_control.strategies import GRAPH_NODES

RATES_HZ = (1000.0, 2000.0, 5000.0)
CONTROLLERS = ('damper_identifier', 'reference_controller', 'inverse_controller')
#: The four-process graph's transport variants besides the default: row name ->
#: (sample_reliability, sensor_bundle). ``make bench`` and ``--series`` measure each.
VARIANTS = {'best_effort': ('best_effort', False), 'sensor_bundle': ('reliable', True),
            'sensor_bundle + best_effort': ('best_effort', True)}
#: What ``config/separate_processes.yaml`` sets, and so what ``make bench``'s four-process
#: rows run (the defaults, reliable and five sensor topics, are a comparison row).
SEPARATE_PROCESSES = VARIANTS['sensor_bundle + best_effort']


def _plant_window(plant, first, last, cpu_s, seconds, rate):
    """Latency, jitter, missing voltages and CPU of the plant's samples first..last-1."""
    lat = plant.arrive_wall[first:last] - plant.publish_wall[first:last]
    result = latency_stats(lat)
    result['jitter_p99_ms'] = jitter_p99(plant.publish_wall[first:last], 1.0 / rate)
    result['samples'] = int(last - first)
    result['missing'] = int(np.sum(~np.isfinite(lat)))
    result['cpu'] = {'process': cpu_s / seconds}
    return result


def _measured_window(graph, seconds, rate, pids=None):
    """
    Spin a started real-time graph: start-up first, then ``seconds`` measured; return figures.

    ``pids``: {name: pid} of controller processes whose CPU share is reported beside the
    plant's (this process).
    """
    plant = graph.plant
    gc.collect()
    graph.spin(SETTLE_S)
    before = dict(plant.counters())
    first = plant.plant.k
    cpu0 = {name: host.cpu_seconds(pid) for name, pid in (pids or {}).items()}
    cpu = time.process_time()
    ticks = host.cpu_ticks()
    graph.spin(seconds)
    cpu = time.process_time() - cpu
    result = _plant_window(plant, first, plant.plant.k, cpu, seconds, rate)
    result['host_steal_share'] = host.steal_share(ticks)
    if pids:
        result['cpu'] = {'plant (bench process)': cpu / seconds}
        result['cpu'].update({name: host.cpu_share(pid, cpu0[name], seconds)
                              for name, pid in pids.items()})
    after = dict(plant.counters())
    result['late_share'] = _late_share(before, after)
    for key in ('skipped_periods', 'overruns'):         # real time not kept by the plant
        result[key] = after[key] - before[key]
    return result


def _late_share(before, after):
    """Share of plant samples stepped without their own voltage (held or fail-safe)."""
    late = sum(after[key] - before[key] for key in ('held', 'fail_safe_samples'))
    total = late + after['on_time'] - before['on_time']
    return late / total if total else float('nan')


def _transport(reliability='reliable', bundle=False):
    """Return the shared parameters of a transport variant (see :data:`VARIANTS`)."""
    return {'sample_reliability': reliability, 'sensor_bundle': bundle}


def _real_time_params(rate, seconds, reliability='reliable', bundle=False):
    """Plant parameters of a real-time row: room in the plant's arrays for the whole row."""
    return dict(SCENARIO, rate_hz=rate, duration=seconds + SETTLE_S + 30.0,
                **_transport(reliability, bundle))


def real_time_composed(seconds, rate=RATE_HZ):
    """Run the adaptive graph in real time at ``rate`` in this process; return its figures."""
    with Graph(GRAPH_NODES['adaptive'], params=dict(SCENARIO, duration=0.05),
               collect=[]) as graph:
        graph.run(timeout=60.0)                     # numba caches, first calls
    with Graph(GRAPH_NODES['adaptive'], params=_real_time_params(rate, seconds), lockstep=False,
               collect=[]) as graph:
        graph.start()
        return _measured_window(graph, seconds, rate)


def real_time_processes(seconds, prefix, rate=RATE_HZ, priority=None, log_dir=None,
                        reliability='reliable', bundle=False):
    """
    Plant in this process, the three controllers as installed executables, at ``rate``.

    ``reliability``: every node's ``sample_reliability``; ``bundle``: their ``sensor_bundle``.
    """
    env = installed_env(prefix, priority)
    params = dict(SCENARIO, rate_hz=rate, lockstep=False, **_transport(reliability, bundle))
    need = ({T.STRUCTURE_MEASUREMENT.name: 3} if bundle else
            {T.STRUCTURE_STATE.name: 3, T.DAMPER_FORCE.name: 2,
             T.GROUND_ACCELERATION.name: 1, T.APPLIED_VOLTAGE.name: 1})
    with Processes(prefix=prefix, env=env, grace=3.0, log_dir=log_dir) as procs, \
            Graph(['plant'], params=_real_time_params(rate, seconds, reliability, bundle),
                  lockstep=False, collect=[]) as graph:
        for exe in CONTROLLERS:
            procs.start(exe, params=params)
        plant = graph.plant
        end = time.monotonic() + 30.0
        while time.monotonic() < end and not (
                plant.voltage_sub.get_publisher_count() >= 1 and all(
                    plant.pubs[name].get_subscription_count() >= count
                    for name, count in need.items())):
            dead = [name for name, p in procs.procs.items() if p.poll() is not None]
            if dead:
                raise RuntimeError(f'{", ".join(dead)} exited during start-up')
            graph.spin(0.05)
        if time.monotonic() >= end:
            raise RuntimeError('controllers not matched within 30 s')
        graph.spin(1.0)                              # the controllers' own matching
        graph.start()
        return _measured_window(graph, seconds, rate,
                                {name: p.pid for name, p in procs.procs.items()})
