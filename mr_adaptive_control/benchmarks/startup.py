"""
``mrac bench --startup N``: how long an executable takes to appear in the ROS graph.

Each row starts one executable N times, exactly as ``ros2 run`` does, and measures the wall
time from ``exec`` until a probe node in this process sees its name in the graph (what
``ros2 node list --no-daemon`` asks), under one discovery setting: localhost only
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, what the tests use) and the ROS default (subnet,
multicast). The time includes the process's own start-up (Python imports, numba's cache, the
node's parameters) as well as discovery; a row of the same executable and a bare ``rclpy`` node
shows which of the two dominates. The probe and the executable share the setting and a fresh
domain per row.
"""

import contextlib
import os
import signal
import subprocess
import sys
import time

import numpy as np
import rclpy
from rclpy.node import Node

from mr_adaptive_control.harness import package_prefix

#: (label, environment) of the discovery settings measured.
SETTINGS = (
    ('localhost only', {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}),
    ('ROS default (subnet)', {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}),
)
#: A node with nothing of this package: the floor of the start-up time.
BARE_NODE = ("import rclpy, rclpy.node; rclpy.init(); n = rclpy.node.Node('bare_rclpy'); "
             'rclpy.spin(n)')
TIMEOUT_S = 60.0
_DISCOVERY_KEYS = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS', 'ROS_DOMAIN_ID')


def _visible_after(command, node_name, env, timeout):
    """Start ``command``; return the seconds until ``node_name`` is in the graph (or None)."""
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    probe = Node('startup_probe', context=context, start_parameter_services=False)
    start = time.monotonic()
    proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    seen = None
    try:
        while time.monotonic() - start < timeout and proc.poll() is None:
            if any(name == node_name for name, _ in probe.get_node_names_and_namespaces()):
                seen = time.monotonic() - start
                break
            time.sleep(0.005)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        probe.destroy_node()
        rclpy.shutdown(context=context)
    return seen


@contextlib.contextmanager
def _discovery(variables, domain):
    """Set the discovery variables (and the domain) in os.environ; restore them after."""
    saved = {key: os.environ.pop(key, None) for key in _DISCOVERY_KEYS}
    os.environ.update(variables, ROS_DOMAIN_ID=str(domain))
    try:
        yield dict(os.environ)
    finally:
        for key, value in saved.items():
            os.environ.pop(key, None)
            if value is not None:
                os.environ[key] = value


def run(count, executables=('plant', 'inverse_controller')):
    """Measure every setting x executable ``count`` times; print a table; return the dict."""
    prefix = package_prefix()
    commands = [('bare rclpy node', [sys.executable, '-c', BARE_NODE], 'bare_rclpy')]
    commands += [(exe, [os.path.join(prefix, 'lib', 'mr_adaptive_control', exe),
                        '--ros-args', '-p', 'duration:=0.0'], exe) for exe in executables]
    base_domain = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    results = []
    print(f'mrac bench --startup: {os.cpu_count()} cores, {count} starts per row,'
          ' seconds from exec until the node is in the graph')
    print('| discovery | executable | min | median | max | not seen |')
    print('|---|---|---|---|---|---|')
    for row, (setting, variables) in enumerate(SETTINGS):
        # a domain per setting, so no participant of an earlier row is still being discovered
        with _discovery(variables, (base_domain + row) % 101 + 1) as env:
            for label, command, node_name in commands:
                times = [_visible_after(command, node_name, env, TIMEOUT_S)
                         for _ in range(count)]
                seen = np.array([t for t in times if t is not None])
                cells = ([f'{np.min(seen):.2f}', f'{np.median(seen):.2f}',
                          f'{np.max(seen):.2f}'] if seen.size else ['-', '-', '-'])
                print(f'| {setting} | {label} | ' + ' | '.join(cells)
                      + f' | {count - seen.size} |')
                results.append({'discovery': setting, 'executable': label,
                                'seconds': [None if t is None else float(t) for t in times]})
    return {'startup': results}
