"""
The node graph's figures for ``mrac bench``: lockstep speed, real time at 1/2/5 kHz, recorder.

Every figure comes with a floor measured in the same run where one exists:

- lockstep: a plain-rclpy publisher/subscriber pair in one process answering each other
  (ping-pong); one round trip per sample is the least a lockstep graph needs, so
  ``round trips/s / rate`` is the floor's "simulated s per wall s";
- real time: a plain-rclpy 4-hop pipeline at the same rate (source -> hop -> hop -> hop ->
  source), composed in one process and as four processes; its source-to-source latency is
  compared with the graph's sample-to-voltage latency (also four hops: plant ->
  identifier/reference -> inverse -> plant);
- recorder: the bag writer alone (no ROS) taking the same payloads, and for the bytes per
  simulated second the CDR payload bytes of the messages themselves.

Real time runs the fully adaptive graph at 1 kHz for 30 s, then at 2 kHz and 5 kHz (shorter
rows: the whole ``make bench`` stays under 5 minutes), composed (:class:`~mr_adaptive_control.
harness.Graph`, one process, one executor, no collector) and as four processes (the plant in
this process, the three controllers as the installed executables that ``ros2 run`` starts;
skipped with the reason when the package is not built). Goals: composed p99 < 0.5 ms and
< 0.1 % late, four processes p99 < 1 ms and < 1 % late; the highest rate meeting each is
reported. Late is the share of plant samples stepped without their own voltage (held or
fail-safe). Statistics leave out the first second (start-up). Each real-time row reports
the host's steal (the share of CPU time the hypervisor gave to other machines meanwhile,
from /proc/stat): on a virtual machine it decides the tail. The real-time rows run under
SCHED_FIFO: ``MRAC_RT_PRIORITY`` if set (0: none), else priority 50 when root; this process
switches to it for those rows only and the children get it through the environment; one row
without it (1 kHz, four processes) shows what it buys. The recorder process is measured
under it and without it; the publishers feeding it never run under it.

Bounded: every loop has a wall-clock end, every child process is ended by PID, and rows that
would not fit the time budget are skipped with that reason in the table.
"""

import contextlib
import gc
import math
import os
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time

import numpy as np

PACKAGE = 'mr_adaptive_control'
RATE_HZ = 1000.0
RATES_HZ = (1000.0, 2000.0, 5000.0)
SETTLE_S = 1.0
SCENARIO = {'excitation.time_scale': 5.0, 'control_start': 0.2}
CONTROLLERS = ('damper_identifier', 'reference_controller', 'inverse_controller')
#: (p99 latency ms, late share) goals of the issue.
GOALS = {'composed': (0.5, 0.001), 'processes': (1.0, 0.01)}
#: The four-process graph's transport variants besides the default: row name ->
#: (sample_reliability, sensor_bundle). ``make bench`` and ``--series`` measure each.
VARIANTS = {'best_effort': ('best_effort', False), 'sensor_bundle': ('reliable', True),
            'sensor_bundle + best_effort': ('best_effort', True)}
#: What ``config/separate_processes.yaml`` sets, and so what ``make bench``'s four-process
#: rows run (the defaults, reliable and five sensor topics, are a comparison row).
SEPARATE_PROCESSES = VARIANTS['sensor_bundle + best_effort']
DEFAULT_PRIORITY = 50
#: Recorder stages: total messages/s across the contract's data topics.
RECORDER_RATES = (10000, 20000, 40000)
_STAMP = struct.Struct('<iI')


# -- small helpers -----------------------------------------------------------------------------
def _cpu_seconds(pid):
    """Return user+system CPU seconds of process ``pid`` from /proc (None if unreadable)."""
    try:
        with open(f'/proc/{pid}/stat') as handle:
            fields = handle.read().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return None


def _cpu_share(pid, before, seconds):
    after = _cpu_seconds(pid)
    if before is None or after is None:
        return float('nan')
    return (after - before) / seconds


