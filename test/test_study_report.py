"""Tests of mr_adaptive_control.study.report: summary statistics, Markdown and figures."""

import math
import os

import pytest

from mr_adaptive_control.study import criteria as C
from mr_adaptive_control.study import report

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
NAMES = ['tracking_error', 'J_peak_drift', 'J_peak_accel']


def _row(record, strategy='adaptive', variant='nominal', amplitude=1.0, error=None, **values):
    """Return a study row of the paper damper with the given criterion values."""
    return dict(record=record, amplitude=amplitude, strategy=strategy, damper='paper',
                variant=variant, error=error, **values)


def _adaptive_rows():
    """
    Return seven adaptive runs: five with J_peak_drift 0.1..0.5 (shuffled), one NaN, one failed.

    J_peak_accel is 0.8 on the first five and 0.9 on the NaN-drift run; tracking_error is
    never defined. The failed run carries numbers that must not count.
    """
    rows = [_row(f'r{i}', J_peak_drift=drift, J_peak_accel=0.8, tracking_error=None)
            for i, drift in enumerate((0.5, 0.1, 0.4, 0.2, 0.3), start=1)]
    rows.append(_row('r6', J_peak_drift=math.nan, J_peak_accel=0.9))
    rows.append(_row('r7', error='RuntimeError: diverged\n  at t = 3.2 s', J_peak_drift=99.0,
                     J_peak_accel=99.0))
    return rows


def test_summary_statistics_by_hand():
    """Median, linear p90 and worst over the records; NaN values and failed runs left out."""
    (summary,) = report.summary_rows(_adaptive_rows(), NAMES)
    assert (summary['strategy'], summary['damper'], summary['variant'],
            summary['amplitude']) == ('adaptive', 'paper', 'nominal', 1.0)
    assert summary['runs'] == 7 and summary['failed'] == 1
    assert summary['J_peak_drift_count'] == 5
    assert summary['J_peak_drift_median'] == pytest.approx(0.3)
    assert summary['J_peak_drift_p90'] == pytest.approx(0.46)   # 0.4 + 0.6 (0.5 - 0.4)
    assert summary['J_peak_drift_worst'] == 0.5
    assert summary['J_peak_accel_count'] == 6
    assert summary['J_peak_accel_median'] == pytest.approx(0.8)
    assert summary['J_peak_accel_p90'] == pytest.approx(0.85)   # between 0.8 and 0.9
    assert summary['J_peak_accel_worst'] == 0.9
    assert summary['tracking_error_count'] == 0
    assert all(math.isnan(summary[f'tracking_error_{s}']) for s in ('median', 'p90', 'worst'))


def test_summary_group_order():
    """Strategies in the table's order (others after, by name), variants as rows have them."""
    rows = [_row('a', strategy=s, variant=v, amplitude=a, J_peak_drift=1.0)
            for s in ('adaptive', 'zz-custom', 'none', 'lqg', 'passive-on', 'aa-custom')
            for v in ('stiff', 'nominal') for a in (10.0, 2.0)]
    keys = [(s['strategy'], s['variant'], s['amplitude'])
            for s in report.summary_rows(rows, ['J_peak_drift'])]
    strategies = ['none', 'passive-on', 'lqg', 'adaptive', 'aa-custom', 'zz-custom']
    assert keys == [(s, v, a) for s in strategies for v in ('stiff', 'nominal')
                    for a in (2.0, 10.0)]
    backwards = [(s['strategy'], s['variant'], s['amplitude'])
                 for s in report.summary_rows(list(reversed(rows)), ['J_peak_drift'])]
    assert backwards == [(s, v, a) for s in strategies for v in ('nominal', 'stiff')
                         for a in (2.0, 10.0)]


