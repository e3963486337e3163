"""The launch-free harness: lockstep plant == offline runner, clean teardown, fail-safe."""

import numpy as np
import pytest

from mr_adaptive_control import builders
from mr_adaptive_control.core import runner
from mr_adaptive_control.core.signals import ConstantVoltage
from mr_adaptive_control.harness import Graph, live_threads
from mr_adaptive_control.nodes.diagnostics import ERROR, OK, WARN

FIELDS = ('x', 'xd', 'abs_acc', 'ground_acc', 'force', 'voltage', 'stroke', 'stroke_rate')
SCENARIO = {'duration': 0.5, 'excitation.time_scale': 5.0, 'control_start': 0.1}


def _assert_equal_runs(graph_result, offline):
    for field in FIELDS:
        a, b = getattr(graph_result, field), getattr(offline, field)
        assert a.shape == b.shape, field
        scale = max(float(np.max(np.abs(b))), 1e-300)
        assert float(np.max(np.abs(a - b))) <= 1e-9 * scale, field


@pytest.mark.ros
def test_lockstep_plant_with_constant_voltage_equals_the_offline_runner():
    with Graph(['plant', 'constant_voltage'], params=SCENARIO,
               node_params={'constant_voltage': {'voltage': 1.0}}) as graph:
        graph.run(timeout=120.0)
        result = graph.result()
        values = dict(graph.nodes['plant'].params)
        counters = graph.plant.counters()
    assert counters['on_time'] == 500 and counters['timeouts'] == 0
    offline = runner.run(builders.build_plant(values, 1e-3), ConstantVoltage(1.0), 0.5)
    _assert_equal_runs(result, offline)
    # before control_start the plant applies the fail-safe 0 V whatever it is sent
    assert np.all(result.voltage[:100] == 0.0) and np.all(result.voltage[100:] == 1.0)


@pytest.mark.ros
def test_many_graphs_in_one_process_leak_no_threads_or_nodes():
    before = live_threads()
    for voltage in (0.0, 2.25):
        with Graph(['plant', 'constant_voltage'], params=dict(SCENARIO, duration=0.05),
                   node_params={'constant_voltage': {'voltage': voltage}}) as graph:
            graph.run(timeout=60.0)
            assert graph.plant.finished
        assert graph.context is None and graph.nodes == {}
    assert live_threads() == before


@pytest.mark.ros
def test_unknown_node_is_refused_and_cleaned_up():
    with pytest.raises(ValueError, match='unknown node'):
        Graph(['plant', 'no_such_node'])


@pytest.mark.ros
def test_lockstep_timeout_is_reported_and_fails_safe():
    with Graph(['plant'], params=dict(SCENARIO, duration=0.003, lockstep_timeout=0.05),
               ) as graph:
        graph.run(timeout=30.0)
        counters = graph.plant.counters()
        graph.spin(0.2)
        diags = graph.diagnostics
    assert counters['timeouts'] == 3 and counters['fail_safe_samples'] == 3
    assert any(level == 2 and 'lockstep timeout' in msg for _, _, level, msg in diags)


@pytest.mark.ros
@pytest.mark.slow
def test_real_time_controller_loss_gives_fail_safe_within_timeout_and_recovery():
    """Remove the voltage source mid-run: 0 V after at most 3 held periods, ERROR, recovery."""
    from mr_adaptive_control.nodes.constant_voltage import ConstantVoltageNode
    params = {'rate_hz': 200.0, 'excitation.time_scale': 5.0}
    with Graph(['plant', 'constant_voltage'], params=params, lockstep=False,
               node_params={'constant_voltage': {'voltage': 2.0}}) as graph:
        graph.run(duration=1.0)
        plant = graph.plant
        node = graph.nodes.pop('constant_voltage')
        graph.executor.remove_node(node)
        node.destroy_node()
        held_before = plant.held
        graph.spin(0.5)
        assert plant.fail_safe_samples > 0
        assert plant.held - held_before <= plant.timeout_periods
        assert plant.diag.level == ERROR and 'fail-safe' in plant.diag.reason
        # restart: a new controller brings the plant back
        restarted = ConstantVoltageNode(context=graph.context, use_global_arguments=False,
                                        parameter_overrides=_overrides(params))
        graph.nodes['constant_voltage'] = restarted
        graph.executor.add_node(restarted)
        on_time = plant.on_time
        graph.spin(2.0)
        assert plant.on_time > on_time + 50
        # recovered: no fail-safe any more (a loaded machine may add the plant's real-time WARN)
        assert plant.diag.level == OK or (plant.diag.level == WARN
                                          and 'real time not kept' in plant.diag.reason), (
            plant.diag.reason)


def _overrides(params):
    from rclpy.parameter import Parameter
    values = dict(params, voltage=2.0, lockstep=False)
    return [Parameter(k, value=v) for k, v in values.items()]


def test_processes_never_block_a_child_that_writes_more_than_a_pipe_holds(tmp_path):
    # A node that logs more than a pipe's 64 kB must not freeze (a real-time run froze so).
    from mr_adaptive_control.harness import Processes
    script = tmp_path / 'chatty'
    script.write_text('#!/bin/sh\nhead -c 1000000 /dev/zero | tr "\\0" x >&2\necho done\n')
    script.chmod(0o755)
    with Processes(prefix=str(tmp_path), grace=1.0) as procs:
        procs.executable = lambda exe: str(tmp_path / exe)
        proc = procs.start('chatty')
        assert proc.wait(timeout=20.0) == 0
        text = procs.log('chatty')
        assert len(text) == 1_000_000 + len('done\n') and text.endswith('done\n')
        log_dir = procs.log_dir
    assert not (tmp_path / log_dir).exists()        # the temporary logs went with it
