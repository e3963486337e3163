"""
Plain-rclpy floors, measured beside the graph rows: the least a graph of that shape costs.

- ping-pong: a publisher/subscriber pair in one process answering each other; one round trip
  per sample is the least a lockstep graph needs, so ``round trips/s / rate`` is the floor's
  "simulated s per wall s";
- 4-hop pipeline: source -> hop -> hop -> hop -> source at a steady rate, composed in one
  process or as four processes; its source-to-source latency compares with the graph's
  sample-to-voltage latency (also four hops: plant -> identifier/reference -> inverse ->
  plant).
"""

import gc
import signal
import subprocess
import sys
import time

import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from mr_adaptive_control.benchmarks import children, host
from mr_adaptive_control.benchmarks.figures import jitter_p99, latency_stats, RATE_HZ, SETTLE_S
from mr_adaptive_control.nodes.runner import make_executor, real_time_priority


def _qos():
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _voltage_like(k):
    """Return a one-entry JointState stamped ``k`` nanoseconds (k is the sequence number)."""
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k, 1_000_000_000)
    msg.name = ['damper_voltage']
    msg.position = [0.5]
    return msg


def _matched_executor(context, nodes, timeout, matched):
    """Return an EventsExecutor spinning ``nodes``, once ``matched()`` or after ``timeout`` s."""
    executor = EventsExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    end = time.monotonic() + timeout
    while not matched() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    return executor


def _spin(executor, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))


def pingpong_floor(seconds):
    """Return plain-rclpy lockstep round trips per second in one process (EventsExecutor)."""
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = None
    nodes = []
    try:
        a = Node('bench_ping', context=context, start_parameter_services=False)
        b = Node('bench_pong', context=context, start_parameter_services=False)
        nodes = [a, b]
        ping = a.create_publisher(JointState, 'bench/ping', _qos())
        pong = b.create_publisher(JointState, 'bench/pong', _qos())
        count = [0]
        b.create_subscription(JointState, 'bench/ping', pong.publish, _qos())

        def answer(msg):
            count[0] += 1
            ping.publish(_voltage_like(count[0]))

        a.create_subscription(JointState, 'bench/pong', answer, _qos())
        executor = _matched_executor(context, nodes, 10.0, lambda: (
            ping.get_subscription_count() >= 1 and pong.get_subscription_count() >= 1))
        ping.publish(_voltage_like(0))
        for _ in range(200):                        # warm up
            executor.spin_once(timeout_sec=0.1)
        start, first = time.monotonic(), count[0]
        end = start + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        return (count[0] - first) / (time.monotonic() - start)
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)


def _hop_node(context, index, name_in, name_out):
    node = Node(f'bench_hop_{index}', context=context, start_parameter_services=False)
    pub = node.create_publisher(JointState, name_out, _qos())
    node.create_subscription(JointState, name_in, pub.publish, _qos())
    return node


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def hop_main(index, name_in, name_out):
    """Run one relay of the pipeline floor as a process until SIGINT/SIGTERM."""
    signal.signal(signal.SIGTERM, _interrupt)
    real_time_priority()
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = _hop_node(None, index, name_in, name_out)
    executor = make_executor()
    executor.add_node(node)
    gc.collect()
    gc.freeze()
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.shutdown()


def pipeline_floor(seconds, rate=RATE_HZ, processes=False, priority=None):
    """
    Return latency stats (ms) of a plain-rclpy 4-hop pipeline at ``rate`` Hz.

    Source (a steady timer, this process) -> hop 1 -> hop 2 -> hop 3 -> source; the latency is
    timed at the source. ``processes``: the three hops run as separate processes (then the
    source's process is the fourth), under SCHED_FIFO ``priority`` if given. Also returns the
    late share (no return within one period), the source's period jitter and CPU per process.
    """
    names = ['bench/pipe_0', 'bench/pipe_1', 'bench/pipe_2', 'bench/pipe_3']
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = None
    nodes = []
    procs = []
    period = 1.0 / rate
    try:
        source = Node('bench_source', context=context, start_parameter_services=False)
        nodes.append(source)
        if processes:
            for i in range(3):
                procs.append(subprocess.Popen(
                    [sys.executable, '-c', f'import sys; from {__name__} '
                     'import hop_main; hop_main(*sys.argv[1:])', str(i + 1), names[i],
                     names[i + 1]], env=children.child_env(priority),
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                    start_new_session=True))
        else:
            for i in range(3):
                nodes.append(_hop_node(context, i + 1, names[i], names[i + 1]))
        out = source.create_publisher(JointState, names[0], _qos())
        n = int((seconds + SETTLE_S) * rate) + 10
        sent = np.full(n, np.nan)
        back = np.full(n, np.nan)

        def on_return(msg):
            k = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if 0 <= k < n and np.isnan(back[k]):
                back[k] = time.monotonic()

        returns = source.create_subscription(JointState, names[3], on_return, _qos())
        k = [0]
        running = [False]

        def tick():
            if running[0] and k[0] < n:
                sent[k[0]] = time.monotonic()
                out.publish(_voltage_like(k[0]))
                k[0] += 1

        source.create_timer(period, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        executor = _matched_executor(context, nodes, 20.0, lambda: (
            out.get_subscription_count() >= 1 and returns.get_publisher_count() >= 1))
        _spin(executor, 1.0 if processes else 0.2)   # the other hops' discovery
        cpu0 = {p.pid: host.cpu_seconds(p.pid) for p in procs}
        own0 = time.process_time()
        ticks = host.cpu_ticks()
        running[0] = True
        _spin(executor, seconds + SETTLE_S)
        running[0] = False
        steal = host.steal_share(ticks)
        own = time.process_time() - own0
        cpu = {f'hop_{i + 1}': host.cpu_share(p.pid, cpu0[p.pid], seconds + SETTLE_S)
               for i, p in enumerate(procs)}
        cpu['source' if processes else 'process'] = own / (seconds + SETTLE_S)
        _spin(executor, 0.1)
        first = int(SETTLE_S * rate)
        lat = back[first:k[0]] - sent[first:k[0]]
        late = float(np.mean(~(lat < period))) if lat.size else float('nan')
        result = latency_stats(lat)
        result.update(late_share=late, jitter_p99_ms=jitter_p99(sent[first:k[0]], period),
                      samples=int(lat.size), missing=int(np.sum(~np.isfinite(lat))),
                      cpu=cpu, host_steal_share=steal)
        return result
    finally:
        children.stop(procs)
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)
