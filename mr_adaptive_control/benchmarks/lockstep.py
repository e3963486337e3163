"""
Lockstep graph speed: simulated seconds per wall second of a graph run in this process.

In lockstep the plant steps only once the sample's voltage has arrived, so the speed is the
cost of one round through every node; the plain-rclpy ping-pong of :mod:`.floors` (one round
trip per sample) is the floor it is compared with.
"""

import gc
import time

from mr_adaptive_control.benchmarks import floors
from mr_adaptive_control.benchmarks.figures import RATE_HZ, SCENARIO
from mr_adaptive_control.harness import Graph
from mr_adaptive_control.strategies import GRAPH_NODES


def lockstep_speed(strategy, simulated, intra_process=True):
    """
    Return (simulated s per wall s, CPU us per sample) of a lockstep graph run in-process.

    ``intra_process``: the nodes' parameter of that name (False: every hop over DDS).
    """
    node_params = {'constant_voltage': {'voltage': 2.25}} if strategy == 'passive-on' else {}
    with Graph(GRAPH_NODES[strategy], params=dict(SCENARIO, duration=0.05),
               node_params=node_params, collect=[]) as graph:
        graph.run(timeout=60.0)                     # numba caches, first calls
    params = dict(SCENARIO, duration=simulated, intra_process=intra_process)
    with Graph(GRAPH_NODES[strategy], params=params,
               node_params=node_params, collect=[]) as graph:
        graph.start()
        gc.collect()
        cpu = time.process_time()
        wall = graph.run(timeout=10.0 * simulated + 60.0)
        cpu = time.process_time() - cpu
        steps = graph.plant.steps
    return simulated / wall, cpu / steps * 1e6


def lockstep_rows(out, results, simulated, pingpong_s):
    """Measure the ping-pong floor and the lockstep rows; print them through ``out``."""
    round_trips = floors.pingpong_floor(pingpong_s)
    floor = round_trips / RATE_HZ
    results['floor_pingpong_round_trips_per_s'] = round_trips
    out('| lockstep, one process, 1 kHz | simulated s per wall s | CPU us per sample '
        '| ratio to ping-pong floor |')
    out('|---|---|---|---|')
    out(f'| plain-rclpy ping-pong (floor, 1 round trip per sample) | {floor:.2f} | - | 1.00 |')
    rows = [('adaptive', True, 'adaptive graph'), ('lqg', True, 'lqg graph'),
            ('passive-on', True, 'passive-on graph'),
            ('adaptive', False, 'adaptive graph, intra_process: false (every hop over DDS)')]
    for strategy, intra_process, label in rows:
        speed, cpu = lockstep_speed(strategy, simulated, intra_process)
        key = f'lockstep_{strategy}' + ('' if intra_process else '_dds')
        results[key] = {'speed': speed, 'cpu_us_per_sample': cpu,
                        'ratio_to_floor': speed / floor, 'simulated_s': simulated}
        out(f'| {label} ({simulated:g} simulated s) | {speed:.2f} | {cpu:.0f} | '
            f'{speed / floor:.2f} |')
