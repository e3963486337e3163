"""
Property tests (hypothesis) on every node's update path: bad input never escapes as bad output.

The update path of a node is what turns incoming messages into outputs. Here it is driven
exactly as the executor drives it, without spinning DDS: each node is created in a fresh
``rclpy.Context`` and its subscription callbacks (``Subscription.callback``: raw CDR in, the
node's own decoders, :class:`SampleAssembler`, ``compute``) are called directly with CDR
payloads packed by the contract's encoders; its publishers are replaced by recorders. The
real-time watchdog (``SampleNode._watch``) and the plant's timer tick (``PlantNode._tick``)
are called as the steady-clock timers would.

For any sequence of samples -- finite, non-finite, huge, out of order, duplicated, off the
sample grid, malformed (wrong vector lengths) or not CDR at all -- in lockstep and in real
time:

- no exception escapes a callback;
- every voltage published (``/damper/voltage``, the plant's ``/damper/applied_voltage``) is
  finite and inside [0, v_max];
- the node's algorithm state (identifier θ̂M, Γ, ẑ; reference θ̂S, filter states; inverse
  voltage; LQG estimate; the plant's structure and damper state) stays finite.

Also the sample assembler alone: emitted stamps strictly increase, each emitted sample has
every required input, the pending set stays bounded.
"""

import math
import time

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

from mr_adaptive_control import cdr
from mr_adaptive_control import topics as T
from mr_adaptive_control.nodes.assembler import NEW_TIMELINE_SAMPLES, SampleAssembler

N_FLOORS = 3
V_MAX = 2.25
DT_NS = 1_000_000          # 1 kHz, the nodes' default rate
SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])

# -- values ----------------------------------------------------------------------------------
#: finite of every size, and the non-finite ones
FLOATS = st.one_of(
    st.floats(min_value=-1.0, max_value=1.0),
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, 1.7976931348623157e308,
                     -1.7976931348623157e308, math.inf, -math.inf, math.nan]),
)
#: plausible physical values, so that some samples go through the whole algorithm
SMALL = st.floats(min_value=-0.05, max_value=0.05)


#: the stamp of an event: mostly a handful of nearby samples (so duplicates, gaps and
#: out-of-order arrivals are common), sometimes off the grid, negative or far ahead
STAMPS = st.one_of(
    st.integers(min_value=0, max_value=12).map(lambda k: k * DT_NS),
    st.integers(min_value=0, max_value=12).map(lambda k: k * DT_NS + 1),
    st.sampled_from([-DT_NS, 10 ** 6 * DT_NS, (2 ** 31 - 1) * 1_000_000_000]),
)


# -- CDR payloads of the contract topics ------------------------------------------------------
_STATE = cdr.JointStateEncoder(T.floor_names(N_FLOORS) + [T.STROKE_NAME], 'ground',
                               n_velocity=N_FLOORS + 1)
_STATE_SHORT = cdr.JointStateEncoder(T.floor_names(1) + [T.STROKE_NAME], 'ground',
                                     n_velocity=1)          # malformed: velocity too short
_ACC = cdr.JointStateEncoder(T.floor_names(N_FLOORS), 'ground')
_ACC_LONG = cdr.JointStateEncoder(T.floor_names(N_FLOORS + 2), 'ground')
_SCALAR = cdr.Vector3StampedEncoder('damper')
_VOLTAGE = cdr.JointStateEncoder([T.VOLTAGE_NAME])
_EMPTY = cdr.JointStateEncoder([])
_ESTIMATE = cdr.JointStateEncoder(T.ESTIMATE_NAMES())
_ESTIMATE_SHORT = cdr.JointStateEncoder(T.ESTIMATE_NAMES()[:5])
_BUNDLE = cdr.JointStateEncoder(T.bundle_names(N_FLOORS), 'ground')
_BUNDLE_SHORT = cdr.JointStateEncoder(T.bundle_names(N_FLOORS)[:-1], 'ground')


def _stamp_ok(ns):
    """Return ``ns`` clamped into what a builtin_interfaces/Time (int32 sec) can carry."""
    return max(min(ns, (2 ** 31 - 1) * 1_000_000_000), -(2 ** 31) * 1_000_000_000)


