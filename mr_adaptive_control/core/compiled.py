"""
The offline closed loop of :mod:`runner`, compiled: one numba loop over the samples.

Sample by sample it does what the runner's Python loop does -- the plant measures at t_k, the
controller turns the sample into a voltage, the plant applies it over [t_k, t_k+1] -- through
the very kernels the classes' methods call (the plant's ``_measure`` and ``_step``,
``identifier_update``, ``reference_update``, ``lqg_update``, ``clipped_voltage``,
``inverse_update``, the observer's ``observe`` and the telemetry writers), on the objects' own
state vectors. So both loops give the same numbers, bit for bit, and leave the plant and the
controller in the same state.

Sensor noise, a lab's sensor errors and a faulty :class:`VoltageLink` are drawn up front,
before the loop, from their own generators (:meth:`SensorNoise.draw`, :meth:`LabSensors.draw`,
:meth:`VoltageLink.draw_drops`): the same numbers in the same order as the Python loop draws
them sample by sample, and the generators end in the same state. The controller sees the noisy
sample (the stroke and its rate recomputed from the noisy x and x' as :meth:`Plant.measure`
does) or the lab's reading (as :meth:`LabSensors.read` makes it: NaN where the lab does not
measure), the histories keep the true one; the link's delay line runs in the loop and its
contents, held command and drop count are written back.

It covers a plant with a ground motion sampled on its grid (with any :class:`SensorNoise` or
the :class:`LabSensors` set, and any link), driven by the controllers of ``strategies.py``:
:class:`ConstantVoltage`, :class:`ClippedOptimalController` on an :class:`LQGForceCommand`,
and :class:`InverseControlLoop` of an :class:`AdaptiveIdentifier`, an
:class:`InverseVoltageController` and an :class:`AdaptiveReferenceController` or
:class:`LQGForceCommand` force law, that loop also read through a :class:`StateObserver`
(:class:`ObservedController`; its telemetry's estimated stroke rate is the one ``observe``
writes into the sample, held over the samples it rejects, as the observer's ``stroke_rate``
of its unchanged estimate is). The classes must be exactly these (a subclass may change
``update``); :func:`loop_for` returns None for anything else and the runner keeps its Python
loop.
"""

import numpy as np

from mr_adaptive_control.core.adaptive import InverseControlLoop
from mr_adaptive_control.core.identifier import (AdaptiveIdentifier, ESTIMATE_FIELDS,
                                                 identifier_estimate, identifier_telemetry,
                                                 identifier_update)
from mr_adaptive_control.core.inverse import (force_range, inverse_update,
                                              InverseVoltageController, voltage_command)
from mr_adaptive_control.core.jit import kernel
from mr_adaptive_control.core.lqg import (clipped_voltage, ClippedOptimalController,
                                          lqg_telemetry, LQG_TELEMETRY_NAMES, lqg_update,
                                          LQGForceCommand)
from mr_adaptive_control.core.observer import observe, ObservedController, StateObserver
from mr_adaptive_control.core.plant import (_layout, _measure, _step, ground_sample,
                                            LabSensors, SensorNoise)
from mr_adaptive_control.core.reference import (AdaptiveReferenceController, reference_telemetry,
                                                reference_update, TELEMETRY_NAMES)
from mr_adaptive_control.core.signals import (ConstantVoltage, SAMPLE_FORCE, SAMPLE_GROUND,
                                              SAMPLE_RATE, SAMPLE_STROKE, SAMPLE_T,
                                              SAMPLE_VOLTAGE, SAMPLE_X)

#: Voltage laws of the loop: a constant, clipped-optimal on LQG, inverse (14) of a force law.
CONSTANT, CLIPPED, INVERSE = 0, 1, 2
#: Force laws of the inverse loop.
REFERENCE, LQG = 0, 1
#: What the controller sees: the true sample, the ideal set's noisy one, the lab's reading.
EXACT, NOISY, LAB = 0, 1, 2

_FORCE_LAWS = {AdaptiveReferenceController: (REFERENCE, len(TELEMETRY_NAMES)),
               LQGForceCommand: (LQG, len(LQG_TELEMETRY_NAMES))}
_UNUSED = np.zeros(1)


@kernel(inline='always')
def _force_law(kind, state, p, sample, low, high, telemetry):
    """Return f_c of the force law ``kind`` for the sample; write its telemetry."""
    if kind == REFERENCE:
        fc = reference_update(state, p, sample, low, high)
        reference_telemetry(state, telemetry)
    else:
        fc = lqg_update(state, p, sample)
        lqg_telemetry(state, p, telemetry)
    return fc


