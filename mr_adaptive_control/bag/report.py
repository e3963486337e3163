"""
``mrac report``: the paper's figures as PNG files from recorded bags, several bags overlaid.

Design note: each figure needs some topics (decoded with ``bag.series``); a bag without them is
left out of that figure, and a figure no bag can feed is skipped with a line saying which topic
was missing. Figures (file names in ``FIGURES``): 3 the identification error epsilon and 4 the
theta_M estimates (``/damper/estimate``, dashed: the true values when the bag says the plant
was the paper's model), 5-6 the hysteresis loops f against x' and x (``/structure/state``
entry ``damper_stroke`` and ``/damper/force``), 7 the absolute floor accelerations
(``/structure/acceleration``) with the uncontrolled structure's, re-simulated with the core
from the bag's own ``/ground/acceleration`` and run parameters, 8 the H1 frequency response
from ``/ground/acceleration`` to floors 1 and n (with the same uncontrolled reference and the
bare structure's analytic response), 9 the
theta_S estimates and 10 xi_1 (``/reference_controller/state``), 11 the (f_c, f) plane
(``/damper/force_command`` against ``/damper/force``, joined by stamp, with the line f = f_c).
Every bag is one line with its label in the legend (its strategy from the bag's custom data,
else the directory name). ``metrics.md`` / ``metrics.json`` tabulate per bag the RMS and peak
floor accelerations, peak |f| and |f_c| and the tracking error RMS(f - f_c) / RMS(f_c), over
the window the bag holds (its first to last header stamp, named in each row: a bag of part
of a run gives the values of that part, not of the whole run).
matplotlib runs headless (Agg).
"""

import json
import os

import numpy as np

from mr_adaptive_control.bag.identify import run_parameters
from mr_adaptive_control.bag.reader import open_bag
from mr_adaptive_control.bag.series import aligned, read_series
from mr_adaptive_control.core.dampers import make_damper
from mr_adaptive_control.core.metrics import h1_frf
from mr_adaptive_control.core.runner import run as run_offline
from mr_adaptive_control.core.structure import ShearBuilding

ESTIMATE = '/damper/estimate'
ACCELERATION = '/structure/acceleration'
REFERENCE = '/reference_controller/state'
FORCE = '/damper/force'
COMMAND = '/damper/force_command'
STATE = '/structure/state'
GROUND = '/ground/acceleration'
TOPICS = (ESTIMATE, ACCELERATION, REFERENCE, FORCE, COMMAND, STATE, GROUND)

#: figure key -> (PNG name, topics it needs, title)
FIGURES = {
    'fig3': ('fig3_epsilon.png', (ESTIMATE,), 'Fig. 3: identification error epsilon'),
    'fig4': ('fig4_theta_m.png', (ESTIMATE,), 'Fig. 4: theta_M estimates'),
    'fig5_6': ('fig5_6_hysteresis.png', (STATE, FORCE),
               'Figs 5-6: damper force against stroke rate and stroke'),
    'fig7': ('fig7_floor_accelerations.png', (ACCELERATION,),
             'Fig. 7: absolute floor accelerations'),
    'fig8': ('fig8_frequency_response.png', (ACCELERATION, GROUND),
             "Fig. 8: x''_g -> absolute floor acceleration (H1 estimate)"),
    'fig9': ('fig9_theta_s.png', (REFERENCE,), 'Fig. 9: theta_S estimates'),
    'fig10': ('fig10_xi_1.png', (REFERENCE,), 'Fig. 10: xi_1'),
    'fig11': ('fig11_fc_f_plane.png', (COMMAND, FORCE), 'Fig. 11: (f_c, f) plane'),
}


class _Run:
    """One bag's label, decoded series and run parameters."""

    def __init__(self, path, warn):
        bag = open_bag(path, warn=warn)
        self.path = bag.path
        self.parameters = run_parameters(bag.custom_data)
        self.label = (bag.custom_data.get('strategy') or bag.custom_data.get('scenario')
                      or os.path.basename(bag.path.rstrip(os.sep)))
        self.series = read_series(bag, TOPICS)

    def has(self, topics):
        return all(t in self.series for t in topics)


def _labels(runs):
    """Make the labels unique (the directory name is added to repeated ones)."""
    seen = {}
    for run in runs:
        seen[run.label] = seen.get(run.label, 0) + 1
    for run in runs:
        if seen[run.label] > 1:
            run.label = f'{run.label} ({os.path.basename(run.path)})'


def _plot_columns(plt, runs, topic, names, ylabel, title, truth=None):
    """Return a figure with one subplot per column ``names`` of ``topic``."""
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 1.9 * len(names) + 0.8), sharex=True,
                             squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        for run in runs:
            series = run.series[topic]
            if name in series.names:
                ax.plot(series.t, series.column(name), lw=0.8, label=run.label)
        if truth is not None and name in truth:
            ax.axhline(truth[name], color='k', ls='--', lw=0.8, label='true')
        ax.set_ylabel(f'{name}\n{ylabel}', fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].set_title(title)
    axes[0, 0].legend(fontsize=7, loc='best')
    axes[-1, 0].set_xlabel('t (s)')
    fig.tight_layout()
    return fig


