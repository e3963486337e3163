"""
The report of a study: criteria summarised over the records, as Markdown and as figures.

A study's rows are dicts, one per run, with at least ``record`` (str), ``amplitude`` (float),
``strategy``, ``damper``, ``variant`` (str), ``error`` (None, or the message of a run that
raised) and the criterion columns (:func:`mr_adaptive_control.study.criteria.criterion_names`).
A group is one (strategy, damper, variant, amplitude); its statistics run over the records
(and seeds) of the group. Every criterion is lower-is-better, so the worst value is the
largest. Failed runs and NaN values (a criterion the run does not define) are left out of the
statistics and counted.
"""

import math
import os
import re

import numpy as np

from mr_adaptive_control.strategies import STRATEGIES
from mr_adaptive_control.study.criteria import CRITERIA

#: The columns that make a group, in the order groups sort.
GROUP_KEYS = ('strategy', 'damper', 'variant', 'amplitude')
#: The statistics of a criterion over a group's runs: column suffix -> numpy function.
STATISTICS = {
    'median': np.median,
    'p90': lambda values: np.percentile(values, 90.0),      # linear interpolation
    'worst': np.max,                                        # every criterion: lower is better
}
#: Box plots draw every value as a dot up to this many values per box, else the outliers only.
DOTS_UP_TO = 30
#: Line styles of the variants in the criterion-versus-amplitude figures, in turn.
LINE_STYLES = ('-', '--', ':', '-.')


def _failed(row):
    """Return True for a run that raised (its criteria are not results)."""
    return row.get('error') is not None


def _value(row, name):
    """Return the float value of ``name`` in ``row``; NaN when absent or None."""
    value = row.get(name)
    return math.nan if value is None else float(value)


def _strategy_order(strategy):
    """Sort key of a strategy: the strategy table's order, then unknown names by name."""
    if strategy in STRATEGIES:
        return (STRATEGIES.index(strategy), '')
    return (len(STRATEGIES), strategy)


def _groups(rows):
    """
    Return [(group key, rows of the group)] in the deterministic group order.

    Strategies in the strategy table's order, dampers and variants in the order the rows
    first have them (a study's rows come in the study file's order), amplitudes ascending.
    """
    groups, dampers, variants = {}, {}, {}
    for row in rows:
        key = (str(row['strategy']), str(row['damper']), str(row['variant']),
               float(row['amplitude']))
        groups.setdefault(key, []).append(row)
        dampers.setdefault(key[1], len(dampers))
        variants.setdefault(key[2], len(variants))

    def order(key):
        strategy, damper, variant, amplitude = key
        return (_strategy_order(strategy), dampers[damper], variants[variant], amplitude)
    return [(key, groups[key]) for key in sorted(groups, key=order)]


def _finite_values(rows, name):
    """Return the non-NaN values of ``name`` over the runs of ``rows`` that did not fail."""
    values = np.array([_value(row, name) for row in rows if not _failed(row)], dtype=float)
    return values[~np.isnan(values)]


def summary_rows(rows, names):
    """
    Return one summary dict per group, in the groups' order.

    The groups sort by strategy (in the order of
    :data:`mr_adaptive_control.strategies.STRATEGIES`, other names after them by name), then
    damper and variant in the order the rows first have them, then amplitude. Each dict has
    the group keys, ``runs`` (every run of the group) and ``failed`` (runs that raised), and
    for each criterion ``name`` of ``names``:
    ``name_count`` (the values used: not failed, not NaN), ``name_median``, ``name_p90``
    (numpy.percentile, linear) and ``name_worst`` (the maximum); NaN when no value is left.
    """
    summaries = []
    for key, members in _groups(rows):
        summary = dict(zip(GROUP_KEYS, key))
        summary['runs'] = len(members)
        summary['failed'] = sum(1 for row in members if _failed(row))
        for name in names:
            values = _finite_values(members, name)
            summary[f'{name}_count'] = int(values.size)
            for suffix, statistic in STATISTICS.items():
                summary[f'{name}_{suffix}'] = float(statistic(values)) if values.size else math.nan
        summaries.append(summary)
    return summaries


