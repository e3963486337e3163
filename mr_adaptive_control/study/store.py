"""
A study's results on disk: appended atomically, read back to resume, assembled into tables.

Finished runs go to ``DIR/runs/part-*.parquet``, a few at a time: each part is written to a
temporary name and renamed, so a part is either whole or absent, whatever stops the study
(Ctrl-C, SIGKILL, a lost machine). A part holds each run's labels, its error (or none) and
its raw response measures. Starting the same study again reads the parts and computes only
the runs without a result. The tables (``results.parquet``, ``results.csv``) are assembled
from the parts, in the study's run order, and also replace the previous ones atomically.
"""

import glob
import json
import math
import os

import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from mr_adaptive_control.study import criteria

#: Rows per row group of the assembled tables (bounds the memory of the assembly).
ROWS_PER_GROUP = 10000


class ResultStore:
    """The finished runs of a study folder: {key: {'error': ..., 'measures': ...}}."""

    def __init__(self, directory):
        self.directory = os.fspath(directory)
        self.parts = os.path.join(self.directory, 'runs')
        os.makedirs(self.parts, exist_ok=True)
        self.results = {}
        self._pending = []
        self._next_part = 0
        for path in sorted(glob.glob(os.path.join(self.parts, '*.tmp'))):
            os.remove(path)                 # a part that was being written when we stopped
        for path in sorted(glob.glob(os.path.join(self.parts, 'part-*.parquet'))):
            for row in pq.read_table(path).to_pylist():
                self._keep(row)
            self._next_part += 1

    def _keep(self, row):
        key = row['key']
        # a success is never replaced by a failure of the same run
        if row['error'] is None or self.results.get(key, {}).get('error', '') is not None:
            self.results[key] = {'error': row['error'], 'measures': json.loads(row['measures'])
                                 if row['measures'] is not None else None}

    def finished(self, key):
        """Return whether the run ``key`` has a result without error."""
        return key in self.results and self.results[key]['error'] is None

    def add(self, spec, outcome):
        """Keep the outcome of ``spec`` (:func:`runs.execute`'s dict); :meth:`flush` saves it."""
        row = {**spec.labels(), 'error': outcome['error'],
               'measures': None if outcome['measures'] is None else
               json.dumps(outcome['measures'])}
        self._keep(row)
        self._pending.append(row)

    def flush(self):
        """Write the kept outcomes as one part, atomically."""
        if not self._pending:
            return
        path = os.path.join(self.parts, f'part-{self._next_part:06d}-{os.getpid()}.parquet')
        pq.write_table(pa.Table.from_pylist(self._pending), path + '.tmp')
        os.replace(path + '.tmp', path)
        self._next_part += 1
        self._pending = []

    def rows(self, specs, floors):
        """
        Yield one table row per spec with a result: labels, parameters, measures, criteria.

        The criteria are the run's measures against those of its uncontrolled reference
        (:func:`criteria.criteria`); they are NaN when the run or its reference failed.
        """
        names = criteria.criterion_names(floors)
        measured = next((r['measures'] for r in self.results.values() if r['measures']), {})
        for spec in specs:
            result = self.results.get(spec.key)
            if result is None:
                continue
            row = {**spec.labels(), 'error': result['error']}
            row.update({f'param.{k}': v for k, v in sorted(spec.values.items())})
            measures = result['measures']
            reference = self.results.get(spec.reference, {}).get('measures')
            row.update({f'measure.{k}': (measures or {}).get(k, math.nan) for k in measured})
            if measures is not None and reference is not None:
                row.update(criteria.criteria(measures, reference))
            else:
                row.update({name: math.nan for name in names})
                if result['error'] is None:
                    row['error'] = 'its uncontrolled reference run failed'
            yield row


def write_tables(rows, directory):
    """Write ``rows`` to results.parquet and results.csv in ``directory``; return the paths."""
    parquet = os.path.join(directory, 'results.parquet')
    csv = os.path.join(directory, 'results.csv')
    writer = csv_writer = None
    schema = None
    try:
        for chunk in _chunks(rows, ROWS_PER_GROUP):
            table = pa.Table.from_pylist(chunk, schema=schema)
            if writer is None:
                # a column without a value in the first rows (the errors) is text
                schema = pa.schema([pa.field(f.name, pa.string()) if pa.types.is_null(f.type)
                                    else f for f in table.schema])
                table = table.cast(schema)
                writer = pq.ParquetWriter(parquet + '.tmp', schema)
                csv_writer = pa_csv.CSVWriter(csv + '.tmp', _flat(table).schema)
            writer.write_table(table)
            csv_writer.write_table(_flat(table))
    finally:
        for handle in (writer, csv_writer):
            if handle is not None:
                handle.close()
    if writer is None:
        return []
    os.replace(parquet + '.tmp', parquet)
    os.replace(csv + '.tmp', csv)
    return [parquet, csv]


def _flat(table):
    """Return ``table`` with list columns as JSON text (a CSV cell holds one value)."""
    for i, field in enumerate(table.schema):
        if pa.types.is_list(field.type):
            text = pa.array([None if v is None else json.dumps(v)
                             for v in table.column(i).to_pylist()], pa.string())
            table = table.set_column(i, field.name, text)
    return table


def _chunks(rows, size):
    chunk = []
    for row in rows:
        chunk.append(row)
        if len(chunk) == size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk
