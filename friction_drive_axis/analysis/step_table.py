"""
The step table in nm and ms that ``analyze_bag`` and ``simulate`` print, one line per step.

Kept apart from :mod:`~friction_drive_axis.analysis.report` so that ``simulate`` prints it without
importing the bag reader and matplotlib.
"""

import math
from typing import Optional, Sequence

from friction_drive_axis.core.steps.metrics import StepMetrics


def fixed(x: float, scale: float, width: int, digits: int, signed: bool = False) -> str:
    """Return ``x * scale`` right-aligned in ``width``, ``digits`` decimals; ``-`` if missing."""
    if not isinstance(x, float) or not math.isfinite(x):
        return f'{"-":>{width}}'
    return f'{x * scale:>{"+" if signed else ""}{width}.{digits}f}'


def metrics_table(metrics: Sequence[StepMetrics], key_head: str, keys: Sequence[str],
                  live: Optional[Sequence[str]] = None) -> str:
    """
    Render step metrics in nm and ms, one line each under a header line.

    :param metrics: the steps' metrics.
    :param key_head: the header of the columns that name the steps (plan, step...).
    :param keys: the text of those columns, per step.
    :param live: per step, how it compares with the live metrics (None: no such column).
    """
    head = (f'{key_head} {"size nm":>8} {"t10 ms":>7} {"t50 ms":>7} {"t90 ms":>7} '
            f'{"settle ms":>9} {"over nm":>7} {"ss err nm":>9} {"ss rms nm":>9} {"dt ms":>7}  '
            f'resolved{"" if live is None else "  live"}')
    rows = [head]
    for k, (key, m) in enumerate(zip(keys, metrics)):
        rows.append(
            f'{key} {fixed(m.size_m, 1e9, 8, 1, True)} '
            f'{fixed(m.t10_s, 1e3, 7, 1)} {fixed(m.t50_s, 1e3, 7, 1)} {fixed(m.t90_s, 1e3, 7, 1)} '
            f'{fixed(m.settling_time_s, 1e3, 9, 1)} {fixed(m.overshoot_m, 1e9, 7, 2)} '
            f'{fixed(m.steady_state_error_mean_m, 1e9, 9, 2)} '
            f'{fixed(m.steady_state_error_rms_m, 1e9, 9, 2)} {fixed(m.delay_s, 1e3, 7, 1)}  '
            f'{"yes" if m.resolved else "NO":>8}{"" if live is None else "  " + live[k]}')
    return '\n'.join(rows)