def _criterion(name):
    """Return the CRITERIA row of a column name (per-floor names end in _i), or None."""
    for row in CRITERIA:
        floor_name = row.per_floor and re.fullmatch(re.escape(row.name) + r'_\d+', name)
        if name == row.name or floor_name:
            return row
    return None


def _cell(value):
    """Return a table cell of a statistic: three significant digits, n/a for NaN."""
    return 'n/a' if math.isnan(value) else f'{value:.3g}'


def _one_line(text):
    """Return ``text`` with its whitespace runs (newlines of a traceback too) as one space."""
    return ' '.join(str(text).split())


def _table_order(names):
    """Return ``names`` with the benchmark criteria (J_*) first, each part in its order."""
    return [n for n in names if n.startswith('J_')] + [n for n in names if not n.startswith('J_')]


def write_summary(rows, names, path, title, tradeoff=None):
    """
    Write the Markdown summary of a study to ``path``.

    A header with ``title`` and the counts of runs, groups, records and failed runs; with
    ``tradeoff`` (two criterion names x, y) a table of both medians per group, sorted by x;
    one
    table per criterion of ``names`` (the J_* criteria first) with one line per group
    (strategy, damper, variant, and amplitude when the study has several) and the columns n
    (values used), median, p90 and worst; the failed runs with their errors; and a legend of
    the criteria from :data:`mr_adaptive_control.study.criteria.CRITERIA` (name: formula,
    meaning).
    """
    summaries = summary_rows(rows, names)
    amplitudes = sorted({float(row['amplitude']) for row in rows})
    records = {row['record'] for row in rows}
    failed = [row for row in rows if _failed(row)]
    several = len(amplitudes) > 1
    scale = f' at amplitude {amplitudes[0]:g}' if len(amplitudes) == 1 else ''
    lines = [f'# {title}', '',
             f'{len(rows)} runs in {len(summaries)} groups (strategy x damper x variant'
             f'{" x amplitude" if several else ""}) over {len(records)} records{scale}; '
             f'{len(failed)} failed.', '',
             'Per group: the median, the 90th percentile (linear) and the worst value of each '
             'criterion over the records. Every criterion is lower-is-better, so the worst is '
             'the largest; a criterion of the form "... / unc." is 1 where the run does what '
             'the uncontrolled structure does. Failed runs and undefined (NaN) values are left '
             'out; n counts the values used.']
    key_columns = list(GROUP_KEYS if several else GROUP_KEYS[:-1])
    if tradeoff is not None:
        x, y = tradeoff
        lines += ['', f'## Trade-off: {x} against {y}', '',
                  f'Medians over the records; the groups sorted by {x}.', '',
                  '| ' + ' | '.join(key_columns + [f'{x} median', f'{y} median']) + ' |',
                  '|' + '---|' * len(key_columns) + '---:|' * 2]
        for summary in sorted(summary_rows(rows, [x, y]), key=lambda g: g[f'{x}_median']):
            keys = [f'{summary[k]:g}' if k == 'amplitude' else summary[k] for k in key_columns]
            lines.append('| ' + ' | '.join(keys + [_cell(summary[f'{x}_median']),
                                                   _cell(summary[f'{y}_median'])]) + ' |')
    for name in _table_order(names):
        row = _criterion(name)
        lines += ['', f'## {name}', '']
        if row is not None:
            lines += [f'{row.formula}: {row.meaning}.', '']
        lines.append('| ' + ' | '.join(key_columns + ['n', 'median', 'p90', 'worst']) + ' |')
        lines.append('|' + '---|' * len(key_columns) + '---:|' * 4)
        for summary in summaries:
            keys = [f'{summary[k]:g}' if k == 'amplitude' else summary[k] for k in key_columns]
            stats = [_cell(summary[f'{name}_{suffix}']) for suffix in STATISTICS]
            lines.append('| ' + ' | '.join(keys + [str(summary[f'{name}_count'])] + stats)
                         + ' |')
    lines += ['', '## Failed runs', '']
    if failed:
        lines += [f'- {row["record"]}, amplitude {float(row["amplitude"]):g}, '
                  f'{row["strategy"]}, {row["damper"]}, {row["variant"]}: '
                  f'{_one_line(row["error"])}' for row in failed]
    else:
        lines.append('None.')
    lines += ['', '## Criteria', '']
    for row in CRITERIA:
        column = f'{row.name}_i' if row.per_floor else row.name
        if any(_criterion(name) is row for name in names):
            lines.append(f'- `{column}`: {row.formula} — {row.meaning}')
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write('\n'.join(lines) + '\n')