def _payload(topic, ns, values, variant):
    """Return the CDR of ``topic`` stamped ``ns`` carrying ``values`` (variant: malformed)."""
    ns = _stamp_ok(ns)
    if variant == 'garbage':    # a little-endian CDR header, then a truncated body
        return b'\x00\x01\x00\x00' + b'\xff' * 7
    if topic == T.STRUCTURE_STATE.name:
        if variant == 'short':
            return _STATE_SHORT.encode(ns, values[:2], values[2:3])
        return _STATE.encode(ns, values[:N_FLOORS + 1], values[N_FLOORS + 1:])
    if topic == T.STRUCTURE_ACCELERATION.name:
        if variant == 'short':
            return _ACC_LONG.encode(ns, (values * 2)[:N_FLOORS + 2])
        return _ACC.encode(ns, values[:N_FLOORS])
    if topic in (T.APPLIED_VOLTAGE.name, T.VOLTAGE.name):
        if variant == 'short':
            return _EMPTY.encode(ns, ())
        return _VOLTAGE.encode(ns, values[:1])
    if topic == T.STRUCTURE_MEASUREMENT.name:
        values = (list(values) * 2)[:_BUNDLE.n_position]
        if variant == 'short':
            return _BUNDLE_SHORT.encode(ns, values[:-1])
        return _BUNDLE.encode(ns, values)
    if topic == T.DAMPER_ESTIMATE.name:
        values = (list(values) * 2)[:len(T.ESTIMATE_NAMES())]
        if variant == 'short':
            return _ESTIMATE_SHORT.encode(ns, values[:5])
        return _ESTIMATE.encode(ns, values)
    return _SCALAR.encode(ns, values[0])


#: a node reads the five sensor topics or, with ``sensor_bundle``, /structure/measurement;
#: the events of the topics it does not subscribe to are not delivered
_TOPICS = [t.name for t in T.MEASUREMENT_TOPICS] + [
    T.STRUCTURE_MEASUREMENT.name, T.FORCE_COMMAND.name, T.DAMPER_ESTIMATE.name]
#: a plausible identifier estimate (theta_1..5, physical parameters, z, f, eps, trace)
_BASE_ESTIMATE = [300.0, 10.0, 6e5, 1440.0, 200.0, 250.0, 8.0, 1000.0, 600.0, 170.0, 0.0,
                  0.0, 0.0, 1.0]

#: one sample of the plant as the node may see it: the stamp moves on by ``step`` samples
#: (0: duplicate, < 0: out of order, > 1: a gap), mostly plausible values with some of any
#: size or non-finite, inputs dropped, one topic malformed, off the grid or not CDR at all,
#: and sometimes the watchdog timer firing ``watchdog`` s after the last sample
SAMPLE = st.fixed_dictionaries({
    'step': st.sampled_from([1] * 8 + [0, -1, -4, 2, 7]),
    'values': st.lists(st.one_of(SMALL, SMALL, SMALL, FLOATS), min_size=8, max_size=8),
    'drop': st.one_of(st.just(frozenset()), st.just(frozenset()),
                      st.frozensets(st.sampled_from(_TOPICS), max_size=2)),
    'variant': st.sampled_from(['ok'] * 10 + ['short', 'garbage', 'off_grid', 'far']),
    'bad_topic': st.sampled_from(_TOPICS),
    'watchdog': st.one_of(st.none(), st.none(), st.none(), st.floats(0.0, 0.05)),
})
#: samples, then pairs of message positions swapped (arrival order across topics)
EVENTS = st.tuples(st.lists(SAMPLE, min_size=1, max_size=25),
                   st.lists(st.tuples(st.integers(0, 10 ** 4), st.integers(0, 10 ** 4)),
                            max_size=10)).map(lambda drawn: _events(*drawn))


