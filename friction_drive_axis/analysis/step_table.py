"""
The step table in nm and ms that ``analyze_bag`` and ``simulate`` print, one line per step.

:data:`METRIC_COLUMNS` is the one list of the metric columns: the text table here and the HTML
report (:mod:`~friction_drive_axis.analysis.report`) both render it. Kept apart from the report
so that ``simulate`` prints the table without importing the bag reader and matplotlib.
"""

from dataclasses import dataclass
import math
from typing import List, Optional, Sequence

from friction_drive_axis.core.steps.metrics import StepMetrics


@dataclass(frozen=True)
class Column:
    """One metric column: its field of StepMetrics and how it is shown."""

    field: str
    head: str
    unit: str
    scale: float
    digits: int
    width: int
    signed: bool = False


#: the metric columns of every step table, in order
METRIC_COLUMNS = (
    Column('size_m', 'size', 'nm', 1e9, 1, 8, True),
    Column('t10_s', 't10', 'ms', 1e3, 1, 7),
    Column('t50_s', 't50', 'ms', 1e3, 1, 7),
    Column('t90_s', 't90', 'ms', 1e3, 1, 7),
    Column('settling_time_s', 'settle', 'ms', 1e3, 1, 9),
    Column('overshoot_m', 'over', 'nm', 1e9, 2, 7),
    Column('steady_state_error_mean_m', 'ss err', 'nm', 1e9, 2, 9),
    Column('steady_state_error_rms_m', 'ss rms', 'nm', 1e9, 2, 9),
    Column('delay_s', 'dt', 'ms', 1e3, 1, 7),
)


def fixed(x: float, scale: float, width: int, digits: int, signed: bool = False) -> str:
    """Return ``x * scale`` right-aligned in ``width``, ``digits`` decimals; ``-`` if missing."""
    if not isinstance(x, float) or not math.isfinite(x):
        return f'{"-":>{width}}'
    return f'{x * scale:>{"+" if signed else ""}{width}.{digits}f}'


def metric_cells(m: StepMetrics, width: bool = True) -> List[str]:
    """Return the metric columns of one step as text (right-aligned when ``width``)."""
    return [fixed(getattr(m, c.field), c.scale, c.width if width else 0, c.digits, c.signed)
            for c in METRIC_COLUMNS] + [f'{"yes" if m.resolved else "NO":>{8 if width else 0}}']


def metric_heads(units_in_brackets: bool = False) -> List[str]:
    """Return the metric column heads: ``'t50 ms'`` (text), or ``'t50 [ms]'`` (HTML)."""
    heads = [f'{c.head} [{c.unit}]' if units_in_brackets else f'{c.head} {c.unit}'
             for c in METRIC_COLUMNS]
    return heads + ['resolved']


def metrics_table(metrics: Sequence[StepMetrics], key_head: str, keys: Sequence[str],
                  live: Optional[Sequence[str]] = None) -> str:
    """
    Render step metrics in nm and ms, one line each under a header line.

    :param metrics: the steps' metrics.
    :param key_head: the header of the columns that name the steps (plan, step...).
    :param keys: the text of those columns, per step.
    :param live: per step, how it compares with the live metrics (None: no such column).
    """
    heads = metric_heads()
    widths = [c.width for c in METRIC_COLUMNS] + [8]
    head = (f'{key_head} ' + ' '.join(f'{h:>{w}}' for h, w in zip(heads[:-1], widths))
            + f'  {heads[-1]}' + ('' if live is None else '  live'))
    rows = [head]
    for k, (key, m) in enumerate(zip(keys, metrics)):
        cells = metric_cells(m)
        rows.append(f'{key} ' + ' '.join(cells[:-1]) + f'  {cells[-1]}'
                    + ('' if live is None else '  ' + live[k]))
    return '\n'.join(rows)
