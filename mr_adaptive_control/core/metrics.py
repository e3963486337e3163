"""
Response and identification metrics on sampled time histories (SI units).

Time histories are numpy arrays with time along axis 0: shape (N,) for one signal or
(N, n) for one column per floor / channel.
"""

import math

import numpy as np

from mr_adaptive_control.core import validation as check


def peak(x, axis=0):
    """Return max |x| over time (axis ``axis``), per column."""
    return np.max(np.abs(np.asarray(x, dtype=float)), axis=axis)


def rms(x, axis=0):
    """Return the root mean square over time (axis ``axis``), per column."""
    x = np.asarray(x, dtype=float)
    return np.sqrt(np.mean(x * x, axis=axis))


def _columns(name, value, rows=None):
    """Return ``value`` as a finite (N, n) array; a 1-D input becomes one column."""
    arr = check.finite_array(name, value)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise check.ConfigError(f'{name} must be 1-D or 2-D (time along axis 0), '
                                f'got shape {arr.shape}')
    if rows is not None and arr.shape[0] != rows:
        raise check.ConfigError(f'{name} must have {rows} samples, got {arr.shape[0]}')
    return arr


def interstory_drift(x):
    """
    Return the story drifts (N, n) of floor displacements relative to the ground (N, n).

    Drift of story 1 is floor 1 minus the ground (0); of story i, floor i minus floor i-1.
    """
    x = _columns('x', x)
    return np.diff(x, axis=1, prepend=0.0)


def tracking_nrmse(force, force_command):
    """Return RMS(force - force_command) / RMS(force_command), or nan if the command is 0."""
    force = check.finite_array('force', force)
    force_command = check.finite_array('force_command', force_command, force.shape)
    scale = float(rms(force_command, axis=None))
    if scale == 0.0:
        return math.nan
    return float(rms(force - force_command, axis=None)) / scale


def _floats(values):
    """Return a list of plain Python floats."""
    return [float(v) for v in np.ravel(values)]


def response_metrics(time, x, abs_acc, force, force_command=None, voltage=None,
                     start_time=0.0):
    """
    Return a JSON-ready dict of the response measures of one run.

    ``x`` (N, n) floor displacements relative to the ground (m), ``abs_acc`` (N, n)
    absolute floor accelerations (m/s^2), ``force`` (N,) damper force (N), optional
    ``force_command`` (N,) desired force (N) and ``voltage`` (N,) command voltage (V). Only
    samples with ``time >= start_time`` count, e.g. to skip the settling time before a
    delayed quake. Per-floor lists: ``peak_abs_accel``, ``rms_abs_accel``, ``peak_drift``,
    ``rms_drift``, ``peak_displacement``, ``rms_displacement``; scalars:
    ``peak_damper_force``, ``rms_damper_force``, ``peak_force_command``,
    ``force_tracking_nrmse``, ``voltage_min``, ``voltage_max``. Values are Python floats;
    a measure whose input is None, or which is undefined (NRMSE of an all-zero command),
    is None.
    """
    time = check.finite_array('time', time)
    if time.ndim != 1:
        raise check.ConfigError(f'time must be 1-D, got shape {time.shape}')
    start_time = check.finite('start_time', start_time)
    rows = time.size
    keep = time >= start_time
    if not np.any(keep):
        raise check.ConfigError(f'no samples at or after start_time = {start_time!r} s '
                                f'(last time {time[-1] if rows else None!r})')
    x = _columns('x', x, rows)[keep]
    abs_acc = _columns('abs_acc', abs_acc, rows)[keep]
    force = _columns('force', force, rows)[keep]
    drift = interstory_drift(x)
    result = {
        'peak_abs_accel': _floats(peak(abs_acc)),
        'rms_abs_accel': _floats(rms(abs_acc)),
        'peak_drift': _floats(peak(drift)),
        'rms_drift': _floats(rms(drift)),
        'peak_displacement': _floats(peak(x)),
        'rms_displacement': _floats(rms(x)),
        'peak_damper_force': float(peak(force, axis=None)),
        'rms_damper_force': float(rms(force, axis=None)),
        'peak_force_command': None,
        'force_tracking_nrmse': None,
        'voltage_min': None,
        'voltage_max': None,
    }
    if force_command is not None:
        command = _columns('force_command', force_command, rows)[keep]
        if command.shape != force.shape:
            raise check.ConfigError(f'force_command must have the shape of force '
                                    f'{force.shape}, got {command.shape}')
        nrmse = tracking_nrmse(force, command)
        result['peak_force_command'] = float(peak(command, axis=None))
        result['force_tracking_nrmse'] = None if math.isnan(nrmse) else nrmse
    if voltage is not None:
        volts = _columns('voltage', voltage, rows)[keep]
        result['voltage_min'] = float(np.min(volts))
        result['voltage_max'] = float(np.max(volts))
    return result


