"""
``mrac``: the package's command-line tool (also ``python -m mr_adaptive_control``).

Subcommands: ``simulate`` (one scenario offline, or through the node graph with ``--graph``),
``frf`` (frequency responses), ``demo`` (the El Centro comparison table), ``study`` (a study
file of many runs, on Dask), ``robustness`` (the shipped robustness study), ``bench``
(simulated seconds per wall second and per-update costs), ``params`` (the parameter schema)
and the bag commands.
Errors print one line on stderr and exit with code 2.
"""

import argparse
import dataclasses
import json
import math
import os
import re
import sys

import numpy as np

from mr_adaptive_control import params, strategies
from mr_adaptive_control.bag import commands as bag_commands
from mr_adaptive_control.core import metrics as met
from mr_adaptive_control.core.structure import ShearBuilding
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.scenario import DEFAULT_CONTROL_START, DEFAULT_TIME_SCALE
from mr_adaptive_control.scenario import run_scenario, scenario_overrides
from mr_adaptive_control.strategies import STRATEGIES
from mr_adaptive_control.study import command as study_command
from mr_adaptive_control.study.records import load_records
from mr_adaptive_control.study.spec import load_study


def _scenario_overrides(args):
    """Map the scenario options of a subcommand onto parameter values."""
    return scenario_overrides(
        damper=args.damper, excitation=args.excitation, scale=args.scale,
        time_scale=args.time_scale, delay=args.delay, control_start=args.control_start,
        structure_error=args.structure_error, seed=args.seed, noise=args.noise,
        voltage_delay=args.voltage_delay, voltage_drop=args.voltage_drop,
        sensors=args.sensors)


def _write_run(out_dir, result, metrics):
    os.makedirs(out_dir, exist_ok=True)
    arrays = {k: getattr(result, k) for k in ('t', 'x', 'xd', 'abs_acc', 'ground_acc',
                                              'force', 'voltage', 'stroke', 'stroke_rate')}
    arrays.update({f'telemetry.{k}': v for k, v in result.telemetry.items()})
    np.savez_compressed(os.path.join(out_dir, 'histories.npz'), **arrays)
    with open(os.path.join(out_dir, 'metrics.json'), 'w') as handle:
        json.dump(metrics, handle, indent=2)


def cmd_simulate(args):
    """Run one scenario offline (or through the node graph); record it unless --no-bag."""
    overrides = _scenario_overrides(args)
    bag_dir = None if args.no_bag else args.bag
    if args.graph:
        # here, not at the top: only the graph needs rclpy and the nodes
        from mr_adaptive_control import harness
        run = harness.run_graph(args.controller, overrides, args.duration, bag_dir=bag_dir)
        result, metrics, bag = run.result, run.metrics, run.bag
    else:
        plant, result, metrics = run_scenario(args.controller, overrides, args.duration)
        bag = None
        if bag_dir:
            from mr_adaptive_control.bag.offline import write_run_bag
            values = strategies.scenario_values(args.controller, **overrides)
            values['duration'] = float(result.t.size * plant.dt)
            bag = write_run_bag(result, values, args.controller, bag_dir)
    if args.out:
        _write_run(args.out, result, metrics)
    if args.json:
        print(json.dumps(metrics))
    else:
        print(format_table([(args.controller, metrics)]))
    if bag and not args.json:
        print(f'bag: {bag}')
    return 0


