"""
The managed nodes' lifecycle, driven through the standard lifecycle services.

- In one process: a constant-voltage node started with ``lifecycle.autostart: false`` and a
  test node in the same context, whose clients call ``/<node>/change_state`` and
  ``/<node>/get_state``: nothing is published before activate, the voltage after it, the
  fail-safe voltage exactly once on deactivate (and WARN on /diagnostics), nothing while
  inactive, control again after a second activate, and after cleanup no subscription, no
  voltage and /diagnostics still alive.
- In separate processes: the installed ``inverse_controller`` executable with
  ``-p lifecycle.autostart:=false`` stays unconfigured until the test configures and
  activates it; it answers a sample, and deactivate puts the fail-safe voltage on
  /damper/voltage.
- A lockstep plant deactivated mid-run publishes nothing and steps no further; activated
  again it goes on with the voltage that came meanwhile and finishes without a timeout.
- Without services: a configuration the builders refuse fails configure (unconfigured,
  ERROR naming the parameter) or, with autostart, raises from the constructor; ``compute``
  returns the outputs' values and needs no publisher.

Every wait is bounded; the executable is ended by PID.
"""

import math
import time

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from mr_adaptive_control import topics as T
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.harness import Probe, Processes
from mr_adaptive_control.nodes.diagnostics import ERROR
from mr_adaptive_control.nodes.managed import FAILURE, SUCCESS
from mr_adaptive_control.nodes.runner import make_executor

pytestmark = pytest.mark.ros

VOLTAGE = 1.5
FAIL_SAFE = 0.5
TIMEOUT = 20.0
#: a plausible identifier estimate (theta_1..5, physical parameters, z, f, eps, trace)
ESTIMATE = [300.0, 10.0, 6e5, 1440.0, 200.0, 250.0, 8.0, 1000.0, 600.0, 170.0, 0.0, 0.0, 0.0,
            1.0]
CONFIGURE, ACTIVATE = Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE
DEACTIVATE, CLEANUP = Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_CLEANUP
#: /diagnostics levels as received (integers)
OK, WARN = 0, 1


def _measurement(k, rate=1000.0):
    return Measurement(t=k / rate, x=np.zeros(3), xd=np.array([0.01, 0.0, 0.0]),
                       abs_acc=np.zeros(3), ground_acc=0.0, force=0.0, stroke=0.0,
                       stroke_rate=0.01, voltage=0.0)


def _stamp(k, rate=1000.0):
    return T.SampleClock.from_rate(rate).stamp(k)


class Lifecycle:
    """Clients of a node's ``change_state`` and ``get_state``; ``spin(until, timeout)``."""

    def __init__(self, node, name, spin_until):
        self.change = node.create_client(ChangeState, f'/{name}/change_state')
        self.get = node.create_client(GetState, f'/{name}/get_state')
        self.spin_until = spin_until

    def _call(self, client, request):
        assert self.spin_until(client.service_is_ready, TIMEOUT), client.srv_name
        future = client.call_async(request)
        assert self.spin_until(future.done, TIMEOUT), f'no answer from {client.srv_name}'
        return future.result()

    def state(self):
        """Return the node's state label (unconfigured, inactive, active, finalized)."""
        return self._call(self.get, GetState.Request()).current_state.label

    def transition(self, transition_id):
        """Ask for a transition; return whether it succeeded."""
        return self._call(self.change, ChangeState.Request(
            transition=Transition(id=transition_id))).success


class _Tester:
    """The test side in the node's context: sensor publishers, voltage and status records."""

    def __init__(self, context, executor):
        self.node = rclpy.create_node('lifecycle_tester', context=context,
                                      start_parameter_services=False)
        self.executor = executor
        executor.add_node(self.node)
        self.pubs = {topic.name: self.node.create_publisher(
            T.message_class(topic), T.node_name_of(topic), T.sample_qos(topic))
            for topic in T.MEASUREMENT_TOPICS}
        self.voltages = []
        self.statuses = []
        self.voltage_sub = self.node.create_subscription(
            JointState, T.node_name_of(T.VOLTAGE),
            lambda msg: self.voltages.append((T.stamp_to_ns(msg.header.stamp) // 1_000_000,
                                              msg.position[0])), T.sample_qos(T.VOLTAGE))
        self.node.create_subscription(
            T.message_class(T.DIAGNOSTICS), T.DIAGNOSTICS.name,
            lambda msg: self.statuses.extend((s.name, _level(s.level), s.message)
                                             for s in msg.status), T.DIAGNOSTICS.qos)

    def spin_until(self, predicate, timeout):
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                return bool(predicate())
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def matched(self):
        return (all(pub.get_subscription_count() >= 1 for pub in self.pubs.values())
                and self.voltage_sub.get_publisher_count() >= 1)

    def sample(self, k):
        for name, msg in T.measurement_messages(_measurement(k), _stamp(k)).items():
            self.pubs[name].publish(msg)