@kernel(inline='always')
def _noisy_sample(model, sample, bias, noisy, noise, j, seen):
    """
    Write the sample the controller sees, ``sample`` made noisy as by Plant.measure, to seen.

    The channels' entries get their bias, then those in ``noisy`` row j of ``noise``; the
    stroke and its rate are -gamma^T x and -gamma^T x' of the noisy x, x' as the structure's
    numpy dot gives them: summed from 0.0, and with at most two non-zero entries of gamma,
    +-1, in any order the same bits.
    """
    n, _, _, _, _, _, gamma, _ = _layout(model)
    for i in range(sample.size):
        seen[i] = sample[i]
    seen[SAMPLE_GROUND] += bias[SAMPLE_GROUND]
    seen[SAMPLE_FORCE] += bias[SAMPLE_FORCE]
    for i in range(SAMPLE_X, sample.size):
        seen[i] += bias[i]
    for c in range(noisy.size):
        seen[noisy[c]] += noise[j, c]
    stroke = 0.0
    rate = 0.0
    for i in range(n):
        stroke += model[gamma + i] * seen[SAMPLE_X + i]
        rate += model[gamma + i] * seen[SAMPLE_X + n + i]
    seen[SAMPLE_STROKE] = -stroke
    seen[SAMPLE_RATE] = -rate


@kernel(inline='always')
def _lab_sample(sample, indices, bias, resolution, noise, j, seen):
    """
    Write the lab's reading of ``sample`` to seen, as :meth:`LabSensors.read` makes it.

    Entry c of ``indices`` reads its true value + its bias + row j of ``noise``, rounded to a
    multiple of its resolution when that is positive (``np.round``, half to even as numpy's);
    t and the voltage are copied, every other entry is NaN.
    """
    for i in range(seen.size):
        seen[i] = np.nan
    seen[SAMPLE_T] = sample[SAMPLE_T]
    seen[SAMPLE_VOLTAGE] = sample[SAMPLE_VOLTAGE]
    for c in range(indices.size):
        value = sample[indices[c]] + bias[c] + noise[j, c]
        if resolution[c] > 0.0:
            value = np.round(value / resolution[c]) * resolution[c]
        seen[indices[c]] = value


@kernel(inline='always')
def _transmit(voltage, lost, line, in_line, link_state):
    """
    :meth:`VoltageLink.transmit` on arrays; return the command the damper acts on now.

    ``line`` holds the commands in transit, oldest first, ``in_line`` whether each is one
    (False: lost); ``link_state`` is [held command, commands lost], updated in place.
    """
    if lost:
        link_state[1] += 1.0
    if line.size:
        arrived, present = line[0], in_line[0]
        for i in range(line.size - 1):
            line[i] = line[i + 1]
            in_line[i] = in_line[i + 1]
        line[-1] = voltage
        in_line[-1] = not lost
    else:
        arrived, present = voltage, not lost
    if present:
        link_state[0] = arrived
    return link_state[0]