def _number(value, fmt):
    """Format a metric, '-' where it is undefined (None or NaN)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    return format(value, fmt)


def format_table(rows):
    """Format rows as the comparison table (per-floor values joined by '/')."""
    head = ('strategy', 'RMS accel 1/2/3 (m/s^2)', 'peak accel 1/2/3 (m/s^2)',
            'peak drift 1 (mm)', 'RMS drift 1 (mm)', 'peak |f| (N)', 'peak |fc| (N)',
            'RMS(f-fc)/RMS(fc)', 'theta_M conv. (s)')
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]

    for name, m in rows:
        cells = (name, '/'.join(f'{v:.2f}' for v in m['rms_abs_accel']),
                 '/'.join(f'{v:.2f}' for v in m['peak_abs_accel']),
                 f"{m['peak_drift'][0] * 1e3:.2f}", f"{m['rms_drift'][0] * 1e3:.2f}",
                 f"{m['peak_damper_force']:.0f}", _number(m['peak_force_command'], '.0f'),
                 _number(m['force_tracking_nrmse'], '.2f'),
                 _number(m.get('identifier_convergence_time'), '.2f'))
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def comparison(overrides, duration=None, strategies=None):
    """Run every strategy of the comparison offline; return [(name, metrics)]."""
    rows = []
    for name in strategies or STRATEGIES:
        _, _, metrics = run_scenario(name, overrides, duration)
        rows.append((name, metrics))
    return rows


def cmd_demo(args):
    """Print the El Centro comparison of the paper, every strategy, as a table."""
    overrides = _scenario_overrides(args)
    out = args.out
    bags = []
    if args.offline:
        rows = comparison(overrides, args.duration)
        where = 'offline runner'
    else:
        # here, not at the top: only the graph needs rclpy and the nodes
        from mr_adaptive_control import harness
        rows = []
        for name in STRATEGIES:
            run = harness.run_graph(name, overrides, args.duration, bag_dir=out)
            rows.append((name, run.metrics))
            bags.append(run.bag)
        where = 'ROS 2 node graph (lockstep)'
    print(f'El Centro NS x{args.scale:g} amplitude, {args.time_scale:g}x speed, '
          f'damper {args.damper}, control from {args.control_start:g} s, via the {where}')
    print(format_table(rows))
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, 'comparison.json')
    with open(path, 'w') as handle:
        json.dump(dict(rows), handle, indent=2)
    print(f'results: {path}')
    for bag in bags:
        print(f'bag: {bag}')
    return 0


def cmd_frf(args):
    """Print analytic FRFs of the bare structure and empirical H1 FRFs of controlled runs."""
    building = ShearBuilding()
    freqs, _ = building.modal()
    print('bare structure: modes ' + ', '.join(f'{f:.2f} Hz' for f in freqs))
    overrides = _scenario_overrides(args)
    overrides.update({'excitation': 'kanai-tajimi', 'excitation.time_scale': 1.0,
                      'excitation.delay': 0.0, 'control_start': 0.0})
    reference = None
    rows = []
    for name in ['none'] + [c for c in args.controllers if c != 'none']:
        _, result, _ = run_scenario(name, overrides, args.duration)
        # 4096-sample segments: 0.24 Hz resolution at 1 kHz, enough to resolve 5.47 Hz.
        f, h, _ = met.h1_frf(result.ground_acc, result.abs_acc,
                             fs=1.0 / (result.t[1] - result.t[0]), nperseg=4096)
        if reference is None:
            reference = (f, h)
        rows.append((name, f, h))
    modes = ' | '.join(f'mode {i + 1} peak (dB vs none)' for i in range(len(freqs)))
    print(f'| strategy | floor | {modes} |')
    print('|---|---|' + '---|' * len(freqs))
    for name, f, h in rows:
        for floor in (0, building.n - 1):
            cells = []
            for mode in freqs:
                band = (0.8 * mode, 1.2 * mode)
                change = met.peak_db_reduction(f, h[:, floor], reference[1][:, floor], band)
                cells.append(f'{change:+.1f}')
            print(f'| {name} | {floor + 1} | ' + ' | '.join(cells) + ' |')
    if args.plot:
        _plot_frf(args.plot, building, rows)
        print(f'figure: {args.plot}')
    return 0


def _plot_frf(path, building, rows):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, floor in zip(axes, (0, building.n - 1)):
        grid = np.linspace(0.5, 40.0, 800)
        ax.semilogy(grid, np.abs(building.frf(grid)[:, floor]), 'k--', label='analytic, bare')
        for name, f, h in rows:
            keep = (f > 0.5) & (f < 40.0)
            ax.semilogy(f[keep], np.abs(h[keep, floor]), label=name)
        ax.set_title(f"x''_g -> absolute acceleration of floor {floor + 1}")
        ax.set_xlabel('frequency (Hz)')
    axes[0].set_ylabel('|H|')
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def cmd_robustness(args):
    """
    Run the shipped robustness study (config/studies/robustness.yaml); print its table.

    ``--duration``, ``--strategies`` and ``--record`` change the study; ``--from-bags DIR``
    runs nothing and tabulates the bags a ``--bags DIR`` run recorded.
    """
    if args.from_bags:
        # here, not at the top: reading bags loads rosbags, which only --from-bags needs
        from mr_adaptive_control.bag import robustness
        if not os.path.isdir(args.from_bags):
            raise ConfigError(f'--from-bags {args.from_bags}: no such directory')
        try:
            table = robustness.table_from_bags(args.from_bags)
        except robustness.BagError as exc:
            raise ConfigError(str(exc)) from None
        source = f'the bags in {args.from_bags}'
    else:
        study = load_study('robustness')
        extra = load_records([{'source': path, 'time_scale': args.time_scale}
                              for path in args.record], 1.0, os.getcwd()) if args.record else []
        study = dataclasses.replace(study, strategies=list(args.strategies),
                                    duration=args.duration or 0.0,
                                    records=study.records + extra)
        outcome = study_command.run(study, args.out, scheduler=args.scheduler,
                                    workers=args.workers, bag_dir=args.bags)
        table = [_robustness_row(row) for row in outcome['rows'] if row['strategy'] != 'none']
        quiet = [r for r in outcome['rows'] if r['strategy'] == 'none' and not
                 r['measure.peak_accel_1'] > 0.0]
        if quiet:
            raise ConfigError(f'the uncontrolled structure did not move on {quiet[0]["record"]}'
                              ' (peak acceleration 0), so no ratio exists: does the run end '
                              'before the record starts?')
        source = f'{len(outcome["rows"])} runs of the robustness study in {args.out}'
    head = ('record', 'variant', 'strategy', 'peak accel / uncontrolled 1/2/3',
            'peak drift 1 / uncontrolled', 'RMS(f-fc)/RMS(fc)', 'peak |fc| (N)')
    print(f'{len(table)} rows, from {source}:')
    print('| ' + ' | '.join(head) + ' |')
    print('|' + '---|' * len(head))
    for row in table:
        cells = (row['record'], row['variant'], row['strategy'],
                 '/'.join(f'{a:.2f}' for a in row['peak_accel_ratio']),
                 f"{row['peak_drift_ratio']:.2f}", _number(row['force_tracking_nrmse'], '.2f'),
                 _number(row['peak_force_command'], '.0f'))
        print('| ' + ' | '.join(cells) + ' |')
    path = os.path.join(args.out, 'robustness.json')
    os.makedirs(args.out, exist_ok=True)
    with open(path, 'w') as handle:
        json.dump(table, handle, indent=2)
    print(f'results: {path}')
    return 0


def _robustness_row(row):
    """Return the robustness table's row of a study result row."""
    floors = sorted(k for k in row if k.startswith('peak_accel_ratio_'))
    return {'record': row['record'], 'variant': row['variant'], 'strategy': row['strategy'],
            'peak_accel_ratio': [row[k] for k in floors],
            'peak_drift_ratio': row['peak_drift_ratio_1'],
            'force_tracking_nrmse': _finite(row['tracking_error']),
            'peak_force_command': _finite(row['measure.peak_command'])}


