"""
The real-time plant counts the periods it did not keep and says so on ``/diagnostics``.

A plant and a constant-voltage node composed in one process (on time voltages, so the plant's
status is OK while real time is kept) spin for a wall-clock window. At a rate this machine
keeps nothing is counted; with a step that takes 2.5 periods every tick overruns, the timer
skips the periods it could not run, the counters match wall periods minus ticks, and the
status is WARN with the counters among the published values.
"""

import time

import pytest
from rclpy.parameter import Parameter

from mr_adaptive_control.nodes.constant_voltage import ConstantVoltageNode
from mr_adaptive_control.nodes.diagnostics import OK, WARN
from mr_adaptive_control.nodes.plant import PlantNode
from mr_adaptive_control.nodes.runner import make_executor

pytestmark = pytest.mark.ros

WINDOW_S = 1.5


def _run(context, rate_hz, slow_step_s=0.0, duration=0.0):
    """Spin plant + constant voltage for WINDOW_S; return (plant, published statuses, ticks/s)."""
    shared = {'rate_hz': rate_hz, 'diagnostics_period': 0.25}
    overrides = dict(shared, autostart=False, duration=duration, control_start=0.0)
    kwargs = {'context': context, 'use_global_arguments': False,
              'start_parameter_services': False}
    plant = PlantNode(parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
                      **kwargs)
    voltage = ConstantVoltageNode(
        parameter_overrides=[Parameter(k, value=v) for k, v in shared.items()], **kwargs)
    statuses = []
    publish = plant.diag.pub.publish
    plant.diag.pub.publish = lambda msg: (statuses.extend(msg.status), publish(msg))
    if slow_step_s:
        step = plant.plant.step
        plant.plant.step = lambda value: (time.sleep(slow_step_s), step(value))
    executor = make_executor(context)
    try:
        for node in (plant, voltage):
            executor.add_node(node)
        plant.start()
        end = time.monotonic() + WINDOW_S
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        elapsed = time.monotonic() - plant._first_tick
        plant.diag.publish()
        return plant, statuses, elapsed
    finally:
        executor.shutdown(timeout_sec=1.0)
        voltage.destroy_node()
        plant.destroy_node()


def test_a_rate_kept_counts_nothing(context):
    plant, statuses, _ = _run(context, 50.0)
    counters = plant.counters()
    assert plant.plant.k > 0.8 * WINDOW_S * 50.0, counters
    assert counters['skipped_periods'] == 0 and counters['overruns'] == 0, counters
    assert plant.diag.level == OK, plant.diag.reason


def test_a_step_longer_than_a_period_is_counted_and_warned(context):
    rate = 100.0
    plant, statuses, elapsed = _run(context, rate, slow_step_s=2.5 / rate)
    counters = plant.counters()
    ticks = plant._ticks
    # every tick overran; the timer ran about one period in three (2.5 periods each, skipped
    # up to the next period boundary) and the rest are skipped
    assert counters['overruns'] >= ticks, counters
    # counted at the start of the last tick; the window ends up to one slow tick and one wait
    # for the next period boundary (3.5 periods) later
    missed = elapsed * rate - ticks
    assert -0.5 <= missed - counters['skipped_periods'] <= 3.5, (counters, elapsed)
    assert counters['skipped_periods'] >= ticks, counters
    assert counters['longest_tick_ms'] >= 25.0, counters
    assert plant.diag.level == WARN and 'real time not kept' in plant.diag.reason
    last = statuses[-1]
    values = {kv.key: kv.value for kv in last.values}
    assert last.level == WARN and 'real time not kept at 100 Hz' in last.message
    assert int(values['skipped_periods']) == counters['skipped_periods']
    assert int(values['overruns']) == counters['overruns']


def test_a_run_that_ends_while_real_time_is_not_kept_still_reports_finished(context):
    """The last tick's overrun is counted, but the run's end is the status, not a WARN."""
    rate = 100.0
    plant, statuses, _ = _run(context, rate, slow_step_s=2.5 / rate, duration=0.3)
    assert plant.finished and plant.counters()['overruns'] > 0, plant.counters()
    assert plant.diag.level == OK and plant.diag.reason.startswith('finished'), (
        plant.diag.reason)