def _level(level):
    return int.from_bytes(level, 'little') if isinstance(level, bytes) else int(level)


def test_one_process_configure_activate_deactivate_activate_cleanup(context):
    from mr_adaptive_control.nodes.constant_voltage import ConstantVoltageNode
    node = ConstantVoltageNode(context=context, use_global_arguments=False, parameter_overrides=[
        Parameter('lifecycle.autostart', value=False), Parameter('lockstep', value=True),
        Parameter('voltage', value=VOLTAGE), Parameter('fail_safe_voltage', value=FAIL_SAFE),
        Parameter('diagnostics_period', value=0.2)])
    executor = make_executor(context)
    executor.add_node(node)
    tester = _Tester(context, executor)
    name = node.get_fully_qualified_name()
    life = Lifecycle(tester.node, node.get_name(), tester.spin_until)

    def statuses():
        return [(level, message) for who, level, message in tester.statuses if who == name]

    def feed(ks, wanted):
        before = len(tester.voltages)
        for k in ks:
            tester.sample(k)
        tester.spin_until(lambda: len(tester.voltages) >= before + wanted, TIMEOUT)
        if not wanted:
            tester.spin(0.5)                # what would come, has come
        return tester.voltages[before:]

    try:
        assert life.state() == 'unconfigured'
        assert tester.voltage_sub.get_publisher_count() == 0 and not node.outputs
        assert feed([0], 0) == []
        assert tester.spin_until(lambda: (OK, 'unconfigured') in statuses(), TIMEOUT)

        assert life.transition(CONFIGURE) and life.state() == 'inactive'
        assert tester.spin_until(tester.matched, TIMEOUT), 'sensor topics not matched'
        assert feed([1, 2], 0) == []                            # inactive: nothing published

        assert life.transition(ACTIVATE) and life.state() == 'active'
        assert feed(range(3, 8), 5) == [(k, VOLTAGE) for k in range(3, 8)]

        assert life.transition(DEACTIVATE) and life.state() == 'inactive'
        tester.spin(0.5)
        assert tester.voltages[-1] == (8, FAIL_SAFE)            # the sample the plant waits for
        assert [v for _, v in tester.voltages].count(FAIL_SAFE) == 1
        reason = f'inactive: fail-safe voltage {FAIL_SAFE:g} V published'
        assert tester.spin_until(lambda: (WARN, reason) in statuses(), TIMEOUT), statuses()
        assert feed(range(8, 12), 0) == []                      # inactive: samples ignored

        assert life.transition(ACTIVATE) and life.state() == 'active'
        assert feed(range(12, 15), 3) == [(k, VOLTAGE) for k in range(12, 15)]

        assert life.transition(DEACTIVATE) and life.transition(CLEANUP)
        assert life.state() == 'unconfigured'
        assert not node.outputs and node.core is None
        assert not [sub for sub in node.subscriptions if 'structure' in sub.topic_name]
        # nothing of the intra-process delivery is left (a configure makes it anew)
        assert not [pub for pub in node.publishers if '_mrac_intra' in pub.topic_name]
        assert not [sub for sub in node.subscriptions if '_mrac_intra' in sub.topic_name]
        assert tester.spin_until(lambda: tester.voltage_sub.get_publisher_count() == 0,
                                 TIMEOUT)
        assert feed(range(15, 18), 0) == []
        seen = len(statuses())
        assert tester.spin_until(lambda: len(statuses()) >= seen + 2, TIMEOUT)   # periodic
        assert statuses()[-1] == (OK, 'unconfigured')
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        tester.node.destroy_node()