def _events(samples, swaps):
    """Return the message and timer events of ``samples`` with ``swaps`` applied."""
    events = []
    k = -1
    for sample in samples:
        k = max(0, k + sample['step'])
        for topic in _TOPICS:
            if topic in sample['drop']:
                continue
            variant = sample['variant'] if topic == sample['bad_topic'] else 'ok'
            ns = k * DT_NS
            if variant == 'off_grid':
                ns += 1
            elif variant == 'far':
                ns = (2 ** 31 - 1) * 1_000_000_000 if k % 2 else -DT_NS
            values = sample['values']
            if topic == T.DAMPER_ESTIMATE.name:
                values = [b * (1.0 + values[i % len(values)]) if math.isfinite(
                    values[i % len(values)]) else values[i % len(values)]
                    for i, b in enumerate(_BASE_ESTIMATE)]
            events.append((topic, ns, values, variant))
        if sample['watchdog'] is not None:
            events.append(('watchdog', sample['watchdog']))
    for i, j in swaps:
        i, j = i % len(events), j % len(events)
        events[i], events[j] = events[j], events[i]
    return events


def _good_sample(k, rng):
    """Return the events of one complete, plausible sample k (every topic)."""
    values = list(rng.normal(0.0, 0.005, 2 * (N_FLOORS + 1)))
    events = [(topic, k * DT_NS, values, 'ok') for topic in _TOPICS]
    events[-1] = (T.DAMPER_ESTIMATE.name, k * DT_NS, list(_BASE_ESTIMATE), 'ok')
    return events


# -- recorders and node construction ---------------------------------------------------------
class _Recorder:
    """Stands for a publisher: keeps every payload."""

    def __init__(self):
        self.sent = []

    def publish(self, data):
        self.sent.append(data)

    def voltages(self):
        """Return the position[0] of every JointState payload (NaN when empty)."""
        decode = cdr.JointStateDecoder().decode
        out = []
        for data in self.sent:
            _, position, _ = decode(data)
            out.append(position[0] if position else math.nan)
        return out


@pytest.fixture(scope='module')
def context():
    """Yield one rclpy Context for the module's nodes (nothing is spun)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=None,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


def _node(context, cls, **params):
    kwargs = {'context': context, 'use_global_arguments': False,
              'start_parameter_services': False,
              'parameter_overrides': [Parameter(k, value=v) for k, v in params.items()]}
    return cls(**kwargs)


def _finite(*arrays):
    """Return whether every value of ``arrays`` is finite."""
    return all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays)


def _identifier_state(core):
    return (core.theta_s, core.gamma_s, core.z_hat, core.voltage_state,
            core.estimate.as_vector())


def _reference_state(core):
    return (core.theta, core.q, core.deficiency_error, core.xi, core.force_command, core.phi)


def _inverse_state(core):
    return (core.voltage, core.voltage_unclipped)


def _lqg_state(core):
    command, clipped = core
    state = [command._estimate, command.force_command, command._last_force]
    if clipped is not None:
        state.append(clipped.voltage)
    return tuple(state)


def _node_cases():
    from mr_adaptive_control.nodes.constant_voltage import ConstantVoltageNode
    from mr_adaptive_control.nodes.damper_identifier import DamperIdentifierNode
    from mr_adaptive_control.nodes.inverse_controller import InverseControllerNode
    from mr_adaptive_control.nodes.lqg_controller import LQGControllerNode
    from mr_adaptive_control.nodes.reference_controller import ReferenceControllerNode
    return {
        'damper_identifier': (DamperIdentifierNode, {}, _identifier_state),
        'reference_controller': (ReferenceControllerNode, {}, _reference_state),
        'inverse_controller': (InverseControllerNode, {}, _inverse_state),
        'lqg_controller': (LQGControllerNode, {}, _lqg_state),
        'clipped_optimal': (LQGControllerNode, {'voltage_law': 'clipped_optimal'},
                            _lqg_state),
        'constant_voltage': (ConstantVoltageNode, {'voltage': 2.0}, lambda core: ()),
        'damper_identifier, sensor_bundle': (DamperIdentifierNode, {'sensor_bundle': True},
                                             _identifier_state),
        'reference_controller, sensor_bundle': (
            ReferenceControllerNode, {'sensor_bundle': True}, _reference_state),
        'inverse_controller, sensor_bundle': (InverseControllerNode, {'sensor_bundle': True},
                                              _inverse_state),
    }


NODE_CASES = ['damper_identifier', 'reference_controller', 'inverse_controller',
              'lqg_controller', 'clipped_optimal', 'constant_voltage',
              'damper_identifier, sensor_bundle', 'reference_controller, sensor_bundle',
              'inverse_controller, sensor_bundle']


def _drive(node, events, recorders):
    """Feed ``events`` through the node's subscription callbacks and watchdog."""
    callbacks = {sub.topic_name: sub.callback for sub in node._subs}
    for event in events:
        if event[0] == 'watchdog':
            if node.voltage_output is not None and not node.lockstep:
                if node.last_sample_wall is not None:
                    node.last_sample_wall = time.monotonic() - event[1]
                node._watch()
            continue
        topic, ns, values, variant = event
        callback = callbacks.get(topic)
        if callback is not None:
            callback(_payload(topic, ns, values, variant))


