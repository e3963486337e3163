"""
The recorder: throughput of the ``recorder`` process, the bag writer's floor, bag bytes.

Throughput: this process publishes at increasing rates over the contract's data topics to
the installed ``recorder``; the bag it writes is read back and each stage's count per topic
is compared with what was published. The floor is the bag writer alone (no ROS) taking the
same payloads. Bag bytes: a lockstep run recorded through the graph, compared with the CDR
payload bytes of its messages.
"""

import os
import struct
import subprocess
import time

import rclpy
from rclpy.node import Node
from rclpy.serialization import serialize_message

from mr_adaptive_control import topics as T
from mr_adaptive_control.bag import open_bag
from mr_adaptive_control.bag.writer import BagWriter
from mr_adaptive_control.benchmarks import host
from mr_adaptive_control.benchmarks.children import installed_env, PACKAGE, stop
from mr_adaptive_control.harness import run_graph
from mr_adaptive_control.scenario import EL_CENTRO

#: Recorder stages: total messages/s across the contract's data topics.
RECORDER_RATES = (10000, 20000, 40000)
_STAMP = struct.Struct('<iI')


def _payloads():
    """Return [(contract topic, node-relative name, CDR bytes)] of realistic data messages."""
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
            cpu0 = host.cpu_seconds(proc.pid)
            wall0 = time.monotonic()
            counts, achieved = _publish_stage(pubs, data, rate, stage_s, stage)
            time.sleep(1.0)                  # the recorder catches up
            stages.append({'target_msg_per_s': rate, 'achieved_msg_per_s': achieved,
                           'published': counts, 'recorder_cpu': host.cpu_share(
                               proc.pid, cpu0, time.monotonic() - wall0)})
        stop([proc], grace=10.0)
        if proc.returncode != 0:
            raise RuntimeError(f'recorder exited with {proc.returncode}')
    finally:
        if proc is not None:
            stop([proc], grace=10.0)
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
    run = run_graph('adaptive', dict(EL_CENTRO), duration=simulated,
                    bag_dir=os.path.join(directory, 'bag_bytes'))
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


def recorder_rows(out, results, d, prefix, work, budget, priority):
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
