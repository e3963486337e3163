"""
The study rows of ``mrac bench``: runs per minute on Dask, beside the compiled loop's floor.

The benchmark study is a sweep of the reference controller's sliding gain kappa: N runs of
30 s of El Centro x5 with the fully adaptive loop, no bags, sharing one uncontrolled
reference. It runs through the study engine (tasks on a local Dask cluster, results saved as
parts, as ``mrac study`` does) with one worker and then with two. The floor, measured in the
same run, just before each row: the compiled closed loop alone for one such run, in this
process; it bounds what W workers can do, W x 60 / t_loop runs per minute. (This VM's speed
drifts by tens of per cent within minutes, so each row has its own floor, and the scaling
efficiency is given both as measured and against the floors.) Cluster start-up (and each worker's
first run, which loads the compiled kernels) is timed apart from the steady rate. Memory:
the client's and the workers' resident set size after a quarter and after all of the runs,
and what the client holds to describe each run (``spec_kb_per_run``, by tracemalloc).
"""

import os
import tempfile
import time
import tracemalloc

import numpy as np

from mr_adaptive_control import scenario, strategies
from mr_adaptive_control.core.runner import run
from mr_adaptive_control.study import engine
from mr_adaptive_control.study.spec import parse_study
from mr_adaptive_control.study.store import ResultStore

#: Seconds of El Centro x5 per run.
SECONDS = 30.0
#: The goal, on a 2-core machine: runs per minute with both cores.
GOAL_RUNS_PER_MINUTE = 1000.0
GOAL_EFFICIENCY = 0.85


def kappa_study(runs):
    """Return the benchmark Study: ``runs`` values of kappa, one adaptive run each."""
    kappas = np.geomspace(3.0e3, 3.0e4, runs)
    return parse_study({
        'title': 'bench: kappa sweep', 'records': [{'source': 'el-centro', 'time_scale': 5.0}],
        'duration': SECONDS, 'strategies': ['adaptive'],
        'variants': {f'kappa {k:.6g}': {'reference.kappa': float(k)} for k in kappas},
    }, os.getcwd(), 'bench')


def loop_floor(repeat=5):
    """Return the median wall seconds of the compiled loop alone for one benchmark run."""
    values = strategies.scenario_values('adaptive', **scenario.EL_CENTRO)
    plant, controller = strategies.build('adaptive', values, 1e-3)
    run(plant, controller, 0.05)
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run(plant, controller, SECONDS)
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def _rss_mb():
    import psutil           # here: distributed's dependency, needed only when measuring
    return psutil.Process().memory_info().rss / 2 ** 20


def _cpu_s():
    """Return this process's CPU seconds (the client's and, in it, the local scheduler's)."""
    times = os.times()
    return times.user + times.system


class _Sampler:
    """A Progress stand-in that notes when runs finish and samples memory at a quarter."""

    def __init__(self, client, total):
        self.client, self.total, self.done, self.times = client, total, 0, []
        self.memory = {}

    def update(self, failed):
        if failed:
            raise RuntimeError('a run of the benchmark study failed')
        self.done += 1
        self.times.append(time.perf_counter())
        if self.done in (self.total // 4, self.total):
            self.memory[self.done] = {
                'client_mb': _rss_mb(),
                'workers_mb': sorted(self.client.run(_rss_mb).values())}


def study_rate(workers, runs):
    """Run the benchmark study on ``workers`` local workers; return its figures."""
    study = kappa_study(runs + workers)
    started = time.perf_counter()
    specs = study.runs()
    spec_s = time.perf_counter() - started
    tracemalloc.start()
    described = study.runs()            # held while measured
    spec_bytes = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    del described
    records = {r.name: r for r in study.records}
    with tempfile.TemporaryDirectory() as out:
        store = ResultStore(out)
        started = time.perf_counter()
        with engine.dask_client(None, workers) as client:
            up = time.perf_counter() - started
            # the reference and one run per worker first: each worker loads the kernels
            warm = specs[:1 + workers]
            engine.run_on_dask(warm, records, store, study.story_heights, client)
            warm_s = time.perf_counter() - started - up
            sampler = _Sampler(client, len(specs) - len(warm))
            begin, cpu = time.perf_counter(), _cpu_s()
            engine.run_on_dask(specs[len(warm):], records, store, study.story_heights,
                               client, progress=sampler)
            steady, cpu = time.perf_counter() - begin, _cpu_s() - cpu
    return {'workers': workers, 'runs': sampler.done, 'steady_s': steady,
            'runs_per_minute': 60.0 * sampler.done / steady, 'cluster_start_s': up,
            'warm_up_s': warm_s, 'spec_ms_per_run': 1e3 * spec_s / len(specs),
            'spec_kb_per_run': spec_bytes / 1024 / len(specs),
            'client_cpu_ms_per_run': 1e3 * cpu / sampler.done,
            'memory': {str(k): v for k, v in sampler.memory.items()}}


def study_rows(results, runs_per_worker, out=print):
    """Measure the study rows into ``results['study']``; print their table."""
    rows = []
    for workers in (1, 2):
        floor = loop_floor()
        rows.append(dict(study_rate(workers, runs_per_worker * workers), loop_s=floor))
    efficiency = rows[1]['runs_per_minute'] / (2.0 * rows[0]['runs_per_minute'])
    against_floor = efficiency * rows[1]['loop_s'] / rows[0]['loop_s']
    results['study'] = {'rows': rows, 'efficiency_1_to_2': efficiency,
                        'efficiency_1_to_2_against_floors': against_floor}
    out(f'study on Dask: {SECONDS:g} s runs of El Centro x5, fully adaptive, no bags')
    out('| workers | runs | runs per minute | loop alone (ms) | floor: W x 60 s / loop '
        '| ratio to floor | client + scheduler CPU per run (ms) | cluster start + warm-up (s) '
        '| client / worker RSS at 1/4 -> end (MB) | goal |')
    out('|---|---|---|---|---|---|---|---|---|---|')
    for row in rows:
        ideal = row['workers'] * 60.0 / row['loop_s']
        quarter, end = (row['memory'][k] for k in sorted(row['memory'], key=int))
        memory = (f'{quarter["client_mb"]:.0f} -> {end["client_mb"]:.0f} / '
                  f'{max(quarter["workers_mb"]):.0f} -> {max(end["workers_mb"]):.0f}')
        goal = ''
        if row['workers'] == 2:
            met = row['runs_per_minute'] >= GOAL_RUNS_PER_MINUTE
            goal = f'>= {GOAL_RUNS_PER_MINUTE:.0f}/min: {"met" if met else "missed"}'
        out(f'| {row["workers"]} | {row["runs"]} | {row["runs_per_minute"]:.0f} | '
            f'{1e3 * row["loop_s"]:.0f} | {ideal:.0f} | {row["runs_per_minute"] / ideal:.2f} | '
            f'{row["client_cpu_ms_per_run"]:.1f} | '
            f'{row["cluster_start_s"]:.1f} + {row["warm_up_s"]:.1f} | {memory} | {goal} |')
    met = efficiency >= GOAL_EFFICIENCY
    out(f'scaling efficiency 1 -> 2 workers: {100 * efficiency:.0f} % as measured, '
        f'{100 * against_floor:.0f} % against the floors (goal >= {100 * GOAL_EFFICIENCY:.0f} '
        f'%: {"met" if met else "missed"})')
    return results['study']