@kernel
def _closed_loop(model_id, model, settings, s, d, energy, work, ground, voltage, start,
                 sensors, link, observer, law, force_law, constant, identifier, force_state,
                 force_params, out_state, out_params, x, xd, abs_acc, scalars, applied,
                 telemetry):
    """
    Run ``applied.size`` samples from sample ``start``, in place on the states.

    The plant: its damper's model id, its model vector (see :mod:`plant`), ``settings`` (dt,
    substeps, control_start, fail-safe voltage, v_max), its state s, d, energy and step
    scratch ``work``, and ``voltage``, the one applied before the first sample. ``sensors``:
    (EXACT, NOISY or LAB, then as :func:`_noisy_sample` or :func:`_lab_sample` read them: bias,
    entries, resolution (LAB only), noise), of :meth:`SensorNoise.draw` or
    :meth:`LabSensors.draw`; ``link``: (whether faulty, lost per sample, line, in_line,
    link_state) of :func:`_transmit`. ``observer``: (whether the controller reads through a
    :class:`StateObserver`, its state and parameter vectors, its estimated stroke rate before
    the first sample). The controller: ``law`` (with ``constant`` its voltage or v_max),
    ``force_law``, and the (state, parameters) vectors of the identifier, the force law and
    the voltage law. Row j of x, xd, abs_acc, scalars (x''_g, f, stroke, stroke rate) and
    applied, and column j of telemetry, receive sample start + j (the true response). Return
    (last applied voltage, rejected voltages).
    """
    dt, substeps, control_start, fail_safe, v_max = settings
    ident_state, ident_params = identifier
    sensor_kind, bias, entries, resolution, noise = sensors
    faulty, lost, line, in_line, link_state = link
    observing, observer_state, observer_params, estimated_rate = observer
    n = s.size // 2
    sample = np.empty(SAMPLE_X + 3 * n)
    # what the sensors give: the sample itself, or its noisy copy or lab reading
    seen = np.empty(sample.size) if sensor_kind != EXACT else sample
    # what the controller reads: that, or the observer's estimate written into it
    read = np.empty(sample.size) if observing else seen
    # the controller's telemetry; the observer's estimated stroke rate follows it
    row = np.empty(telemetry.shape[0] - 1 if observing else telemetry.shape[0])
    # the inverse loop's telemetry: the force law's, the identifier's, then v_c
    width = row.size - len(ESTIMATE_FIELDS) - 1
    rejected = 0
    for j in range(applied.size):
        k = start + j
        ag = ground_sample(ground, k)
        _measure(model_id, model, s, d, voltage, k * dt, ag, sample, work)
        if sensor_kind == NOISY:
            _noisy_sample(model, sample, bias, entries, noise, j, seen)
        elif sensor_kind == LAB:
            _lab_sample(sample, entries, bias, resolution, noise, j, seen)
        if observing and observe(observer_state, observer_params, seen, read):
            # the observer's stroke_rate: that of its estimate, held over rejected samples
            # (-gamma^T x' summed from 0.0, as the property's numpy dot: see _noisy_sample)
            estimated_rate = read[SAMPLE_RATE]
        if law == CONSTANT:
            command = constant
        elif law == CLIPPED:
            fc = _force_law(LQG, force_state, force_params, read, -np.inf, np.inf, row)
            command = clipped_voltage(fc, read, constant, force_params)
            out_state[0] = command
            row[-1] = command
        else:
            identifier_update(ident_state, ident_params, read)
            theta_at, z_hat, eps, sigma_1 = identifier_estimate(ident_state)
            low, high = force_range(out_params, read[SAMPLE_RATE], ident_state, theta_at,
                                    z_hat, eps, sigma_1)
            # the force law writes row[:width], the identifier row[width:-1]
            # the LQG law filters the sensors itself: it reads the sample as measured
            fc = _force_law(force_law, force_state, force_params,
                            seen if force_law == LQG else read, low, high, row)
            identifier_telemetry(ident_state, row, width)
            command = inverse_update(out_state, out_params, fc, read[SAMPLE_RATE],
                                     ident_state, theta_at, z_hat, eps, sigma_1)
            row[-1] = voltage_command(out_state)
        for i in range(row.size):
            telemetry[i, j] = row[i]
        if observing:
            telemetry[row.size, j] = estimated_rate
        for i in range(n):
            x[j, i] = sample[SAMPLE_X + i]
            xd[j, i] = sample[SAMPLE_X + n + i]
            abs_acc[j, i] = sample[SAMPLE_X + 2 * n + i]
        scalars[j, 0] = sample[SAMPLE_GROUND]
        scalars[j, 1] = sample[SAMPLE_FORCE]
        scalars[j, 2] = sample[SAMPLE_STROKE]
        scalars[j, 3] = sample[SAMPLE_RATE]
        if faulty:
            command = _transmit(command, lost[j], line, in_line, link_state)
        voltage, bad = _step(model_id, model, s, d, energy, work, dt, substeps, control_start,
                             fail_safe, v_max, k, command, ag, ground_sample(ground, k + 1))
        rejected += bad
        applied[j] = voltage
    return voltage, rejected