def _check_node(node, state_of, recorders):
    voltages = recorders['voltage'].voltages() if 'voltage' in recorders else []
    bad = [v for v in voltages if not (math.isfinite(v) and 0.0 <= v <= V_MAX)]
    assert not bad, f'voltages outside [0, {V_MAX}]: {bad[:5]}'
    state = state_of(node.core)
    assert _finite(*state), f'non-finite state {state}'


@pytest.mark.ros
@pytest.mark.parametrize('lockstep', [False, True], ids=['real_time', 'lockstep'])
@pytest.mark.parametrize('case', NODE_CASES)
def test_any_input_sequence_keeps_voltage_in_range_and_state_finite(case, lockstep, context):
    """Any message sequence: no exception, voltages in [0, v_max], finite algorithm state."""
    cls, params, state_of = _node_cases()[case]

    @SETTINGS
    @given(events=EVENTS, seed=st.integers(0, 2 ** 16), good_first=st.integers(0, 4),
           fail_safe=st.sampled_from([0.0, 0.5]))
    def run(events, seed, good_first, fail_safe):
        node = _node(context, cls, lockstep=lockstep, fail_safe_voltage=fail_safe, **params)
        try:
            recorders = {output.topic.name: _Recorder() for output in node.outputs}
            for output in node.outputs:
                output.pub = recorders[output.topic.name]
            if node.voltage_output is not None:
                recorders['voltage'] = node.voltage_output.pub
            # some plausible samples first, so the bad ones hit a running algorithm
            rng = np.random.default_rng(seed)
            warm = [e for k in range(good_first) for e in _good_sample(k, rng)]
            _drive(node, warm + events, recorders)
            _check_node(node, state_of, recorders)
            # and it still works: good samples far from all that become the timeline (one
            # alone is implausible) and give a valid output
            first = 10 ** 7 + 1
            for k in range(first, first + NEW_TIMELINE_SAMPLES):
                _drive(node, _good_sample(k, rng), recorders)
            _check_node(node, state_of, recorders)
            assert node.last_k == k, f'good samples {first}..{k} after it were not processed'
        finally:
            node.destroy_node()

    run()


@pytest.mark.ros
@pytest.mark.parametrize('lockstep', [False, True], ids=['real_time', 'lockstep'])
def test_plant_any_voltage_sequence_applies_a_voltage_in_range(lockstep, context):
    """Any /damper/voltage sequence and ticks: applied voltage in [0, v_max], finite plant."""
    from mr_adaptive_control.nodes.plant import PlantNode
    voltage_event = st.tuples(st.just('voltage'), STAMPS, FLOATS,
                              st.sampled_from(['ok'] * 8 + ['short', 'garbage']))
    tick = st.tuples(st.just('tick'))
    events = st.lists(st.one_of(voltage_event, tick, tick), min_size=1, max_size=80)

    @SETTINGS
    @given(events=events, fail_safe=st.sampled_from([0.0, 0.5]))
    def run(events, fail_safe):
        node = _node(context, PlantNode, lockstep=lockstep, autostart=False,
                     fail_safe_voltage=fail_safe, control_start=0.0, duration=0.0,
                     **{'excitation.time_scale': 5.0})
        try:
            sensors = [_Recorder() for _ in node._sensor_pubs]
            node._sensor_pubs = tuple(sensors)
            node.start()
            for event in events:
                if event[0] == 'tick':
                    if not lockstep:
                        node._tick()
                    continue
                # stamps relative to the plant's current sample, so on-time ones are common
                _, ns, value, variant = event
                ns = node.plant.k * DT_NS + ns - 6 * DT_NS if ns >= 0 else ns
                node._on_voltage(_payload(T.VOLTAGE.name, ns, [value], variant))
            applied = sensors[T.MEASUREMENT_TOPICS.index(T.APPLIED_VOLTAGE)].voltages()
            bad = [v for v in applied if not (math.isfinite(v) and 0.0 <= v <= V_MAX)]
            assert not bad, f'applied voltages outside [0, {V_MAX}]: {bad[:5]}'
            plant = node.plant
            assert _finite(plant.state, plant.damper_state, plant.voltage), plant.state
            meas = plant.measure()
            assert _finite(meas.x, meas.xd, meas.abs_acc, meas.force, meas.voltage)
        finally:
            node.destroy_node()

    run()