def _series_label(key, varying):
    """Return the legend text of a group key's parts that vary over the study."""
    return ' / '.join(str(part) for part, varies in zip(key, varying) if varies) or key[0]


def _distribution_panel(ax, rows, name):
    """Draw the box plots of ``name`` per strategy (x damper), coloured by variant."""
    values = {}
    for (strategy, damper, variant, _), members in _groups(rows):
        values.setdefault((strategy, damper, variant), []).extend(
            _finite_values(members, name).tolist())
    categories = sorted({(str(r['strategy']), str(r['damper'])) for r in rows},
                        key=lambda c: (_strategy_order(c[0]), c[1]))
    variants = list(dict.fromkeys(str(r['variant']) for r in rows))
    several_dampers = len({c[1] for c in categories}) > 1
    width = 0.8 / len(variants)
    for v, variant in enumerate(variants):
        positions = np.arange(len(categories)) + (v - (len(variants) - 1) / 2.0) * width
        data = [np.array(values.get((strategy, damper, variant), []))
                for strategy, damper in categories]
        dense = max(points.size for points in data) > DOTS_UP_TO
        boxes = ax.boxplot(data, positions=positions, widths=0.85 * width,
                           patch_artist=True, manage_ticks=False, showfliers=dense,
                           medianprops={'color': 'k'})
        for box in boxes['boxes']:
            box.set_facecolor(f'C{v % 10}')
            box.set_alpha(0.6)
        for position, points in zip(positions, data if not dense else ()):
            ax.plot(np.full(points.size, position), points, '.', color='k', markersize=3)
        boxes['boxes'][0].set_label(variant)
    ax.set_xticks(np.arange(len(categories)))
    ax.set_xticklabels([f'{s}\n{d}' if several_dampers else s for s, d in categories],
                       rotation=30, ha='right')
    ax.set_xlim(-0.6, len(categories) - 0.4)
    ax.set_title(name)
    ax.grid(axis='y', alpha=0.3)
    return len(variants) > 1


def _amplitude_panel(ax, rows, name):
    """Draw the median of ``name`` over the records versus amplitude, with the 10-90 % band."""
    groups = _groups([row for row in rows if not _failed(row)])
    series = {}
    for (strategy, damper, variant, amplitude), members in groups:
        values = _finite_values(members, name)
        if values.size:
            series.setdefault((strategy, damper, variant), []).append(
                (amplitude, np.median(values), np.percentile(values, 10.0),
                 np.percentile(values, 90.0)))
    keys = [(r['strategy'], r['damper'], r['variant']) for r in rows]
    varying = [len({key[k] for key in keys}) > 1 for k in range(3)]
    # colour: strategy x damper; line style: variant; the same in every panel
    pairs = sorted({k[:2] for k in keys}, key=lambda c: (_strategy_order(c[0]), c[1]))
    colours = {c: f'C{i % 10}' for i, c in enumerate(pairs)}
    variants = list(dict.fromkeys(k[2] for k in keys))
    for key, points in series.items():
        amplitude, median, low, high = np.array(points).T
        colour = colours[key[:2]]
        style = LINE_STYLES[variants.index(key[2]) % len(LINE_STYLES)]
        ax.plot(amplitude, median, marker='o', linestyle=style, color=colour,
                label=_series_label(key, varying))
        ax.fill_between(amplitude, low, high, color=colour, alpha=0.12, linewidth=0)
    ax.set_xlabel('amplitude scale')
    ax.set_title(name)
    ax.grid(alpha=0.3)
    return bool(series)


def _figure(figure_class, rows, names, draw, path, title):
    """Draw one panel per criterion of ``names`` with ``draw`` and save the figure."""
    columns = min(len(names), 4)
    panel_rows = math.ceil(len(names) / columns)
    figure = figure_class(figsize=(4.2 * columns, 3.6 * panel_rows + 0.8),
                          layout='constrained')
    axes = figure.subplots(panel_rows, columns, squeeze=False).ravel()
    legend = False
    for ax, name in zip(axes, names):
        legend = draw(ax, rows, name) or legend
    for ax in axes[len(names):]:
        ax.set_visible(False)
    if legend:
        # the panel with the most series (a strategy without a force command has none in
        # J_peak_command) holds every legend entry
        handles, labels = max((ax.get_legend_handles_labels() for ax in axes),
                              key=lambda entries: len(entries[1]))
        figure.legend(handles, labels, loc='outside lower center', fontsize='small',
                      ncols=min(len(labels), 4))
    figure.suptitle(title)
    figure.savefig(path, dpi=90)