def test_summary_markdown(tmp_path):
    """Tables with the J_* criteria first, n/a for no values, the failed run, the legend."""
    rows = _adaptive_rows() + [_row('r1', strategy='passive-on', J_peak_drift=0.7,
                                    J_peak_accel=1.1)]
    path = tmp_path / 'summary.md'
    report.write_summary(rows, NAMES, str(path), 'El Centro suite')
    text = path.read_text(encoding='utf-8')
    lines = text.splitlines()
    assert lines[0] == '# El Centro suite'
    assert '8 runs in 2 groups' in text and 'over 7 records at amplitude 1; 1 failed.' in text
    assert text.index('## J_peak_drift') < text.index('## J_peak_accel') < \
        text.index('## tracking_error')
    drift = lines[lines.index('## J_peak_drift'):lines.index('## J_peak_accel')]
    assert '| strategy | damper | variant | n | median | p90 | worst |' in drift
    assert drift.index('| passive-on | paper | nominal | 1 | 0.7 | 0.7 | 0.7 |') < \
        drift.index('| adaptive | paper | nominal | 5 | 0.3 | 0.46 | 0.5 |')
    assert '| adaptive | paper | nominal | 6 | 0.8 | 0.85 | 0.9 |' in text
    assert '| adaptive | paper | nominal | 0 | n/a | n/a | n/a |' in text
    failed = lines[lines.index('## Failed runs'):lines.index('## Criteria')]
    assert [line for line in failed if line.startswith('- ')] == [
        '- r7, amplitude 1, adaptive, paper, nominal: RuntimeError: diverged at t = 3.2 s']
    legend = lines[lines.index('## Criteria'):]
    row = next(r for r in C.CRITERIA if r.name == 'J_peak_drift')
    assert f'- `J_peak_drift`: {row.formula} — {row.meaning}' in legend
    assert not any('J_base_shear' in line for line in legend)   # not among NAMES


def test_summary_markdown_with_amplitudes(tmp_path):
    """Several amplitudes: an amplitude column; no failure: 'None.'."""
    rows = [_row('r1', amplitude=a, J_peak_drift=a / 4.0) for a in (0.5, 2.0)]
    path = tmp_path / 'summary.md'
    report.write_summary(rows, ['J_peak_drift'], str(path), 'IDA')
    text = path.read_text(encoding='utf-8')
    assert '| strategy | damper | variant | amplitude | n | median | p90 | worst |' in text
    assert '| adaptive | paper | nominal | 0.5 | 1 | 0.125 | 0.125 | 0.125 |' in text
    assert '| adaptive | paper | nominal | 2 | 1 | 0.5 | 0.5 | 0.5 |' in text
    assert '## Failed runs\n\nNone.\n' in text


def _assert_pngs(paths):
    """Every path is a PNG that matplotlib drew something into."""
    for path in paths:
        with open(path, 'rb') as stream:
            data = stream.read()
        assert data.startswith(PNG_SIGNATURE), path
        assert len(data) > 10_000, path


def test_figures_single_amplitude(tmp_path):
    """One panel per J_* criterion, no figure versus amplitude; NaN columns and failures drawn."""
    names = C.criterion_names(3)
    rows = _adaptive_rows() + [_row('r1', strategy='passive-on', **dict.fromkeys(names, 0.6))]
    paths = report.write_figures(rows, names, str(tmp_path / 'figures'))
    assert [os.path.basename(p) for p in paths] == ['criteria_distribution.png']
    assert os.listdir(tmp_path / 'figures') == ['criteria_distribution.png']
    _assert_pngs(paths)


def test_figures_several_amplitudes_and_variants(tmp_path):
    """With two amplitudes the criteria-versus-amplitude figure is drawn too."""
    rows = [_row(f'r{i}', strategy=s, variant=v, amplitude=a, J_peak_drift=0.1 * i * a,
                 J_peak_command=math.nan)
            for i in range(1, 4) for s in ('passive-on', 'adaptive')
            for v in ('nominal', 'stiff') for a in (0.5, 1.5)]
    rows.append(_row('r9', amplitude=1.5, error='ValueError: bad record'))
    paths = report.write_figures(rows, ['J_peak_drift', 'J_peak_command', 'tracking_error'],
                                 str(tmp_path))
    assert [os.path.basename(p) for p in paths] == ['criteria_distribution.png',
                                                    'criteria_vs_amplitude.png']
    _assert_pngs(paths)
    assert report.write_figures([], ['J_peak_drift'], str(tmp_path / 'empty')) == []


def test_figures_of_many_records(tmp_path):
    """More values per box than report.DOTS_UP_TO: the box plot is drawn all the same."""
    rows = [_row(f'r{i}', J_peak_drift=0.01 * i) for i in range(report.DOTS_UP_TO + 10)]
    paths = report.write_figures(rows, ['J_peak_drift'], str(tmp_path))
    assert [os.path.basename(p) for p in paths] == ['criteria_distribution.png']
    _assert_pngs(paths)
