"""
``mrac study FILE.yaml``: run a study and write its table, summary and figures.

Writes ``DIR/results.parquet`` and ``DIR/results.csv`` (one row per run: labels, every
parameter, the raw measures and the criteria), ``DIR/summary.md`` and ``DIR/figures/``; DIR
is ``--out`` or the study file's ``out``. Exit 0 when every run finished, 1 when some failed
(they are listed in the summary), 2 for a bad study file, 130 on Ctrl-C (the finished runs
are kept: the same command goes on from there).
"""

import os
import sys

from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.study import engine, report, store as store_mod
from mr_adaptive_control.study.spec import load_study, REFERENCE


def register(sub):
    """Add the ``study`` subcommand to the ``mrac`` subparsers ``sub``."""
    study = sub.add_parser('study', help='run a study file (records x strategies x dampers x '
                           'variants) serially or on Dask; results, summary and figures')
    study.add_argument('file', help='the study file (YAML; see mr_adaptive_control/study/'
                       'spec.py and config/robustness_study.yaml)')
    study.add_argument('--out', help="output folder (default: the study file's out:)")
    study.add_argument('--scheduler', metavar='ADDRESS',
                       help='run on this Dask scheduler (e.g. tcp://host:8786) instead of a '
                       'local cluster')
    study.add_argument('--workers', type=int, metavar='N',
                       help='worker processes of the local cluster (default: one per core); '
                       '0 runs serially in this process, without Dask')
    study.add_argument('--bags', metavar='DIR', help='also record every run as a rosbag2 bag '
                       'in DIR (on the machine that computes it)')
    study.set_defaults(func=main)


def main(args):
    """Run the study of ``args``; return the exit code."""
    if args.workers is not None and args.workers < 0:
        raise ConfigError(f'--workers must be >= 0, got {args.workers}')
    if args.workers is not None and args.scheduler:
        raise ConfigError('--workers is for the local cluster; with --scheduler the cluster '
                          'has the workers it has')
    study = load_study(args.file)
    out = args.out or study.out
    outcome = run(study, out, scheduler=args.scheduler, workers=args.workers,
                  bag_dir=args.bags)
    print(f'results: {os.path.join(out, "results.parquet")}, summary: '
          f'{os.path.join(out, "summary.md")}')
    return 0 if not outcome['failed'] else 1


def run(study, out, scheduler=None, workers=None, bag_dir=None, stream=None):
    """
    Run what ``study`` still lacks in ``out`` and write its outputs; return the counts.

    Returns {'runs', 'computed', 'failed', 'rows'}: ``rows`` are the table's rows as dicts,
    without the parameters (those are in the tables only).
    """
    specs = study.runs()
    results = store_mod.ResultStore(out)
    todo = [s for s in specs if not results.finished(s.key)]
    records = {r.name: r for r in study.records}
    progress = engine.Progress(len(todo), stream or sys.stderr)
    try:
        if todo and workers == 0:
            engine.run_serially(todo, records, results, study.story_heights, bag_dir, progress)
        elif todo:
            with engine.dask_client(scheduler, workers) as client:
                engine.run_on_dask(todo, records, results, study.story_heights, client,
                                   bag_dir, progress)
    except KeyboardInterrupt:
        progress.close(f'interrupted: {len(specs) - len(todo) + progress.done} of '
                       f'{len(specs)} runs are saved in {out}; the same command goes on')
        raise
    rows = []           # every run's labels, measures and criteria, for the summary

    def kept(table_rows):
        for row in table_rows:
            rows.append({k: v for k, v in row.items() if not k.startswith('param.')})
            yield row
    store_mod.write_tables(kept(results.rows(specs, len(study.story_heights))), out)
    failed = [r for r in rows if r['error'] is not None]
    progress.close(f'{len(specs)} runs: {len(todo)} computed ({progress.rate():.1f} runs/s),'
                   f' {len(specs) - len(todo)} already done, {len(failed)} failed')
    shown = [r for r in rows if r['strategy'] != REFERENCE]
    report.write_summary(shown, study.criteria, os.path.join(out, 'summary.md'), study.title,
                         study.tradeoff)
    report.write_figures(shown, study.criteria, os.path.join(out, 'figures'))
    if study.tradeoff:
        report.write_tradeoff(shown, *study.tradeoff,
                              os.path.join(out, 'figures', 'tradeoff.png'))
    return {'runs': len(specs), 'computed': len(todo), 'failed': failed, 'rows': rows}