def write_figures(rows, names, directory):
    """
    Write the PNG figures of the J_* criteria of ``names`` into ``directory``; return paths.

    ``criteria_distribution.png``: a panel per J_* criterion with its box plot over the
    records (and amplitudes), one box per strategy (x damper when there are several),
    coloured by variant, the single values as dots (up to :data:`DOTS_UP_TO` per box, else the
    outliers); and, when the rows have more than one amplitude, ``criteria_vs_amplitude.png``:
    a panel per J_* criterion with its median over the records versus amplitude, one line per
    strategy x damper x variant, with the band between the 10th and 90th percentiles. Failed
    runs and NaN values are left out (a group without values draws nothing); no rows, no
    figures.
    """
    # Imported here: matplotlib takes about half a second to import, which every command that
    # imports this module would pay without drawing. The pyplot-free Figure renders PNG with
    # Agg and leaves no global backend state or open figures behind.
    from matplotlib.figure import Figure

    os.makedirs(directory, exist_ok=True)
    shown = [n for n in names if n.startswith('J_')]
    if not rows or not shown:
        return []
    amplitudes = {float(row['amplitude']) for row in rows}
    paths = [os.path.join(directory, 'criteria_distribution.png')]
    _figure(Figure, rows, shown, _distribution_panel, paths[0],
            'criteria over the records' + (' and amplitudes' if len(amplitudes) > 1 else '')
            + ' (lower is better; 1 = uncontrolled)')
    if len(amplitudes) > 1:
        paths.append(os.path.join(directory, 'criteria_vs_amplitude.png'))
        _figure(Figure, rows, shown, _amplitude_panel, paths[1],
                'criteria versus amplitude: median over the records, 10-90 % band')
    return paths


def write_tradeoff(rows, x, y, path):
    """
    Write the trade-off figure: criterion ``y`` against ``x``, one point per group.

    Each point is the medians over the records of a (strategy, damper, variant, amplitude)
    group, one panel per damper model; the points of a strategy share a colour and marker,
    and a strategy with several points carries its variants' names, so a sweep of one
    strategy's parameters reads as a curve among the other strategies.
    """
    from matplotlib.figure import Figure      # here: slow to import (see write_figures)
    summaries = [g for g in summary_rows(rows, [x, y])
                 if math.isfinite(g[f'{x}_median']) and math.isfinite(g[f'{y}_median'])]
    dampers = list(dict.fromkeys(g['damper'] for g in summaries)) or ['']
    strategies = list(dict.fromkeys(g['strategy'] for g in summaries))
    figure = Figure(figsize=(6.5 * len(dampers), 5.5), layout='constrained')
    axes = figure.subplots(1, len(dampers), squeeze=False)[0]
    markers = 'osD^vP*X'
    for ax, damper in zip(axes, dampers):
        for i, strategy in enumerate(strategies):
            points = [g for g in summaries if g['strategy'] == strategy and g['damper'] == damper]
            ax.plot([g[f'{x}_median'] for g in points], [g[f'{y}_median'] for g in points],
                    linestyle='', marker=markers[i % len(markers)], color=f'C{i % 10}',
                    label=strategy)
            for g in points if len(points) > 1 else ():
                ax.annotate(g['variant'], (g[f'{x}_median'], g[f'{y}_median']), fontsize=6,
                            xytext=(3, 3), textcoords='offset points')
        ax.set_xlabel(f'{x} (median over the records)')
        ax.set_ylabel(f'{y} (median over the records)')
        ax.set_title(f'damper: {damper}')
        ax.grid(alpha=0.3)
        ax.legend(fontsize='small')
    figure.suptitle(f'{y} against {x} (lower is better on both; 1 = uncontrolled)')
    figure.savefig(path, dpi=100)
    return path
