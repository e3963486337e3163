"""
``mrac robustness --from-bags DIR``: the robustness table, computed from recorded run bags.

A study run with ``--bags DIR`` (``mrac study``, ``mrac robustness``) records each run as a
rosbag2 MCAP bag whose custom data holds the run's labels (``study.record``,
``study.variant``, ``study.strategy``, ``study.key`` and ``study.reference``, the key of the
uncontrolled run it is normalised by). The table is then read back from the bags alone:
per-floor peak absolute acceleration and peak floor-1 drift as ratios to the uncontrolled
bag, RMS(f - f_c) / RMS(f_c) over the samples where both were recorded, and peak |f_c|, the
same figures the study computes from the runs themselves. Payloads are decoded with the
package's CDR decoders (checked byte for byte against rclpy in ``test/test_topics.py``; the
rosbags-based ``bag.series`` is ~10x slower on millions of messages).
"""

import os

import numpy as np

from mr_adaptive_control import topics as T
from mr_adaptive_control.bag.reader import BagError, open_bag

#: Topics a robustness bag records.
TOPICS = (T.STRUCTURE_STATE.name, T.STRUCTURE_ACCELERATION.name, T.DAMPER_FORCE.name,
          T.FORCE_COMMAND.name)
#: The custom data a study writes into each run's bag (study.runs).
LABELS = ('study.record', 'study.variant', 'study.strategy', 'study.key', 'study.reference')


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
    """Return (labels, peak accelerations, peak drift, tracking, peak fc) of one bag."""
    data, series = _read(path)
    missing = [key for key in LABELS if key not in data]
    if missing:
        raise BagError(f'{path}: not a study bag (no {missing[0]} in its custom data)')
    labels = {key[len('study.'):]: data[key] for key in LABELS}
    return (labels,) + _peaks(series) + _tracking(series)


def table_from_bags(directory):
    """
    Return the robustness rows of the bags in ``directory`` (one sub-directory per bag).

    Rows (dicts) in the order the bags' names sort, without the uncontrolled reference runs;
    a bag whose reference run has no bag raises BagError. Each bag is read once and reduced
    to its peaks before the next one is read.
    """
    runs = {}
    for name in sorted(os.listdir(directory)):
        path = os.path.join(directory, name)
        if os.path.isdir(path):
            labels, *figures = _summary(path)
            runs[labels['key']] = (path, labels, figures)
    rows = []
    for path, labels, (acc, drift, tracking, peak_fc) in runs.values():
        if labels['key'] == labels['reference']:
            continue
        if labels['reference'] not in runs:
            raise BagError(f'{path}: the bag of its uncontrolled run ({labels["reference"]}) '
                           f'is not in {directory}')
        reference_path, _, (acc_ref, drift_ref, *_) = runs[labels['reference']]
        if not (np.all(np.asarray(acc_ref) > 0.0) and drift_ref > 0.0):
            raise BagError(f'{reference_path}: the uncontrolled structure did not move (peak '
                           'acceleration or drift 0), so no ratio exists: does the run end '
                           'before the record starts?')
        rows.append({'record': labels['record'], 'variant': labels['variant'],
                     'strategy': labels['strategy'],
                     'peak_accel_ratio': (acc / acc_ref).tolist(),
                     'peak_drift_ratio': drift / drift_ref,
                     'force_tracking_nrmse': tracking, 'peak_force_command': peak_fc,
                     'bag': path})
    return rows