# -- the sample assembler alone --------------------------------------------------------------
ASM_EVENTS = st.lists(st.tuples(st.sampled_from(['a', 'b', 'c', 'd', 'x']),
                                st.one_of(st.integers(0, 30).map(lambda k: k * DT_NS),
                                          st.integers(-5, 10 ** 9))),
                      max_size=300)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(events=ASM_EVENTS, hold=st.booleans(), max_pending=st.integers(1, 8),
       max_jump=st.sampled_from([None, 3, 20]))
def test_assembler_emits_each_sample_once_in_order_with_its_required_inputs(
        events, hold, max_pending, max_jump):
    """
    Any arrival order: k strictly increase within a run, required inputs present, bounded.

    With a ``max_jump``, an emitted sample is that far from the one before only after a
    resynchronisation.
    """
    clock = T.SampleClock(DT_NS * 1e-9)
    out = []
    asm = SampleAssembler(clock, ['a', 'b'], ['c', 'd'],
                          lambda k, parts, held: out.append((k, dict(parts), held)),
                          hold=hold, max_pending=max_pending, max_jump=max_jump,
                          on_timeline=lambda event, *_: out.append(event))
    for topic, ns in events:
        asm.put(topic, ns, (topic, ns))
        assert len(asm.pending) <= max_pending + 1
    runs = [[]]
    for item in out:
        if item == 'new_run':
            runs.append([])
        elif item != 'implausible':
            runs[-1].append(item)
    for run in runs:
        ks = [item[0] for item in run if item != 'resync']
        assert ks == sorted(set(ks)), ks
        if max_jump is not None:
            for before, item in zip(run, run[1:]):
                if item != 'resync' and before != 'resync':
                    assert item[0] - before[0] <= max_jump, (before[0], item[0])
    out = [item for run in runs for item in run if item != 'resync']
    for k, parts, held in out:
        assert {'a', 'b'} <= set(parts), (k, parts)
        assert set(parts) == {'a', 'b', 'c', 'd'}, (k, parts)
        for topic, value in parts.items():
            if topic in held:
                assert value[1] < k * DT_NS, (k, topic, value)   # a held, older value
            else:
                assert value == (topic, k * DT_NS), (k, topic, value)
        if not hold:
            assert not held
    assert asm.emitted == len(out)
    assert asm.off_grid == sum(1 for _, ns in events if ns < 0 or ns % DT_NS)
    assert asm.unknown == sum(1 for topic, ns in events
                              if topic == 'x' and ns >= 0 and not ns % DT_NS)


def test_assembler_never_holds_a_secondary_input_from_a_later_sample():
    """A sample flushed with held inputs gets values stamped before it, or is dropped."""
    clock = T.SampleClock(DT_NS * 1e-9)
    out = []
    asm = SampleAssembler(clock, ['a', 'b'], ['c', 'd'],
                          lambda k, parts, held: out.append((k, dict(parts), held)), hold=True)
    for topic, k in (('a', 1), ('b', 1), ('c', 5), ('d', 5), ('a', 2), ('b', 2)):
        asm.put(topic, k * DT_NS, (topic, k))
    # c and d exist only from sample 5 on: samples 1 and 2 cannot hold them
    assert all(parts[topic][1] < k for k, parts, held in out for topic in held), out
    assert asm.dropped >= 1