def _truth(runs):
    """Return {theta_i: true value} if a bag says its plant was the paper's model."""
    if any(r.parameters.get('damper.model') == 'seed' for r in runs):
        return {f'theta_{i + 1}': v for i, v in enumerate(make_damper('seed').theta)}
    return None


def _uncontrolled(run):
    """Return the uncontrolled structure's RunResult under this bag's recorded excitation."""
    if not run.parameters or GROUND not in run.series:
        return None
    # here, not at the top: the strategy table still reads its parameter rows from the nodes
    # (rclpy); at the top it would make the whole report need rclpy
    from mr_adaptive_control import strategies
    ground = run.series[GROUND]
    dt = float(np.median(np.diff(ground.ns))) / 1e9
    known = strategies.default_values()
    values = dict(known, **{k: v for k, v in run.parameters.items() if k in known})
    values.update({'excitation': run.path, 'excitation.scale': 1.0, 'damper.model': 'none'})
    plant, controller = strategies.build('none', values, dt)
    return run_offline(plant, controller, len(ground) * dt)


def _hysteresis(plt, runs, title):
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for run in runs:
        state, force = run.series[STATE], run.series[FORCE]
        if 'damper_stroke' not in state.names:
            continue
        _, (i_s, i_f) = aligned(state, force)
        column = state.names.index('damper_stroke')
        if state.velocity.shape[1] > column:        # the lab sensor set has no stroke rate
            axes[0].plot(state.velocity[i_s, column], force.value[i_f], lw=0.6,
                         label=run.label)
        axes[1].plot(state.position[i_s, column] * 1e3, force.value[i_f], lw=0.6,
                     label=run.label)
    axes[0].set_xlabel("stroke rate x' (m/s)")
    axes[1].set_xlabel('stroke x (mm)')
    for ax in axes:
        ax.set_ylabel('f (N)')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _frequency_response(plt, runs, title):
    n = len(runs[0].series[ACCELERATION].names)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    reference = _uncontrolled(runs[0])
    for ax, floor in zip(axes, (0, n - 1)):
        grid = np.linspace(0.5, 40.0, 800)
        ax.semilogy(grid, np.abs(ShearBuilding().frf(grid)[:, floor]), 'k--', lw=0.8,
                    label='bare structure (analytic)')
        curves = [(run.label, run.series[GROUND], run.series[ACCELERATION]) for run in runs]
        for label, ground, acc in curves:
            _, (i_g, i_a) = aligned(ground, acc)
            fs = 1e9 / float(np.median(np.diff(ground.ns)))
            f, h, _ = h1_frf(ground.value[i_g], acc.position[i_a], fs=fs,
                             nperseg=min(1024, len(i_g)))
            keep = (f > 0.5) & (f < 40.0)
            ax.semilogy(f[keep], np.abs(h[keep, floor]), lw=0.8, label=label)
        if reference is not None:
            fs = 1.0 / (reference.t[1] - reference.t[0])
            f, h, _ = h1_frf(reference.ground_acc, reference.abs_acc, fs=fs,
                             nperseg=min(1024, reference.t.size))
            keep = (f > 0.5) & (f < 40.0)
            ax.semilogy(f[keep], np.abs(h[keep, floor]), color='0.6', lw=0.8,
                        label='uncontrolled (re-simulated)')
        ax.set_title(f'floor {floor + 1}')
        ax.set_xlabel('frequency (Hz)')
        ax.grid(alpha=0.3)
    axes[0].set_ylabel('|H|')
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _figure(plt, key, runs):
    """Return the matplotlib figure ``key`` for ``runs`` (each has the topics)."""
    _, _, title = FIGURES[key]
    if key == 'fig3':
        return _plot_columns(plt, runs, ESTIMATE, ['epsilon'], '(N)', title)
    if key == 'fig4':
        return _plot_columns(plt, runs, ESTIMATE, [f'theta_{i}' for i in range(1, 6)], '',
                             title, truth=_truth(runs))
    if key == 'fig5_6':
        return _hysteresis(plt, runs, title)
    if key == 'fig7':
        names = runs[0].series[ACCELERATION].names
        fig = _plot_columns(plt, runs, ACCELERATION, names, '(m/s^2)', title)
        reference = _uncontrolled(runs[0])
        if reference is not None:
            for ax, column in zip(fig.axes, range(len(names))):
                ax.plot(reference.t, reference.abs_acc[:, column], color='0.6', lw=0.6,
                        zorder=0, label='uncontrolled (re-simulated)')
            fig.axes[0].legend(fontsize=7, loc='best')
        return fig
    if key == 'fig8':
        return _frequency_response(plt, runs, title)
    if key == 'fig9':
        return _plot_columns(plt, runs, REFERENCE, [f'theta_S_{i}' for i in range(1, 6)], '',
                             title)
    if key == 'fig10':
        return _plot_columns(plt, runs, REFERENCE, ['xi_1'], '(m/s)', title)
    fig, ax = plt.subplots(figsize=(6, 6))
    reach = 0.0
    for run in runs:
        fc, f = run.series[COMMAND], run.series[FORCE]
        _, (i_fc, i_f) = aligned(fc, f)
        x, y = fc.value[i_fc], f.value[i_f]
        keep = np.isfinite(x) & np.isfinite(y)
        ax.plot(x[keep], y[keep], '.', ms=1.5, alpha=0.5, label=run.label)
        if keep.any():
            reach = max(reach, float(np.max(np.abs(x[keep]))), float(np.max(np.abs(y[keep]))))
    reach = reach or 1.0
    ax.plot([-reach, reach], [-reach, reach], 'k--', lw=0.8, label='f = f_c')
    ax.set_xlabel('f_c (N)')
    ax.set_ylabel('f (N)')
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, markerscale=5)
    fig.tight_layout()
    return fig


