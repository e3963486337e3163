"""
``mrac robustness``: the robustness table, computed from recorded run bags.

Every run of the sweep (records x mismatch variants x strategies, plus the uncontrolled
structure of each record and variant) is recorded as a rosbag2 MCAP bag of the topics the
table needs (``/structure/state``, ``/structure/acceleration``, ``/damper/force``,
``/damper/force_command``); the bag's custom data names its record and variant
(``robustness.record``, ``robustness.variant``) beside the usual strategy and run
parameters. The table is then read back from the bags alone: per-floor peak absolute
acceleration and peak floor-1 drift as ratios to the uncontrolled bag of the same record and
variant, RMS(f - f_c) / RMS(f_c) over the samples where both were recorded, and peak |f_c|.
``table_from_bags`` works on any directory of such bags (e.g. ``mrac robustness --from-bags
out/robustness``), whatever recorded them. Payloads are decoded with the package's CDR
decoders (checked byte for byte against rclpy in ``test/test_topics.py``; the rosbags-based
``bag.series`` is ~10x slower on the sweep's millions of messages).
"""

import os

import numpy as np

from mr_adaptive_control import topics as T
from mr_adaptive_control.bag.offline import write_run_bag
from mr_adaptive_control.bag.reader import BagError, open_bag

#: Topics a robustness bag records.
TOPICS = (T.STRUCTURE_STATE.name, T.STRUCTURE_ACCELERATION.name, T.DAMPER_FORCE.name,
          T.FORCE_COMMAND.name)
RECORD_KEY = 'robustness.record'
VARIANT_KEY = 'robustness.variant'
REFERENCE = 'none'


def _read(path):
    """Return (custom data, {topic: {stamp ns: value}}) of one bag, decoded."""
    bag = open_bag(path)
    decoders = {name: T.raw_decoder(T.BY_NAME[name]) for name in TOPICS}
    series = {name: {} for name in TOPICS}
    for topic, _, _, data in bag.messages(set(TOPICS)):
        try:
            ns, value = decoders[topic](bytes(data))
        except ValueError:
            raise BagError(f'{bag.path}: a {topic} message cannot be decoded') from None
        series[topic].setdefault(ns, value)
    return bag.custom_data, series


def _peaks(series):
    """Return (per-floor peak |absolute acceleration|, peak |x_1|) of one bag's series."""
    acc = np.array([position for position, _ in series[T.STRUCTURE_ACCELERATION.name].values()])
    state = np.array([position[0] for position, _ in series[T.STRUCTURE_STATE.name].values()])
    if not acc.size or not state.size:
        raise BagError('the bag lacks /structure/acceleration or /structure/state')
    return np.max(np.abs(acc), axis=0), float(np.max(np.abs(state)))


def _tracking(series):
    """Return (RMS(f - f_c) / RMS(f_c), peak |f_c|), or (None, None) without a command."""
    command = series[T.FORCE_COMMAND.name]
    force = series[T.DAMPER_FORCE.name]
    common = sorted(set(command) & set(force))
    if not common:
        return None, None
    fc = np.array([command[k] for k in common])
    f = np.array([force[k] for k in common])
    rms_fc = float(np.sqrt(np.mean(fc ** 2)))
    ratio = float(np.sqrt(np.mean((f - fc) ** 2))) / rms_fc if rms_fc > 0.0 else None
    return ratio, float(np.max(np.abs(np.array(list(command.values())))))


def _summary(path):
    """Return (record, variant, strategy, peak accelerations, peak drift, tracking, peak fc)."""
    data, series = _read(path)
    record, variant = data.get(RECORD_KEY), data.get(VARIANT_KEY)
    if record is None or variant is None:
        raise BagError(f'{path}: not a robustness bag (no {RECORD_KEY} / {VARIANT_KEY} in its '
                       'custom data)')
    return (record, variant, data.get('strategy')) + _peaks(series) + _tracking(series)


def table_from_bags(directory):
    """
    Return the robustness rows of the bags in ``directory`` (one sub-directory per bag).

    Rows (dicts) in the order the bags' names sort, without the uncontrolled reference runs;
    a bag whose record and variant have no uncontrolled bag raises BagError. Each bag is
    read once and reduced to its peaks before the next one is read.
    """
    runs = {}
    for name in sorted(os.listdir(directory)):
        path = os.path.join(directory, name)
        if os.path.isdir(path):
            record, variant, strategy, *figures = _summary(path)
            runs[((record, variant), strategy)] = (path, figures)
    rows = []
    for (key, strategy), (path, (acc, drift, tracking, peak_fc)) in runs.items():
        if strategy == REFERENCE:
            continue
        if (key, REFERENCE) not in runs:
            raise BagError(f'{path}: no uncontrolled ({REFERENCE}) bag for record {key[0]!r}, '
                           f'variant {key[1]!r}')
        acc_ref, drift_ref = runs[(key, REFERENCE)][1][:2]
        if not (np.all(np.asarray(acc_ref) > 0.0) and drift_ref > 0.0):
            raise BagError(f'{runs[(key, REFERENCE)][0]}: the uncontrolled structure did not '
                           f'move (peak acceleration or drift 0), so no ratio exists: does the '
                           f'run end before the record {key[0]!r} starts?')
        rows.append({'record': key[0], 'variant': key[1], 'strategy': strategy,
                     'peak_accel_ratio': (acc / acc_ref).tolist(),
                     'peak_drift_ratio': drift / drift_ref,
                     'force_tracking_nrmse': tracking, 'peak_force_command': peak_fc,
                     'bag': path})
    return rows


def record_run(result, values, strategy, out_dir, record, variant, index):
    """Write one sweep run as a robustness bag in ``out_dir``; return its path."""
    name = f'{index:03d}-{strategy}'
    return write_run_bag(result, values, strategy, out_dir, name=name, topics=TOPICS,
                         custom_data={RECORD_KEY: record, VARIANT_KEY: variant})