def test_separate_processes_the_node_waits_unconfigured_then_is_driven_by_the_services(
        install_prefix, ros_env, tmp_path):
    published = [T.STRUCTURE_STATE.name, T.FORCE_COMMAND.name, T.DAMPER_ESTIMATE.name]
    params = {'lifecycle.autostart': False, 'lockstep': True, 'fail_safe_voltage': FAIL_SAFE}
    with Processes(prefix=install_prefix, env=ros_env, log_dir=tmp_path) as procs, Probe(
            topics=[T.VOLTAGE.name, T.DIAGNOSTICS.name], publish=published) as probe:
        procs.start('inverse_controller', params=params)
        life = Lifecycle(probe.node, 'inverse_controller', probe.spin_until)

        def voltages():
            return [(T.stamp_to_ns(msg.header.stamp) // 1_000_000, msg.position[0])
                    for _, msg in probe.messages(T.VOLTAGE.name)]

        def sample(k):
            stamp = _stamp(k)
            state = T.measurement_messages(_measurement(k), stamp)[T.STRUCTURE_STATE.name]
            probe.publish(T.STRUCTURE_STATE.name, state)
            probe.publish(T.FORCE_COMMAND.name, T.scalar_wrench(stamp, 200.0))
            probe.publish(T.DAMPER_ESTIMATE.name,
                          T.vector_message(stamp, T.ESTIMATE_NAMES(), ESTIMATE))

        assert probe.spin_until(life.get.service_is_ready, 60.0), procs.log(
            'inverse_controller')[-2000:]
        assert life.state() == 'unconfigured'
        probe.spin(1.0)
        assert probe.publisher_count(T.VOLTAGE.name) == 0 and not voltages()

        assert life.transition(CONFIGURE) and life.state() == 'inactive'
        assert probe.spin_until(lambda: probe.publisher_count(T.VOLTAGE.name) >= 1 and all(
            probe.subscription_count(name) >= 1 for name in published), TIMEOUT)
        sample(0)
        probe.spin(0.5)
        assert not voltages()                                   # inactive: nothing published

        assert life.transition(ACTIVATE) and life.state() == 'active'
        sample(1)
        assert probe.spin_until(lambda: voltages(), TIMEOUT), procs.log('inverse_controller')
        (k, computed), = voltages()
        assert k == 1 and 0.0 <= computed <= 2.25 and computed != FAIL_SAFE

        assert life.transition(DEACTIVATE) and life.state() == 'inactive'
        assert probe.spin_until(lambda: len(voltages()) >= 2, TIMEOUT)
        probe.spin(0.3)
        assert voltages()[1:] == [(2, FAIL_SAFE)]
        reason = f'inactive: fail-safe voltage {FAIL_SAFE:g} V published'
        assert probe.spin_until(lambda: any(
            name.endswith('/inverse_controller') and (level, message) == (WARN, reason)
            for _, name, level, message, _ in probe.diagnostics()), TIMEOUT)
        assert procs.stop('inverse_controller') == 0


def test_a_refused_configuration_fails_configure_or_the_autostarting_constructor(context):
    from mr_adaptive_control.nodes.damper_identifier import DamperIdentifierNode
    refused = Parameter('identifier.sigma_1_max', value=5.0)        # below sigma_1_min
    node = DamperIdentifierNode(context=context, use_global_arguments=False,
                                parameter_overrides=[
                                    refused, Parameter('lifecycle.autostart', value=False)])
    try:
        assert node.trigger_configure() == FAILURE
        assert not node.configured and node.core is None and not node.outputs
        assert node.diag.level == ERROR
        assert 'identifier.sigma_1_max must be > sigma_1_min' in node.diag.reason
        assert node.set_parameters([Parameter('identifier.sigma_1_max', value=1e4)])[
            0].successful
        assert node.trigger_configure() == SUCCESS and node.configured
    finally:
        node.destroy_node()
    with pytest.raises(ConfigError, match='identifier.sigma_1_max must be > sigma_1_min'):
        DamperIdentifierNode('refused', context=context, use_global_arguments=False,
                             parameter_overrides=[refused])


def test_compute_returns_the_outputs_and_publishes_nothing(context):
    from mr_adaptive_control.nodes.inverse_controller import InverseControllerNode
    node = InverseControllerNode(context=context, use_global_arguments=False,
                                 parameter_overrides=[
                                     Parameter('fail_safe_voltage', value=FAIL_SAFE)])
    try:
        for output in node.outputs:
            output.pub = None                   # a publish would fail
        meas = _measurement(0)
        parts = {T.FORCE_COMMAND.name: 200.0, T.DAMPER_ESTIMATE.name: (ESTIMATE, ())}
        (voltage,) = node.compute(0, meas, parts, frozenset())
        assert math.isfinite(voltage) and 0.0 <= voltage <= 2.25
        parts[T.DAMPER_ESTIMATE.name] = (ESTIMATE[:5], ())
        assert node.compute(1, meas, parts, frozenset()) == (
            'malformed /damper/estimate: 5 positions (wanted 14)')
        assert [output.topic for output in node.outputs] == [T.VOLTAGE]
        assert node.voltage_output.fail_safe == FAIL_SAFE
    finally:
        node.destroy_node()


def test_a_deactivated_lockstep_plant_pauses_and_resumes_where_it_was():
    from mr_adaptive_control.harness import Graph
    with Graph(['plant', 'constant_voltage'], params={'duration': 0.2},
               node_params={'constant_voltage': {'voltage': VOLTAGE}}) as graph:
        graph.start()
        plant = graph.plant
        end = time.monotonic() + TIMEOUT
        while plant.plant.k < 50 and time.monotonic() < end:
            graph.executor.spin_once(timeout_sec=0.02)
        assert plant.trigger_deactivate() == SUCCESS
        paused = plant.plant.k
        graph.spin(0.5)
        assert plant.plant.k == paused and not plant.finished
        assert plant.diag.reason == f'inactive: paused at sample {paused}'
        assert plant.trigger_activate() == SUCCESS
        graph.run(timeout=TIMEOUT)
        counters = plant.counters()
    assert counters['k'] == plant.steps == 200
    assert counters['timeouts'] == 0 and counters['on_time'] == 200