def _rms(values):
    values = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(values ** 2))) if values.size else None


def _peak(values):
    values = values[np.isfinite(values)]
    return float(np.max(np.abs(values))) if values.size else None


def _metrics(run):
    """Return the metrics row of one bag."""
    row = {'bag': run.path, 'label': run.label}
    used = [run.series[t] for t in (ACCELERATION, FORCE, COMMAND) if t in run.series]
    stamps = [s.ns for s in used if len(s)]
    if stamps:
        row['window_s'] = [min(int(ns[0]) for ns in stamps) / 1e9,
                           max(int(ns[-1]) for ns in stamps) / 1e9]
    acc = run.series.get(ACCELERATION)
    if acc is not None:
        row['rms_abs_accel'] = [_rms(acc.position[:, i]) for i in range(acc.position.shape[1])]
        row['peak_abs_accel'] = [_peak(acc.position[:, i]) for i in range(acc.position.shape[1])]
    force = run.series.get(FORCE)
    command = run.series.get(COMMAND)
    if force is not None:
        row['peak_damper_force'] = _peak(force.value)
    if command is not None:
        row['peak_force_command'] = _peak(command.value)
    if force is not None and command is not None:
        _, (i_fc, i_f) = aligned(command, force)
        fc = command.value[i_fc]
        denominator = _rms(fc)
        numerator = _rms(force.value[i_f] - fc)
        row['force_tracking_nrmse'] = (numerator / denominator if denominator and
                                       numerator is not None else None)
    return row


def _fmt(value, fmt='.2f'):
    if value is None:
        return '-'
    if isinstance(value, list):
        return '/'.join(_fmt(v, fmt) for v in value)
    return format(value, fmt)


def _metrics_table(rows):
    """Return the Markdown table of the metrics rows."""
    head = ('bag', 'window t (s)', 'RMS accel (m/s^2)', 'peak accel (m/s^2)', 'peak |f| (N)',
            'peak |fc| (N)', 'RMS(f-fc)/RMS(fc)')
    lines = ["RMS and peak values over each bag's window (its first to last sample):", '',
             '| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for r in rows:
        window = r.get('window_s')
        span = f'{window[0]:g}..{window[1]:g}' if window else '-'
        lines.append(f"| {r['label']} | {span} | {_fmt(r.get('rms_abs_accel'))} |"
                     f" {_fmt(r.get('peak_abs_accel'))} |"
                     f" {_fmt(r.get('peak_damper_force'), '.0f')}"
                     f" | {_fmt(r.get('peak_force_command'), '.0f')} |"
                     f" {_fmt(r.get('force_tracking_nrmse'))} |")
    return '\n'.join(lines)


def report(paths, out, warn=None, say=print):
    """Write the figures and metrics of the bags ``paths`` into ``out``; return the PNG paths."""
    # here, not at the top: matplotlib takes about a second to import, and only the figures
    # need it (the module's other functions are used without it)
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    runs = [_Run(p, warn) for p in paths]
    _labels(runs)
    os.makedirs(out, exist_ok=True)
    written = []
    for key, (name, topics, _) in FIGURES.items():
        chosen = [r for r in runs if r.has(topics)]
        if not chosen:
            say(f'{key}: skipped (no bag has {" and ".join(topics)})')
            continue
        fig = _figure(plt, key, chosen)
        path = os.path.join(out, name)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
        left = [r.label for r in runs if r not in chosen]
        say(f'{key}: {path}' + (f' (without {", ".join(left)}: no {" / ".join(topics)})'
                                if left else ''))
    rows = [_metrics(r) for r in runs]
    with open(os.path.join(out, 'metrics.json'), 'w') as handle:
        json.dump(rows, handle, indent=2)
    table = _metrics_table(rows)
    with open(os.path.join(out, 'metrics.md'), 'w') as handle:
        handle.write(table + '\n')
    say(table)
    say(f"metrics: {os.path.join(out, 'metrics.md')}, {os.path.join(out, 'metrics.json')}")
    return written