def _finite(value):
    """Return ``value``, or None where it is undefined (NaN)."""
    return None if value is None or math.isnan(value) else value


def cmd_bench(args):
    """Run the benchmarks (see mr_adaptive_control/benchmarks/command.py)."""
    # imported here: the benchmarks load rclpy and the node graph, which no other command needs
    from mr_adaptive_control.benchmarks import command
    return command.main(args)


#: The files holding generated parameter tables, and the rows of each.
PARAMETER_TABLES = {'README.md': 'README_TABLE', os.path.join('doc', 'parameters.md'):
                    'ALGORITHM_TABLE'}
_TABLE_BLOCK = re.compile(r'(<!-- parameter table: generated from mr_adaptive_control/'
                          r'params.py, do not edit -->\n).*?(<!-- end of parameter table -->)',
                          re.S)


def cmd_params(args):
    """Print the parameter table of a node (or of all), or rewrite the documented tables."""
    if args.write:
        for path, table in PARAMETER_TABLES.items():
            with open(path) as handle:
                text = handle.read()
            generated = params.markdown_table(getattr(params, table))
            new, count = _TABLE_BLOCK.subn(lambda m: f'{m.group(1)}{generated}\n{m.group(2)}',
                                           text)
            if count != 1:
                raise ConfigError(f'{path}: wanted one generated parameter table block, '
                                  f'found {count}')
            with open(path, 'w') as handle:
                handle.write(new)
            print(f'{path}: parameter table written')
        return 0
    if args.node is not None and args.node not in params.NODES:
        raise ConfigError(f'node must be one of {", ".join(params.NODES)}, got {args.node!r}')
    names = params.NODES[args.node] if args.node else list(params.PARAMETERS)
    print(params.markdown_table(names))
    return 0


