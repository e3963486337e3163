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

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from mr_adaptive_control.study import criteria

#: Rows per row group of the assembled tables (bounds the memory of the assembly).
ROWS_PER_GROUP = 10000


class ResultStore:
    """
    The finished runs of a study folder.

    While a study runs, only each run's status is held ({key: error or None}, ~100 bytes a
    run); the measures stay in the parts until :meth:`rows` reads them back, as columns.
    """

    def __init__(self, directory):
        self.directory = os.fspath(directory)
        self.parts = os.path.join(self.directory, 'runs')
        os.makedirs(self.parts, exist_ok=True)
        self.status = {}
        self._pending = []
        self._next_part = 0
        for path in sorted(glob.glob(os.path.join(self.parts, '*.tmp'))):
            os.remove(path)                 # a part that was being written when we stopped
        for path in self._part_paths():
            table = pq.read_table(path, columns=['key', 'error'])
            for key, error in zip(*(table.column(c).to_pylist() for c in ('key', 'error'))):
                self._keep(key, error)
            self._next_part += 1

    def _part_paths(self):
        return sorted(glob.glob(os.path.join(self.parts, 'part-*.parquet')))

    def _keep(self, key, error):
        # a success is never replaced by a failure of the same run
        if error is None or self.status.get(key, '') is not None:
            self.status[key] = error

    def finished(self, key):
        """Return whether the run ``key`` has a result without error."""
        return key in self.status and self.status[key] is None

    def add(self, spec, outcome):
        """Keep the outcome of ``spec`` (:func:`runs.execute`'s dict); :meth:`flush` saves it."""
        row = {**spec.labels(), 'error': outcome['error']}
        row.update({f'measure.{k}': v for k, v in (outcome['measures'] or {}).items()})
        self._keep(spec.key, outcome['error'])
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

    def _measures(self):
        """Return (measure names, {key: row}, measures array) of the parts' latest outcomes."""
        tables = [pq.read_table(path) for path in self._part_paths()]
        if not tables:
            return [], {}, np.empty((0, 0))
        table = pa.concat_tables(tables, promote_options='default')
        names = [c[len('measure.'):] for c in table.column_names if c.startswith('measure.')]
        values = np.column_stack([table.column(f'measure.{n}').to_numpy(zero_copy_only=False)
                                  .astype(float) for n in names]) if names else \
            np.empty((table.num_rows, 0))
        index = {}
        for i, (key, error) in enumerate(zip(table.column('key').to_pylist(),
                                             table.column('error').to_pylist())):
            if error is None or key not in index or self.status.get(key) is not None:
                index[key] = i
        return names, index, values

    def rows(self, specs, floors):
        """
        Yield one table row per spec with a result: labels, parameters, measures, criteria.

        The criteria are the run's measures against those of its uncontrolled reference
        (:func:`criteria.criteria`); they are NaN when the run or its reference failed.
        """
        self.flush()
        names = criteria.criterion_names(floors)
        measured, index, values = self._measures()
        for spec in specs:
            if spec.key not in self.status:
                continue
            error = self.status[spec.key]
            row = {**spec.labels(), 'error': error}
            row.update({f'param.{k}': v for k, v in sorted(spec.values.items())})
            own = dict(zip(measured, values[index[spec.key]].tolist()))
            row.update({f'measure.{k}': v for k, v in own.items()})
            if error is None and self.status.get(spec.reference, '') is None:
                reference = dict(zip(measured, values[index[spec.reference]].tolist()))
                row.update(criteria.criteria(own, reference))
            else:
                row.update({name: math.nan for name in names})
                if error is None:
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