def h1_frf(input_signal, output_signals, fs, nperseg=None):
    """
    Return (freq, H, coherence): the H1 estimate H = Pxy / Pxx of each output.

    ``input_signal`` (N,), ``output_signals`` (N,) or (N, nout), sampled at ``fs`` Hz.
    Welch averaging (``scipy.signal.welch`` / ``csd``, Hann window, 50 % overlap) with
    segments of ``nperseg`` samples (None: scipy's default, 256 or the whole record if
    shorter). ``H`` is complex of shape (nfreq, nout) and ``coherence`` the ordinary
    coherence |Pxy|^2 / (Pxx Pyy) of the same shape; bins where the input has no power
    give nan.
    """
    u = check.finite_array('input_signal', input_signal)
    if u.ndim != 1:
        raise check.ConfigError(f'input_signal must be 1-D, got shape {u.shape}')
    y = _columns('output_signals', output_signals, u.size)
    fs = check.positive('fs', fs)
    if nperseg is not None:
        nperseg = check.positive_int('nperseg', nperseg)
    # here, not at the top: scipy.signal takes ~0.6 s to import, which every node would pay
    import scipy.signal
    freq, pxx = scipy.signal.welch(u, fs=fs, nperseg=nperseg)
    _, pyy = scipy.signal.welch(y, fs=fs, nperseg=nperseg, axis=0)
    _, pxy = scipy.signal.csd(u[:, None], y, fs=fs, nperseg=nperseg, axis=0)
    with np.errstate(divide='ignore', invalid='ignore'):
        h = pxy / pxx[:, None]
        coherence = np.abs(pxy) ** 2 / (pxx[:, None] * pyy)
    return freq, h, coherence


def peak_db_reduction(freq, h_controlled, h_reference, band):
    """
    Return 20 log10(max|Hc| / max|Hr|) over the band (f_low, f_high) Hz, inclusive.

    Negative values mean the controlled resonance peak is lower. For 1-D responses the
    result is a float; for (nfreq, nout) responses an array with one value per column.
    """
    freq = check.finite_array('freq', freq)
    band = tuple(band)
    if len(band) != 2:
        raise check.ConfigError(f'band must be (f_low, f_high), got {band!r}')
    low, high = (check.finite('band', edge) for edge in band)
    if not low < high:
        raise check.ConfigError(f'band must be (f_low, f_high) with f_low < f_high, '
                                f'got {band!r}')
    in_band = (freq >= low) & (freq <= high)
    if not np.any(in_band):
        raise check.ConfigError(f'no frequency bins in the band {low!r}-{high!r} Hz')
    controlled = np.max(np.abs(np.asarray(h_controlled)[in_band]), axis=0)
    reference = np.max(np.abs(np.asarray(h_reference)[in_band]), axis=0)
    with np.errstate(divide='ignore'):
        db = 20.0 * np.log10(controlled / reference)
    return float(db) if np.ndim(db) == 0 else db


def convergence_time(time, estimate, true_value, rel_tol=0.05, hold_until=None,
                     per_column=False):
    """
    Return the first time after which |estimate - true| / |true| <= rel_tol holds.

    The criterion must hold for every later sample up to ``hold_until`` (default: the end
    of the record); samples after ``hold_until`` are ignored. A non-finite estimate counts
    as outside the tolerance. The result is nan if the criterion does not hold at the last
    sample considered. For a 2-D estimate (N, p) with ``true_value`` a scalar or a length-p
    vector, the result is the latest of the per-column times (nan if any column never
    converges), or, with ``per_column=True``, an array of the p times.
    """
    time = check.finite_array('time', time)
    if time.ndim != 1:
        raise check.ConfigError(f'time must be 1-D, got shape {time.shape}')
    estimate = np.asarray(estimate, dtype=float)
    if estimate.ndim == 1:
        estimate = estimate[:, None]
    if estimate.ndim != 2 or estimate.shape[0] != time.size:
        raise check.ConfigError(f'estimate must be ({time.size},) or ({time.size}, p), got '
                                f'shape {estimate.shape}')
    true_value = np.ravel(check.finite_array('true_value', true_value))
    if true_value.size not in (1, estimate.shape[1]):
        raise check.ConfigError(f'true_value must be a scalar or have {estimate.shape[1]} '
                                f'entries, got {true_value.size}')
    if np.any(true_value == 0.0):
        raise check.ConfigError('true_value must be non-zero for a relative tolerance')
    rel_tol = check.positive('rel_tol', rel_tol)
    if hold_until is not None:
        hold_until = check.finite('hold_until', hold_until)
        window = time <= hold_until
    else:
        window = np.ones(time.size, dtype=bool)
    if not np.any(window):
        raise check.ConfigError(f'no samples at or before hold_until = {hold_until!r} s')
    time, estimate = time[window], estimate[window]
    with np.errstate(invalid='ignore'):
        inside = np.abs(estimate - true_value) / np.abs(true_value) <= rel_tol
    times = np.full(inside.shape[1], math.nan)
    for col in range(inside.shape[1]):
        outside = np.flatnonzero(~inside[:, col])
        if outside.size == 0:
            times[col] = time[0]
        elif outside[-1] < time.size - 1:
            times[col] = time[outside[-1] + 1]
    if per_column:
        return times
    return float(np.max(times))