def _add_scenario_options(parser):
    parser.add_argument('--damper', default='seed', choices=('seed', 'bouc-wen', 'spencer'),
                        help='damper model of the simulated plant')
    parser.add_argument('--excitation', default='el-centro',
                        help='el-centro, kanai-tajimi, chirp, or a PEER .AT2 / 2-column CSV')
    parser.add_argument('--scale', type=float, default=1.0, help='amplitude factor')
    parser.add_argument('--time-scale', type=float, default=DEFAULT_TIME_SCALE,
                        help='play the record this many times faster (default 5)')
    parser.add_argument('--delay', type=float, default=None,
                        help='seconds of zeros before the record (default: --control-start)')
    parser.add_argument('--duration', type=float, default=None,
                        help='simulated seconds (default: the record plus 1 s)')
    parser.add_argument('--control-start', type=float, default=DEFAULT_CONTROL_START,
                        help='time (s) from which the voltage is applied (default 1)')
    parser.add_argument('--structure-error', type=float, default=0.0,
                        help="relative error of the controllers' nominal k, c, m (e.g. 0.3)")
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of the sensor noise and of the fault injection')
    parser.add_argument('--sensors', choices=('ideal', 'lab'), default='ideal',
                        help='the sensor set: ideal (every state measured) or lab '
                             '(accelerations, stroke, force; the rest estimated)')
    parser.add_argument('--noise', type=float, default=0.0,
                        help="sensor noise std as a fraction of each signal's passive-off peak")
    parser.add_argument('--voltage-delay', type=int, default=0,
                        help='samples between a voltage command and the damper acting on it')
    parser.add_argument('--voltage-drop', type=float, default=0.0,
                        help='probability that a voltage command is lost (damper holds)')


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr (exit code 2)."""

    def error(self, message):
        """Print ``<prog>: error: <message>`` and a pointer to --help; exit 2."""
        self.exit(2, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


def build_parser():
    """Return the argparse parser of ``mrac``."""
    parser = _Parser(prog='mrac', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)
    sim = sub.add_parser('simulate', help='run one scenario')
    sim.add_argument('--controller', default='adaptive', choices=STRATEGIES)
    _add_scenario_options(sim)
    sim.add_argument('--graph', action='store_true', help='run through the ROS 2 node graph')
    sim.add_argument('--out', help='directory for histories.npz and metrics.json')
    sim.add_argument('--bag', default='runs',
                     help='directory the run is recorded into as a rosbag2 MCAP bag, named '
                     'by scenario, strategy and time (default: runs)')
    sim.add_argument('--no-bag', action='store_true', help='do not record the run')
    sim.add_argument('--json', action='store_true', help='print the metrics as one JSON object')
    sim.set_defaults(func=cmd_simulate)
    demo = sub.add_parser('demo', help='the El Centro comparison table of every strategy')
    _add_scenario_options(demo)
    demo.add_argument('--offline', action='store_true', help='offline runner, not the graph')
    demo.add_argument('--out', default='out/demo', help='where results go')
    demo.set_defaults(func=cmd_demo)
    frf = sub.add_parser('frf', help="frequency responses x''_g -> floor accelerations")
    _add_scenario_options(frf)
    frf.add_argument('--controllers', nargs='+', default=['passive-off', 'passive-on',
                                                          'adaptive'])
    frf.add_argument('--plot', help='write a PNG figure here')
    frf.set_defaults(func=cmd_frf)
    robust = sub.add_parser('robustness', help='the robustness study: records x mismatch x '
                            'strategies, ratios to uncontrolled')
    robust.add_argument('--duration', type=float, default=None,
                        help="simulated seconds per run (default: each record's length + 1 s)")
    robust.add_argument('--record', nargs='*', help='further records (PEER .AT2 or CSV)')
    robust.add_argument('--time-scale', type=float, default=1.0,
                        help='play the --record files this many times faster (default 1)')
    robust.add_argument('--strategies', nargs='+', default=['adaptive', 'lqg', 'passive-on'])
    robust.add_argument('--out', default='out/robustness',
                        help='directory for the results (as mrac study) and robustness.json')
    robust.add_argument('--workers', type=int, metavar='N', help='as for mrac study')
    robust.add_argument('--scheduler', metavar='ADDRESS', help='as for mrac study')
    robust.add_argument('--bags', metavar='DIR', help='also record every run as a bag in DIR')
    robust.add_argument('--from-bags', metavar='DIR',
                        help='tabulate the bags of a --bags run instead of running')
    robust.set_defaults(func=cmd_robustness)
    bench = sub.add_parser('bench', help='benchmarks (prints a table, writes JSON)')
    bench.add_argument('--output', default='bench-results.json')
    bench.add_argument('--quick', action='store_true', help='shorter runs (for a smoke test; '
                       'with --series only the floor and the default graph)')
    bench.add_argument('--series', type=int, metavar='N',
                       help='only the 1 kHz four-process rows (floor, graph, best-effort '
                            'graph), N times each, with the host steal of every row')
    bench.add_argument('--startup', type=int, metavar='N',
                       help='only the start-up rows: seconds from exec until an executable is'
                       ' in the graph, N starts per discovery setting')
    bench.add_argument('--study', action='store_true',
                       help='only the study rows: runs per minute of 30 s adaptive runs on a '
                       'local Dask cluster of 1 and 2 workers, beside the compiled loop')
    bench.add_argument('--tune-host', action='store_true',
                       help="let the real-time rows change a machine setting: the KVM guest's"
                       ' idle polling (/sys/module/haltpoll/parameters/guest_halt_poll_ns, '
                       'MRAC_HALT_POLL_NS or 1 ms, 0 for the rows without it; restored after)')
    bench.set_defaults(func=cmd_bench)
    table = sub.add_parser('params', help="the parameter schema: a node's parameters with "
                           'unit, range and when a change takes effect')
    table.add_argument('node', nargs='?', help=f'one of {", ".join(params.NODES)} (default: '
                       'every parameter)')
    table.add_argument('--write', action='store_true', help='rewrite the generated tables of '
                       'README.md and doc/parameters.md in the current directory')
    table.set_defaults(func=cmd_params)
    bag_commands.register(sub)
    study_command.register(sub)
    return parser


def main(argv=None):
    """Entry point of ``mrac``: one clear line and exit code 2 on any bad input."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f'mrac: error: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:
        print(f'mrac: error: {exc.filename or ""}: {exc.strerror or exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
