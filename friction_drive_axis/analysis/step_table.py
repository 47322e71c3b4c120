"""
The step table in nm and ms that ``analyze_bag`` and ``simulate`` print, one line per step.

:data:`METRIC_COLUMNS` is the one list of the metric columns: the text table here and the HTML
report (:mod:`~friction_drive_axis.analysis.report`) both render it. Kept apart from the report
so that ``simulate`` prints the table without importing the bag reader and matplotlib.

A number is printed only where it means something; otherwise the cell says why
(:data:`LEGEND`): ``n.s.`` a crossing, Delta-t or overshoot of a step whose move is not
significant, ``n/m`` one of a step smaller than twice its noise band, or a settling or
in-position time whose band is not narrower than half the step (not measurable), ``never`` a
step that did not settle inside its window; ``-`` a value that is not known (no true position,
no nominal run). Columns headed ``T`` are the true carriage position.
"""

from dataclasses import dataclass
import math
import textwrap
from typing import List, Optional, Sequence

from friction_drive_axis.core.steps.metrics import (in_position_measurable, StepMetrics, timed,
                                                    true_timed)
from friction_drive_axis.core.steps.settling import BAND_TOO_WIDE, NOT_SETTLED

#: what the cells that hold no number mean
LEGEND = ('n.s. = the move is not significant; n/m = not measurable (the step is not wider '
          'than twice its noise band or settling band); never = not settled inside the '
          'window; - = not known; T = true carriage position')


@dataclass(frozen=True)
class Column:
    """
    One metric column: its field of StepMetrics and how it is shown.

    ``kind``: ``plain`` (the number), ``timed`` / ``true_timed`` (only where
    ``metrics.timed`` / ``metrics.true_timed``), ``in_position`` (only for a window narrower
    than half the step), ``settle`` / ``true_settle`` (a settling time, or why there is none).
    """

    field: str
    head: str
    unit: str
    scale: float
    digits: int
    width: int
    signed: bool = False
    kind: str = 'plain'


#: the metric columns of every step table, in order
METRIC_COLUMNS = (
    Column('size_m', 'size', 'nm', 1e9, 1, 7, True),
    Column('t50_s', 't50', 'ms', 1e3, 1, 6, kind='timed'),
    Column('t90_s', 't90', 'ms', 1e3, 1, 6, kind='timed'),
    Column('settling_time_s', 'settle', 'ms', 1e3, 1, 6, kind='settle'),
    Column('in_position_s', 'in pos', 'ms', 1e3, 1, 6, kind='in_position'),
    Column('overshoot_m', 'over', 'nm', 1e9, 2, 5, kind='timed'),
    Column('steady_state_error_mean_m', 'ss err', 'nm', 1e9, 2, 6, True),
    Column('steady_state_error_rms_m', 'ss rms', 'nm', 1e9, 2, 6),
    Column('shift_se_m', 'se', 'nm', 1e9, 2, 5),
    Column('delay_s', 'dt', 'ms', 1e3, 1, 6, kind='timed'),
    Column('true_delay_s', 'T dt', 'ms', 1e3, 1, 6, kind='true_timed'),
    Column('true_overshoot_m', 'T over', 'nm', 1e9, 2, 6, kind='true_timed'),
    Column('true_settling_time_s', 'T settle', 'ms', 1e3, 1, 8, kind='true_settle'),
    Column('true_jitter_rms_m', 'T jit', 'nm', 1e9, 2, 5),
)
#: the verdict columns after the metrics: head, field, width
FLAG_COLUMNS = (('sig', 'significant', 3), ('acc', 'accurate', 3), ('resolved', 'resolved', 8))


def fixed(x: float, scale: float, width: int, digits: int, signed: bool = False) -> str:
    """Return ``x * scale`` right-aligned in ``width``, ``digits`` decimals; ``-`` if missing."""
    if not isinstance(x, float) or not math.isfinite(x):
        return f'{"-":>{width}}'
    return f'{x * scale:>{"+" if signed else ""}{width}.{digits}f}'


def _why_not_settled(note: str) -> str:
    return {BAND_TOO_WIDE: 'n/m', NOT_SETTLED: 'never'}.get(note, '-')


def cell(m: StepMetrics, c: Column, width: int) -> str:
    """Return one metric cell: the number, or why there is none."""
    value = getattr(m, c.field)
    why = ''
    if c.kind == 'timed' and not timed(m):
        why = 'n.s.' if not m.significant else 'n/m'
    elif c.kind == 'true_timed' and not true_timed(m):
        why = ('-' if not math.isfinite(m.true_jitter_rms_m) else
               'n.s.' if not m.significant else 'n/m')
    elif c.kind == 'in_position' and not in_position_measurable(m):
        why = 'n/m'
    elif c.kind in ('settle', 'true_settle') and not math.isfinite(value):
        note = m.settling_note if c.kind == 'settle' else m.true_settling_note
        why = _why_not_settled(note)
    if why:
        return f'{why:>{width}}'
    return fixed(value, c.scale, width, c.digits, c.signed)


def metric_cells(m: StepMetrics, width: bool = True) -> List[str]:
    """Return the metric and verdict columns of one step as text (right-aligned if ``width``)."""
    cells = [cell(m, c, c.width if width else 0) for c in METRIC_COLUMNS]
    return cells + [f'{"yes" if getattr(m, name) else "NO":>{w if width else 0}}'
                    for _, name, w in FLAG_COLUMNS]


def metric_heads(units_in_brackets: bool = False) -> List[str]:
    """Return the column heads: ``'t50 ms'`` (text), or ``'t50 [ms]'`` (HTML), then verdicts."""
    heads = [f'{c.head} [{c.unit}]' if units_in_brackets else f'{c.head} {c.unit}'
             for c in METRIC_COLUMNS]
    return heads + [head for head, _, _ in FLAG_COLUMNS]


def metrics_table(metrics: Sequence[StepMetrics], key_head: str, keys: Sequence[str],
                  live: Optional[Sequence[str]] = None) -> str:
    """
    Render step metrics in nm and ms, one line each under two header lines, then the legend.

    :param metrics: the steps' metrics.
    :param key_head: the header of the columns that name the steps (plan, step...).
    :param keys: the text of those columns, per step.
    :param live: per step, how it compares with the live metrics (None: no such column).
    """
    width = len(key_head)
    names = [f'{c.head:>{c.width}}' for c in METRIC_COLUMNS]
    units = [f'{c.unit:>{c.width}}' for c in METRIC_COLUMNS]
    names += [f'{h:>{w}}' for h, _, w in FLAG_COLUMNS]
    units += [' ' * w for _, _, w in FLAG_COLUMNS]
    rows = [f'{key_head} ' + ' '.join(names) + ('' if live is None else '  live'),
            (f'{"":>{width}} ' + ' '.join(units)).rstrip()]
    for k, (key, m) in enumerate(zip(keys, metrics)):
        rows.append(f'{key} ' + ' '.join(metric_cells(m))
                    + ('' if live is None else '  ' + live[k]))
    rows.extend(textwrap.wrap(LEGEND, 99))
    return '\n'.join(rows)