def _cpu_ticks():
    """Return (steal, total) CPU ticks of the machine from /proc/stat (None if unreadable)."""
    try:
        with open('/proc/stat') as handle:
            fields = [int(v) for v in handle.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    # user nice system idle iowait irq softirq steal guest guest_nice; guest is in user
    return (fields[7], sum(fields[:8])) if len(fields) >= 8 else None


def _steal_share(before):
    """
    Return the share of CPU time the hypervisor took from this machine since ``before``.

    A virtual machine's CPUs stop while the host runs others; a real-time row measured then
    is late for reasons outside the graph, so each row reports it.
    """
    after = _cpu_ticks()
    if before is None or after is None or after[1] == before[1]:
        return float('nan')
    return (after[0] - before[0]) / (after[1] - before[1])


def _stats(latency_s):
    """Return p50, p99 and max (ms) of latencies in seconds (NaN when empty)."""
    lat = np.asarray(latency_s, dtype=float) * 1e3
    lat = lat[np.isfinite(lat)]
    if not lat.size:
        return {'p50_ms': float('nan'), 'p99_ms': float('nan'), 'max_ms': float('nan')}
    return {'p50_ms': float(np.percentile(lat, 50)), 'p99_ms': float(np.percentile(lat, 99)),
            'max_ms': float(lat.max())}


def _jitter_p99(stamps_s, period):
    """Return the p99 of |interval - period| (ms) of a series of wall times."""
    stamps = np.asarray(stamps_s, dtype=float)
    stamps = stamps[np.isfinite(stamps)]
    if stamps.size < 3:
        return float('nan')
    return float(np.percentile(np.abs(np.diff(stamps) - period), 99) * 1e3)


def rt_priority():
    """Return the SCHED_FIFO priority of the real-time rows (None: none)."""
    value = os.environ.get('MRAC_RT_PRIORITY')
    if value is None:
        return DEFAULT_PRIORITY if hasattr(os, 'geteuid') and os.geteuid() == 0 else None
    try:
        priority = int(value)
    except ValueError:
        return None
    return priority if 1 <= priority <= 99 else None


@contextlib.contextmanager
def scheduling(priority):
    """
    Run the block with this thread under SCHED_FIFO ``priority`` (None: SCHED_OTHER).

    Threads created inside (a new rclpy context's middleware threads) inherit it; the thread
    goes back to SCHED_OTHER at the end. Yields the policy actually in force, as text.
    """
    if not priority or not hasattr(os, 'sched_setscheduler'):
        yield 'SCHED_OTHER'
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        yield f'SCHED_OTHER (SCHED_FIFO refused: {exc.strerror})'
        return
    try:
        yield f'SCHED_FIFO {priority}'
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


#: The KVM guest's idle polling (cpuidle driver haltpoll): how long an idle vCPU polls for
#: work before it halts. A halted vCPU is woken through the hypervisor, which costs the
#: cross-process graph a wake-up latency on almost every hop.
HALT_POLL_PATH = '/sys/module/haltpoll/parameters/guest_halt_poll_ns'
DEFAULT_HALT_POLL_NS = 1_000_000


def halt_poll_ns():
    """
    Return the guest halt-poll time (ns) for the real-time rows, from ``MRAC_HALT_POLL_NS``.

    Unset: :data:`DEFAULT_HALT_POLL_NS`; a number of ns >= 0: that; anything else (``keep``):
    None, the machine's setting is left as it is.
    """
    value = os.environ.get('MRAC_HALT_POLL_NS')
    if value is None:
        return DEFAULT_HALT_POLL_NS
    try:
        ns = int(value)
    except ValueError:
        return None
    return ns if ns >= 0 else None


def _write_number(path, value):
    with open(path, 'w') as f:
        f.write(str(value))


@contextlib.contextmanager
def idle_polling(ns, path=HALT_POLL_PATH):
    """
    Run the block with the guest's idle vCPUs polling up to ``ns`` before they halt.

    A machine setting, like SCHED_FIFO a lab would make on a real-time VM; it is restored at
    the end. Nothing changes if ``ns`` is None, the guest has no haltpoll driver, or the
    write is refused (not root). Yields the setting in force, as text.
    """
    try:
        with open(path) as f:
            before = int(f.read())
    except (OSError, ValueError):
        yield 'no haltpoll cpuidle driver'
        return
    if ns is None or ns == before:
        yield f'{before} ns'
        return
    try:
        _write_number(path, ns)
    except OSError as exc:
        yield f'{before} ns (setting {ns} refused: {exc.strerror})'
        return
    try:
        yield f'{ns} ns (was {before}, restored after)'
    finally:
        _write_number(path, before)


def _env(priority=None):
    """Return the environment for child processes: this one, with the package importable."""
    env = dict(os.environ)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env['PYTHONPATH'] = os.pathsep.join(p for p in (root, env.get('PYTHONPATH')) if p)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    if priority:
        env['MRAC_RT_PRIORITY'] = str(priority)
    else:
        env.pop('MRAC_RT_PRIORITY', None)
    return env


def _matched_executor(context, nodes, timeout, matched):
    """Return an EventsExecutor spinning ``nodes``, once ``matched()`` or after ``timeout`` s."""
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    end = time.monotonic() + timeout
    while not matched() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    return executor


def _stop(procs, grace=3.0):
    """End child processes by PID: SIGINT, then SIGKILL after ``grace`` seconds."""
    for proc in procs:
        if proc.poll() is None:
            try:
                os.kill(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    end = time.monotonic() + grace
    for proc in procs:
        try:
            proc.wait(max(0.1, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(2.0)


def _quiet(names):
    """Show only FATAL from the in-process loggers ``names`` (the table stays readable)."""
    import rclpy.logging
    for name in names:
        rclpy.logging.set_logger_level(name, rclpy.logging.LoggingSeverity.FATAL)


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


# -- plain-rclpy floors ------------------------------------------------------------------------
def _qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _voltage_like(k):
    """Return a one-entry JointState stamped ``k`` nanoseconds (k is the sequence number)."""
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k, 1_000_000_000)
    msg.name = ['damper_voltage']
    msg.position = [0.5]
    return msg


def pingpong_floor(seconds):
    """Return plain-rclpy lockstep round trips per second in one process (EventsExecutor)."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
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
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    node = Node(f'bench_hop_{index}', context=context, start_parameter_services=False)
    pub = node.create_publisher(JointState, name_out, _qos())
    node.create_subscription(JointState, name_in, pub.publish, _qos())
    return node


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def hop_main(index, name_in, name_out):
    """Run one relay of the pipeline floor as a process until SIGINT/SIGTERM."""
    import rclpy
    from mr_adaptive_control.nodes.runner import make_executor, real_time_priority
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
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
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
                    [sys.executable, '-c', 'import sys; from mr_adaptive_control.bench_graph '
                     'import hop_main; hop_main(*sys.argv[1:])', str(i + 1), names[i],
                     names[i + 1]], env=_env(priority), stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL, start_new_session=True))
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
        cpu0 = {p.pid: _cpu_seconds(p.pid) for p in procs}
        own0 = time.process_time()
        ticks = _cpu_ticks()
        running[0] = True
        _spin(executor, seconds + SETTLE_S)
        running[0] = False
        steal = _steal_share(ticks)
        own = time.process_time() - own0
        cpu = {f'hop_{i + 1}': _cpu_share(p.pid, cpu0[p.pid], seconds + SETTLE_S)
               for i, p in enumerate(procs)}
        cpu['source' if processes else 'process'] = own / (seconds + SETTLE_S)
        _spin(executor, 0.1)
        first = int(SETTLE_S * rate)
        lat = back[first:k[0]] - sent[first:k[0]]
        late = float(np.mean(~(lat < period))) if lat.size else float('nan')
        result = _stats(lat)
        result.update(late_share=late, jitter_p99_ms=_jitter_p99(sent[first:k[0]], period),
                      samples=int(lat.size), missing=int(np.sum(~np.isfinite(lat))),
                      cpu=cpu, host_steal_share=steal)
        return result
    finally:
        _stop(procs)
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)


def _spin(executor, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))


# -- the graph ---------------------------------------------------------------------------------
def lockstep_speed(strategy, simulated, intra_process=True):
    """
    Return (simulated s per wall s, CPU us per sample) of a lockstep graph run in-process.

    ``intra_process``: the nodes' parameter of that name (False: every hop over DDS).
    """
    from mr_adaptive_control.harness import Graph, STRATEGIES
    node_params = {'constant_voltage': {'voltage': 2.25}} if strategy == 'passive-on' else {}
    with Graph(STRATEGIES[strategy], params=dict(SCENARIO, duration=0.05),
               node_params=node_params, collect=[]) as graph:
        graph.run(timeout=60.0)                     # numba caches, first calls
    params = dict(SCENARIO, duration=simulated, intra_process=intra_process)
    with Graph(STRATEGIES[strategy], params=params,
               node_params=node_params, collect=[]) as graph:
        graph.start()
        gc.collect()
        cpu = time.process_time()
        wall = graph.run(timeout=10.0 * simulated + 60.0)
        cpu = time.process_time() - cpu
        steps = graph.plant.steps
    return simulated / wall, cpu / steps * 1e6


def _plant_window(plant, first, last, cpu_s, seconds, rate):
    """Latency, jitter, missing voltages and CPU of the plant's samples first..last-1."""
    lat = plant.arrive_wall[first:last] - plant.publish_wall[first:last]
    result = _stats(lat)
    result['jitter_p99_ms'] = _jitter_p99(plant.publish_wall[first:last], 1.0 / rate)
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
    cpu0 = {name: _cpu_seconds(pid) for name, pid in (pids or {}).items()}
    cpu = time.process_time()
    ticks = _cpu_ticks()
    graph.spin(seconds)
    cpu = time.process_time() - cpu
    result = _plant_window(plant, first, plant.plant.k, cpu, seconds, rate)
    result['host_steal_share'] = _steal_share(ticks)
    if pids:
        result['cpu'] = {'plant (bench process)': cpu / seconds}
        result['cpu'].update({name: _cpu_share(pid, cpu0[name], seconds)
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
    from mr_adaptive_control.harness import Graph, STRATEGIES
    with Graph(STRATEGIES['adaptive'], params=dict(SCENARIO, duration=0.05),
               collect=[]) as graph:
        graph.run(timeout=60.0)                     # numba caches, first calls
    with Graph(STRATEGIES['adaptive'], params=_real_time_params(rate, seconds), lockstep=False,
               collect=[]) as graph:
        graph.start()
        return _measured_window(graph, seconds, rate)


def install_prefix():
    """Return install/mr_adaptive_control if ``make build`` produced it, else None."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    prefix = os.path.join(root, 'install', PACKAGE)
    exe = os.path.join(prefix, 'lib', PACKAGE, 'inverse_controller')
    return prefix if os.access(exe, os.X_OK) else None


def installed_env(prefix, priority=None):
    """Return the environment ``source install/setup.bash`` would give the executables."""
    env = _env(priority)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        p for p in (prefix, sys.prefix, env.get('AMENT_PREFIX_PATH')) if p)
    site = os.path.join(prefix, 'lib', f'python{sys.version_info[0]}.{sys.version_info[1]}',
                        'site-packages')
    env['PYTHONPATH'] = os.pathsep.join(p for p in (site, os.environ.get('PYTHONPATH')) if p)
    return env


def real_time_processes(seconds, prefix, rate=RATE_HZ, priority=None, log_dir=None,
                        reliability='reliable', bundle=False):
    """
    Plant in this process, the three controllers as installed executables, at ``rate``.

    ``reliability``: every node's ``sample_reliability``; ``bundle``: their ``sensor_bundle``.
    """
    from mr_adaptive_control import topics as T
    from mr_adaptive_control.harness import Graph, Processes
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


def meets(row, layout):
    """Return whether a real-time row meets the issue's goal of ``layout``."""
    p99, late = GOALS[layout]
    return bool(row.get('p99_ms', float('nan')) < p99
                and row.get('late_share', float('nan')) < late)


# -- the recorder ------------------------------------------------------------------------------
def _payloads(namespace=''):
    """Return [(contract topic, node-relative name, CDR bytes)] of realistic data messages."""
    from rclpy.serialization import serialize_message
    from mr_adaptive_control import topics as T
    sizes = {T.STRUCTURE_STATE.name: (4, 4), T.STRUCTURE_ACCELERATION.name: (3, 0),
             T.APPLIED_VOLTAGE.name: (1, 0), T.VOLTAGE.name: (1, 0),
             T.DAMPER_ESTIMATE.name: (15, 0), T.REFERENCE_STATE.name: (7, 0),
             T.LQG_STATE.name: (4, 0)}
    out = []
    for topic in T.CONTRACT:
        # not at the sample rate (no bundle by default)
        if topic in (T.DIAGNOSTICS, T.CLOCK, T.STRUCTURE_MEASUREMENT, T.PLANT_RUNNING):
            continue
        msg = T.message_class(topic)()
        if topic.name in sizes:
            width, vwidth = sizes[topic.name]
            msg.name = [f'entry_{i}' for i in range(width)]
            msg.position = [0.001 * (i + 1) for i in range(width)]
            msg.velocity = [0.01 * (i + 1) for i in range(vwidth)]
        elif hasattr(msg, 'wrench'):
            msg.wrench.force.x = 123.0
        else:
            msg.accel.linear.x = 1.5
        out.append((topic, T.node_name_of(topic), serialize_message(msg)))
    return out


def writer_floor(seconds, directory):
    """Return messages/s the bag writer alone (no ROS) takes of the same payloads."""
    from mr_adaptive_control.bag.writer import BagWriter
    payloads = _payloads()
    writer = BagWriter(os.path.join(directory, 'writer_floor'), compression='zstd')
    try:
        for topic, _, _ in payloads:
            writer.add_topic(topic.name, topic.type, [topic.qos])
        count = 0
        start = time.perf_counter()
        end = start + seconds
        now = time.time_ns
        while time.perf_counter() < end:
            for topic, _, data in payloads:
                buf = bytearray(data)
                _STAMP.pack_into(buf, 4, 1, count)
                writer.write(topic.name, bytes(buf), now())
                count += 1
        rate = count / (time.perf_counter() - start)
    finally:
        writer.close()
    return rate


def _publish_stage(pubs, payloads, rate, seconds, stage):
    """Publish ``rate`` msg/s round-robin over the topics for ``seconds``; return counts, rate."""
    counts = [0] * len(pubs)
    n = len(pubs)
    seq = 0
    start = time.perf_counter()
    while True:
        now = time.perf_counter() - start
        if now >= seconds:
            break
        due = int(now * rate) + 1
        while seq < due:
            j = seq % n
            buf = bytearray(payloads[j])
            _STAMP.pack_into(buf, 4, stage + 1, seq)
            pubs[j].publish(bytes(buf))
            counts[j] += 1
            seq += 1
        time.sleep(0.0005)
    return counts, seq / (time.perf_counter() - start)


def _recorder_process(prefix, bag_dir, namespace, log_path, priority):
    """Start the installed ``recorder`` (SCHED_FIFO ``priority`` from exec on, if given)."""
    exe = os.path.join(prefix, 'lib', PACKAGE, 'recorder')
    cmd = [exe, '--ros-args', '-p', f'out:={bag_dir}', '-r', f'__ns:={namespace}']

    def fifo():
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))

    with open(log_path, 'wb') as log:
        return subprocess.Popen(cmd, env=installed_env(prefix), stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True,
                                preexec_fn=fifo if priority else None)


def recorder_throughput(prefix, directory, stage_s, rates=RECORDER_RATES, priority=None):
    """
    Publish at increasing rates to a ``recorder`` process; count per topic in its bag.

    The publishers (this process, one node, CDR payloads with stamp = (stage + 1, sequence))
    cover the contract's data topics under a namespace of this run; the recorder is the
    installed executable recording the whole contract under that namespace (under SCHED_FIFO
    ``priority`` if given; the publishers never are). A warm-up stage
    (1 s at half the first rate) is not counted. After the last
    stage the recorder is stopped by SIGINT (it drains and closes the bag), the bag is read
    and each stage's count per topic is compared with what was published.
    """
    import rclpy
    from rclpy.node import Node
    from mr_adaptive_control import topics as T
    from mr_adaptive_control.bag import open_bag
    tag = ('fifo' if priority else 'other') + f'_{os.getpid()}'
    namespace = f'/bench_rec_{tag}'
    bag_dir = os.path.join(directory, f'recorder_bench_{tag}')
    payloads = _payloads()
    stages = []
    context = rclpy.Context()
    rclpy.init(context=context)
    node = None
    proc = None
    try:
        proc = _recorder_process(prefix, bag_dir, namespace,
                                 os.path.join(directory, f'recorder_{tag}.log'), priority)
        node = Node('bench_recorder_source', namespace=namespace, context=context,
                    start_parameter_services=False)
        pubs = [node.create_publisher(T.message_class(topic), name, topic.qos)
                for topic, name, _ in payloads]
        end = time.monotonic() + 30.0
        while time.monotonic() < end and not all(p.get_subscription_count() >= 1
                                                 for p in pubs):
            if proc.poll() is not None:
                raise RuntimeError(f'recorder exited with {proc.returncode}')
            time.sleep(0.05)
        if not all(p.get_subscription_count() >= 1 for p in pubs):
            raise RuntimeError('recorder not matched within 30 s')
        data = [p[2] for p in payloads]
        # warm-up (stage 0, not counted): the recorder's first chunk, first callbacks
        _publish_stage(pubs, data, rates[0] / 2, 1.0, 0)
        time.sleep(0.5)
        for stage, rate in enumerate(rates, start=1):
            cpu0 = _cpu_seconds(proc.pid)
            wall0 = time.monotonic()
            counts, achieved = _publish_stage(pubs, data, rate, stage_s, stage)
            time.sleep(1.0)                  # the recorder catches up
            stages.append({'target_msg_per_s': rate, 'achieved_msg_per_s': achieved,
                           'published': counts, 'recorder_cpu': _cpu_share(
                               proc.pid, cpu0, time.monotonic() - wall0)})
        _stop([proc], grace=10.0)
        if proc.returncode != 0:
            raise RuntimeError(f'recorder exited with {proc.returncode}')
    finally:
        if proc is not None:
            _stop([proc], grace=10.0)
        if node is not None:
            node.destroy_node()
        rclpy.shutdown(context=context)
    names = [namespace + '/' + name for _, name, _ in payloads]
    index = {name: i for i, name in enumerate(names)}
    got = [[0] * len(names) for _ in stages]
    for topic, _, _, data in open_bag(bag_dir).messages():
        stage = _STAMP.unpack_from(data, 4)[0] - 2           # stamp seconds = stage + 1
        if topic in index and 0 <= stage < len(stages):
            got[stage][index[topic]] += 1
    for stage, row in zip(stages, got):
        stage['recorded'] = row
        stage['dropped'] = sum(p - r for p, r in zip(stage['published'], row))
        stage['dropped_per_topic'] = {
            name: p - r for name, p, r in zip(names, stage['published'], row) if p != r}
    sustained = [s['achieved_msg_per_s'] for s in stages if s['dropped'] == 0]
    return {'topics': names, 'stage_seconds': stage_s, 'stages': stages,
            'sustained_zero_drop_msg_per_s': max(sustained) if sustained else 0.0}


def bag_bytes(directory, simulated):
    """Record a 1 kHz adaptive lockstep run into a bag; return its bytes per simulated s."""
    from mr_adaptive_control.bag import open_bag
    from mr_adaptive_control.scenario import DEFAULT_CONTROL_START, DEFAULT_TIME_SCALE
    from mr_adaptive_control.harness import run_graph
    run = run_graph('adaptive', {'excitation.time_scale': DEFAULT_TIME_SCALE,
                                 'excitation.delay': DEFAULT_CONTROL_START,
                                 'control_start': DEFAULT_CONTROL_START},
                    duration=simulated, bag_dir=os.path.join(directory, 'bag_bytes'))
    files = 0
    for root, _, names in os.walk(run.bag):
        files += sum(os.path.getsize(os.path.join(root, name)) for name in names)
    payload = 0
    messages = 0
    for _, _, _, data in open_bag(run.bag).messages():
        payload += len(data)
        messages += 1
    return {'simulated_s': simulated, 'rate_hz': 1000.0, 'compression': 'zstd',
            'bag_bytes': files, 'bytes_per_simulated_s': files / simulated,
            'payload_bytes_per_simulated_s': payload / simulated,
            'messages_per_simulated_s': messages / simulated,
            'ratio_to_payload': files / payload if payload else float('nan')}


# -- the table ---------------------------------------------------------------------------------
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


class _Table:
    """The real-time table: one line per row, printed as measured."""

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


def _durations(quick):
    """Return the measured seconds of each real-time row kind (shorter ones say why)."""
    if quick:
        return {'main': 3.0, 'floor': 2.0, 'fast': 2.0, 'fastest': 2.0, 'fast_floor': 1.0,
                'other': 2.0,
                'stage': 1.0, 'bag': 1.0, 'pingpong': 1.0, 'lockstep': 2.0, 'writer': 0.5}
    return {'main': 30.0, 'floor': 10.0, 'fast': 8.0, 'fastest': 5.0, 'fast_floor': 3.0,
            'other': 10.0,
            'stage': 3.0, 'bag': 5.0, 'pingpong': 2.0, 'lockstep': 5.0, 'writer': 1.0}


def run(quick=False, out=print, budget_s=None):
    """
    Measure the graph figures; print the tables through ``out``; return the results dict.

    ``budget_s``: wall seconds this part may take (default 270, quick 120); rows that would
    not fit are skipped with the reason.
    """
    budget = Budget(budget_s if budget_s is not None else (120.0 if quick else 270.0))
    d = _durations(quick)
    priority = rt_priority()
    prefix = install_prefix()
    work = tempfile.mkdtemp(prefix='mrac-bench-')
    _quiet(['plant', 'recorder', 'harness_recorder'] + list(CONTROLLERS))
    results = {'cores': os.cpu_count(), 'rate_hz': RATE_HZ, 'rates_hz': list(RATES_HZ),
               'real_time_seconds': d['main'], 'rt_priority': priority or '',
               'fastdds_profile': os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', ''),
               'goals': {k: {'p99_ms': v[0], 'late_share': v[1]} for k, v in GOALS.items()}}
    given = os.environ.get('MRAC_RT_PRIORITY')
    rt_text = 'SCHED_OTHER (not root, or MRAC_RT_PRIORITY=0)'
    if priority:
        rt_text = f'SCHED_FIFO priority {priority} (' + (
            f'MRAC_RT_PRIORITY={given})' if given else 'root, MRAC_RT_PRIORITY unset)')
    try:
        with idle_polling(halt_poll_ns()) as polled:
            results['guest_halt_poll'] = polled
            out(f'mrac bench, node graph: {results["cores"]} cores; real-time rows under '
                f'{rt_text}; guest halt polling {polled} (MRAC_HALT_POLL_NS); '
                f'FASTRTPS_DEFAULT_PROFILES_FILE={results["fastdds_profile"] or "unset"}')
            _lockstep_rows(out, results, d)
            table = _Table(out, results)
            out(f'real time, fully adaptive graph: {d["main"]:g} s at 1 kHz; {d["fast"]:g} s '
                f'at 2 kHz, {d["fastest"]:g} s at 5 kHz, the plain-rclpy floors '
                f'{d["floor"]:g} s at 1 kHz, {d["fast_floor"]:g} s above (shorter so that the '
                f'whole bench stays under 5 minutes); after {SETTLE_S:g} s of start-up, not '
                f'counted')
            table.header()
            # the recorder rows (measured: about 36 s in a full run)
            reserve = 2 * (3 * (d['stage'] + 1.2) + 8) + d['bag'] + 5
            _real_time_rows(table, results, d, priority, prefix, work, budget, reserve)
            _summary(out, results)
            _recorder_rows(out, results, d, prefix, work, budget, priority)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    results['graph_wall_s'] = time.monotonic() - budget.start
    return results


def _lockstep_rows(out, results, d):
    round_trips = pingpong_floor(d['pingpong'])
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
        speed, cpu = lockstep_speed(strategy, d['lockstep'], intra_process)
        key = f'lockstep_{strategy}' + ('' if intra_process else '_dds')
        results[key] = {'speed': speed, 'cpu_us_per_sample': cpu,
                        'ratio_to_floor': speed / floor, 'simulated_s': d['lockstep']}
        out(f'| {label} ({d["lockstep"]:g} simulated s) | {speed:.2f} | {cpu:.0f} | '
            f'{speed / floor:.2f} |')


def _real_time_rows(table, results, d, priority, prefix, work, budget, reserve):
    """Measure and print the real-time rows at each rate; the no-FIFO row last."""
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
            with scheduling(priority) as policy:
                floor = pipeline_floor(floor_s, rate, processes=layout == 'processes',
                                       priority=priority)
            floor['wall_s'] = time.monotonic() - began
            table.row(fkey, f'{tag}, plain-rclpy 4-hop pipeline, {label} (floor)', policy,
                      floor_s, floor)
            began = time.monotonic()
            try:
                with scheduling(priority) as policy:
                    if layout == 'composed':
                        graph = real_time_composed(seconds, rate)
                    else:
                        graph = real_time_processes(seconds, prefix, rate, priority, work,
                                                    *SEPARATE_PROCESSES)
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
            with scheduling(prio) as policy, idle_polling(poll) as polled:
                graph = real_time_processes(d['other'], prefix, RATE_HZ, prio, work,
                                            reliability, bundle)
        except RuntimeError as exc:
            table.skip(key, label, str(exc))
        else:
            floor = results.get('floor_pipeline_processes_1khz')
            table.row(key, label, policy if poll is None else f'{policy}, halt poll {polled}',
                      d['other'], graph, floor, 'processes')


def _summary(out, results):
    """Print and store the highest rate meeting each goal."""
    best = {}
    for layout in ('composed', 'processes'):
        met = [rate for rate in RATES_HZ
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


def _recorder_rows(out, results, d, prefix, work, budget, priority):
    """Measure and print the recorder's throughput and the bytes per simulated second."""
    out('| recorder | messages/s | dropped | recorder CPU | ratio to floor |')
    out('|---|---|---|---|---|')
    floor = writer_floor(d['writer'], work)
    results['floor_bag_writer_msg_per_s'] = floor
    out(f'| bag writer alone, no ROS, zstd (floor) | {floor:.0f} | - | - | 1.00 |')
    runs = [('recorder', priority), ('recorder_no_fifo', None)] if priority else [
        ('recorder', None)]
    for key, prio in runs:
        label = 'recorder process, ' + (f'SCHED_FIFO {prio}' if prio else 'SCHED_OTHER')
        if prefix is None:
            results[key] = {'skipped': 'not built'}
            out(f'| {label} | skipped: not built: run `make build` | | | |')
            continue
        if not budget.allows(len(RECORDER_RATES) * (d['stage'] + 1.2) + 8,
                             3 * d['bag'] + 8):
            results[key] = {'skipped': 'budget'}
            out(f'| {label} | skipped: the 5-minute budget ({budget.left():.0f} s left) '
                '| | | |')
            continue
        try:
            rec = recorder_throughput(prefix, work, d['stage'], priority=prio)
        except (RuntimeError, OSError) as exc:
            results[key] = {'skipped': str(exc)}
            out(f'| {label} | skipped: {exc} | | | |')
            continue
        rec['scheduling'] = f'SCHED_FIFO {prio}' if prio else 'SCHED_OTHER'
        results[key] = rec
        topics = len(rec['topics'])
        for stage in rec['stages']:
            out(f'| {label}: {stage["target_msg_per_s"]} msg/s asked over {topics} topics '
                f'for {rec["stage_seconds"]:g} s | {stage["achieved_msg_per_s"]:.0f} published '
                f'| {stage["dropped"]} of {sum(stage["published"])} | '
                f'{100 * stage["recorder_cpu"]:.0f} % | '
                f'{stage["achieved_msg_per_s"] / floor:.2f} |')
        sustained = rec['sustained_zero_drop_msg_per_s']
        out(f'| **{label}: sustained with zero drops** | {sustained:.0f} | 0 | - | '
            f'{sustained / floor:.2f} |')
    if not budget.allows(3 * d['bag'] + 5):
        results['bag_bytes'] = {'skipped': 'budget'}
        out(f'| bag of a 1 kHz adaptive run | skipped: the 5-minute budget '
            f'({budget.left():.0f} s left) | | | |')
        return
    bag = bag_bytes(work, d['bag'])
    results['bag_bytes'] = bag
    out('| bag of a 1 kHz adaptive lockstep run | bytes per simulated s | messages per '
        'simulated s | compression | ratio to CDR payload (floor) |')
    out('|---|---|---|---|---|')
    out(f'| {bag["simulated_s"]:g} simulated s, every contract topic | '
        f'{bag["bytes_per_simulated_s"]:.0f} | {bag["messages_per_simulated_s"]:.0f} | '
        f'{bag["compression"]} | {bag["ratio_to_payload"]:.2f} (payload '
        f'{bag["payload_bytes_per_simulated_s"]:.0f} B/s) |')


# -- the four-process row, repeated -------------------------------------------------------------
def rotated(items, i):
    """Return ``items`` started ``i`` places later (so no row always runs first or last)."""
    i %= len(items)
    return items[i:] + items[:i]


def series(runs, seconds=10.0, out=print):
    """
    Repeat the 1 kHz four-process row ``runs`` times, each after its plain-rclpy floor.

    Each run measures the floor, the graph, the graph in each of :data:`VARIANTS` and the
    graph without guest halt polling, back to back (each run starting one row later than the
    one before), all else under :func:`idle_polling`. On a virtual machine one row says
    little: the host's steal changes from minute to minute. This prints every row with its
    steal, then how many rows of each kind met the goal. Returns
    {'runs': [{'floor': row, 'graph': row, 'graph, best_effort': row, ...}, ...], 'met':
    {kind: count}, 'guest_halt_poll': text}.
    """
    prefix = install_prefix()
    if prefix is None:
        raise RuntimeError('not built: run `make build` first')
    priority = rt_priority()
    work = tempfile.mkdtemp(prefix='mrac-series-')
    _quiet(['plant'] + list(CONTROLLERS))
    measured = []

    def graph(reliability='reliable', bundle=False, poll=None):
        def measure():
            with idle_polling(poll):
                return real_time_processes(seconds, prefix, RATE_HZ, priority, work,
                                           reliability, bundle)
        return measure
    to_measure = {'floor': lambda: pipeline_floor(seconds, RATE_HZ, processes=True,
                                                  priority=priority),
                  'graph': graph()}
    to_measure.update((f'graph, {name}', graph(*variant)) for name, variant in VARIANTS.items())
    to_measure['graph, no halt polling'] = graph(poll=0)
    kinds = list(to_measure)
    try:
        with idle_polling(halt_poll_ns()) as polled:
            out(f'{runs} x ({seconds:g} s plain-rclpy four-process floor, then {seconds:g} s '
                f'each of the adaptive graph as four processes: default, '
                f'{", ".join(VARIANTS)}, default without halt polling) at 1 kHz, '
                f'{os.cpu_count()} cores, guest halt polling {polled}')
            out('| run | row | host steal | latency p50 / p99 / max (ms) | late | goal |')
            out('|---|---|---|---|---|---|')
            for i in range(runs):
                with scheduling(priority):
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
            'guest_halt_poll': polled}


def main(argv=None):
    """Run the graph benchmark alone: ``python -m mr_adaptive_control.bench_graph [--quick]``."""
    argv = sys.argv[1:] if argv is None else argv
    run(quick='--quick' in argv)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