def _controller_arrays(controller):
    """
    Return the loop's description of ``controller``, or None if the loop does not cover it.

    The description: (voltage law, force law, constant, telemetry width, the (state,
    parameters) vectors of the identifier, the force law and the voltage law, and the
    StateObserver the controller reads through or None).
    """
    if type(controller) is ObservedController:
        inner = _controller_arrays(controller.controller)
        if (inner is None or inner[-1] is not None
                or type(controller.observer) is not StateObserver):
            return None
        law, force_law, constant, width, *vectors, _ = inner
        return (law, force_law, constant, width + 1, *vectors, controller.observer)
    unused = (_UNUSED, _UNUSED)
    kind = type(controller)
    if kind is ConstantVoltage:
        return CONSTANT, REFERENCE, controller.voltage, 0, unused, unused, unused, None
    if kind is ClippedOptimalController and type(controller.command) is LQGForceCommand:
        command = controller.command
        return (CLIPPED, LQG, controller.v_max, len(LQG_TELEMETRY_NAMES) + 1, unused,
                (command._state, command._params), (controller._state, _UNUSED), None)
    if (kind is not InverseControlLoop or type(controller.identifier) is not AdaptiveIdentifier
            or type(controller.inverse) is not InverseVoltageController
            or type(controller.force_law) not in _FORCE_LAWS):
        return None
    law, ident, inverse = controller.force_law, controller.identifier, controller.inverse
    force_law, width = _FORCE_LAWS[type(law)]
    return (INVERSE, force_law, 0.0, width + len(ESTIMATE_FIELDS) + 1,
            (ident._state, ident._params), (law._state, law._params),
            (inverse._state, inverse._params), None)


def _sensor_arrays(noise, n, steps):
    """
    Return the loop's ``sensors`` for the next ``steps`` samples of ``n`` floors (drawn now).

    (kind, bias, entries, resolution, noise): a :class:`LabSensors`' draw (LAB), or a
    :class:`SensorNoise`'s (NOISY, no resolution; EXACT, nothing drawn, without noise or
    bias).
    """
    if isinstance(noise, LabSensors):
        return (LAB, *noise.draw(n, steps))
    bias, noisy, draws = noise.draw(n, steps if noise.active else 0)
    return NOISY if noise.active else EXACT, bias, noisy, _UNUSED, draws


def loop_for(plant, controller):
    """
    Return a function of ``steps`` that runs the compiled loop, or None if it does not apply.

    The function runs from the plant's and the controller's current state, leaves both as the
    runner's Python loop would (the plant's sensor noise and link included: their generators
    advanced by the same draws, the link's line, held command and drop count), and returns
    the histories (t, x, xd, abs_acc, scalars, voltage) as that loop builds them and the
    telemetry as {name: history}, the names in the order of ``controller.telemetry()``.
    None: a ground motion the plant cannot sample on its grid (one without ``time``), sensors
    neither a :class:`SensorNoise` nor a :class:`LabSensors`, or a controller the module doc
    does not list.
    """
    arrays = _controller_arrays(controller)
    if (arrays is None or plant._ground_samples is None
            or not (isinstance(plant.noise, SensorNoise) or type(plant.noise) is LabSensors)):
        return None
    (law, force_law, constant, width, identifier, (force_state, force_params), out,
     observer) = arrays
    names = list(controller.telemetry())
    if len(names) != width:
        return None
    settings = (plant.dt, plant.substeps, plant.control_start, plant.fail_safe_voltage,
                plant.damper.v_max)

    def run(steps):
        n = plant.structure.n
        x, xd, abs_acc = np.empty((steps, n)), np.empty((steps, n)), np.empty((steps, n))
        scalars, voltage = np.empty((steps, 4)), np.empty(steps)
        telemetry = np.empty((width, steps))
        start = plant.k
        noise, link = plant.noise, plant.link
        sensors = _sensor_arrays(noise, n, steps)
        observing = observer is not None
        observed = ((True, observer._state, observer._params, observer.stroke_rate)
                    if observing else (False, _UNUSED, _UNUSED, 0.0))
        line = np.array([0.0 if v is None else v for v in link._line], dtype=float)
        in_line = np.array([v is not None for v in link._line], dtype=bool)
        link_state = np.array([link._held, link.dropped], dtype=float)
        faulty = not link.perfect
        lost = link.draw_drops(steps if faulty else 0)
        applied, rejected = _closed_loop(
            plant.damper.model_id, plant._model, settings, plant.state, plant.damper_state,
            plant.energy, plant._work, plant._ground_samples, plant.voltage, start, sensors,
            (faulty, lost, line, in_line, link_state), observed, law, force_law,
            float(constant),
            identifier, force_state, force_params, out[0], out[1], x, xd, abs_acc, scalars,
            voltage, telemetry)
        plant.voltage = float(applied)
        plant.rejected_voltages += int(rejected)
        plant.k += steps
        link._line = [float(v) if present else None for v, present in zip(line, in_line)]
        link._held = float(link_state[0])
        link.dropped = int(link_state[1])
        t = (start + np.arange(steps)) * plant.dt
        return (t, x, xd, abs_acc, scalars, voltage), dict(zip(names, telemetry))
    return run
