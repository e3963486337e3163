"""
Running a study's runs: serially in this process, or on Dask (a local cluster or a given one).

On Dask a task is a batch of consecutive runs (:func:`batch_size`); it holds their RunSpecs
and ground motions, so workers need only the package, no shared file system. At most
:data:`IN_FLIGHT_PER_WORKER` tasks per worker thread are submitted at a time and results are
saved as they come (:class:`store.ResultStore`), so the client's memory does not grow with the
number of runs. A worker that dies takes its tasks with it; the scheduler gives them to
another worker (Dask's ``distributed.scheduler.allowed-failures`` times). Results depend on the
RunSpec alone, so any number of workers, in any order, gives the same table.
"""

import contextlib
import logging
import os
import sys
import time

from mr_adaptive_control.study.runs import execute

#: Tasks submitted per worker thread at a time: enough to keep every worker busy.
IN_FLIGHT_PER_WORKER = 4
#: Runs per task at most: Dask costs its client and scheduler ~5 ms of CPU per task, a 30 s
#: adaptive run 30-50 ms of a worker's; 8 runs a task make that 0.6 ms a run.
MAX_RUNS_PER_TASK = 8
#: Tasks per worker thread at least (when there are runs enough), for the load balance.
TASKS_PER_THREAD = 8
#: The workers' environment: glibc gives a thread other than the main one (a worker runs its
#: tasks in one) its own malloc arena, which returns each run's arrays to the system and
#: faults them in again on the next run, 15-20 % of a run; one arena keeps them.
WORKER_ENVIRONMENT = {'MALLOC_ARENA_MAX': '1'}
#: Seconds between two saves of the results (and at most this much work is lost to SIGKILL).
SAVE_EVERY = 2.0


class Progress:
    """A one-line progress report: runs done, runs/s, ETA; a summary line at the end."""

    def __init__(self, total, stream=sys.stderr, every=None):
        self.total, self.stream = total, stream
        self.tty = getattr(stream, 'isatty', lambda: False)()
        self.every = every if every is not None else (0.2 if self.tty else 10.0)
        self.done = self.failed = 0
        self.started = self._shown = time.monotonic()

    def update(self, failed):
        """Count one finished run (``failed`` if it raised) and redraw when it is time."""
        self.done += 1
        self.failed += bool(failed)
        now = time.monotonic()
        if now - self._shown >= self.every or self.done == self.total:
            self._shown = now
            self._show(self.line(), final=False)

    def rate(self):
        """Return the runs finished per second so far."""
        return self.done / max(time.monotonic() - self.started, 1e-9)

    def line(self):
        """Return the progress line."""
        rate = self.rate()
        left = (self.total - self.done) / rate if rate > 0 else float('inf')
        width = 24
        filled = int(width * self.done / self.total) if self.total else width
        eta = time.strftime('%H:%M:%S', time.gmtime(left)) if left < 86400 * 30 else '-'
        failed = f', {self.failed} failed' if self.failed else ''
        return (f'[{"#" * filled}{"." * (width - filled)}] {self.done}/{self.total} runs'
                f'{failed}  {rate:.1f} runs/s  ETA {eta}')

    def _show(self, text, final):
        end = '\n' if final or not self.tty else ''
        self.stream.write(('\r' if self.tty else '') + text + end)
        self.stream.flush()

    def close(self, summary):
        """End the progress line and print ``summary``."""
        if self.tty and self.done:
            self.stream.write('\n')
        self._show(summary, final=True)


def run_serially(specs, records, store, story_heights, bag_dir=None, progress=None):
    """Compute ``specs`` one after the other in this process, saving each result."""
    saved = time.monotonic()
    try:
        for spec in specs:
            outcome = execute(spec, records[spec.record].motion, story_heights, bag_dir)
            store.add(spec, outcome)
            if progress is not None:
                progress.update(outcome['error'] is not None)
            if time.monotonic() - saved >= SAVE_EVERY:
                store.flush()
                saved = time.monotonic()
    finally:
        store.flush()


def run_on_dask(specs, records, store, story_heights, client, bag_dir=None, progress=None):
    """Compute ``specs`` on the Dask cluster of ``client``, saving results as they come."""
    from distributed import as_completed
    threads = max(1, sum(client.nthreads().values()))
    size = batch_size(len(specs), threads)
    batches = (specs[i:i + size] for i in range(0, len(specs), size))
    by_key = {}

    def submit():
        batch = next(batches, None)
        if batch is None:
            return None
        key = f'mrac-runs-{batch[0].key}-{len(batch)}'
        by_key[key] = batch
        motions = {spec.record: records[spec.record].motion for spec in batch}
        return client.submit(execute_batch, batch, motions, story_heights, bag_dir, key=key,
                             pure=False)

    first = [f for f in (submit() for _ in range(IN_FLIGHT_PER_WORKER * threads)) if f]
    running = as_completed(first)
    saved = time.monotonic()
    try:
        for future in running:
            batch = by_key.pop(future.key)
            for spec, outcome in zip(batch, _outcomes(future, batch)):
                store.add(spec, outcome)
                if progress is not None:
                    progress.update(outcome['error'] is not None)
            future.release()
            following = submit()
            if following is not None:
                running.add(following)
            if time.monotonic() - saved >= SAVE_EVERY:
                store.flush()
                saved = time.monotonic()
    finally:
        store.flush()


def batch_size(runs, threads):
    """
    Return the runs per Dask task.

    Enough to make Dask's own cost per run small, few enough that every worker thread still
    gets :data:`TASKS_PER_THREAD` tasks to balance the load.
    """
    return max(1, min(MAX_RUNS_PER_TASK, runs // (threads * TASKS_PER_THREAD)))


def execute_batch(specs, motions, story_heights, bag_dir=None):
    """Run ``specs`` one after the other (:func:`runs.execute`); return their outcomes."""
    return [execute(spec, motions[spec.record], story_heights, bag_dir) for spec in specs]


def _outcomes(future, batch):
    """Return the task's outcomes; a task Dask gave up on (e.g. its workers died) fails all."""
    try:
        return future.result()
    except Exception as exc:        # the task, not the runs, failed: record it, go on
        return [{'key': spec.key, 'measures': None, 'seconds': 0.0,
                 'error': f'{type(exc).__name__} on Dask: {exc}'} for spec in batch]


@contextlib.contextmanager
def dask_client(scheduler=None, workers=None):
    """
    Yield a distributed Client: of the scheduler at ``scheduler``, or of a local cluster.

    The local cluster has ``workers`` worker processes (default: one per core) of one thread
    each: the runs are compiled numba loops that hold the GIL.
    """
    from distributed import Client, LocalCluster
    if scheduler is not None:
        with Client(scheduler, timeout='20s') as client:
            yield client
        return
    count = workers or os.cpu_count() or 1
    with LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.ERROR,
                      env=WORKER_ENVIRONMENT) as cluster, \
            Client(cluster) as client:
        yield client
