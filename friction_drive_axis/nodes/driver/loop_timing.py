"""
Servo-loop timing statistics: cycle periods, late cycles and command latencies.

ROS-free and clock-free: times are handed in (seconds of a monotonic clock). Percentiles come
from a fixed-resolution histogram (1 us bins by default), so recording costs O(1) per cycle and
a percentile query over a 60 s run at 2 kHz costs one cumulative sum, never a sort; the error of
a percentile is below one bin. Values beyond the histogram's range land in an overflow bin and
still count; the exact maximum is kept separately.
"""

from collections import OrderedDict
import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

#: a cycle is late when its period exceeds this multiple of the nominal period
LATE_FACTOR = 1.5
#: ... and very late beyond this one (two or more cycles lost)
VERY_LATE_FACTOR = 3.0


class Histogram:
    """
    Counts of non-negative durations in fixed bins, with percentiles.

    :param resolution_s: bin width [s].
    :param range_s: upper end of the binned range [s]; longer values go to an overflow bin.
    """

    def __init__(self, resolution_s: float = 1e-6, range_s: float = 0.02) -> None:
        if not resolution_s > 0.0 or not range_s > resolution_s:
            raise ValueError('need 0 < resolution_s < range_s')
        self.resolution_s = resolution_s
        self.range_s = range_s
        self._bins = int(math.ceil(range_s / resolution_s))
        self._counts = np.zeros(self._bins + 1, dtype=np.int64)
        self._inv = 1.0 / resolution_s
        self.reset()

    def reset(self) -> None:
        """Forget every value."""
        self._counts[:] = 0
        self.count = 0
        self.max_s = math.nan
        self.sum_s = 0.0

    def add(self, value_s: float) -> None:
        """Record one duration [s] (negative values count as 0)."""
        i = int(value_s * self._inv) if value_s > 0.0 else 0
        self._counts[i if i < self._bins else self._bins] += 1
        self.count += 1
        self.sum_s += value_s
        if not value_s <= self.max_s:  # also true while max is nan
            self.max_s = value_s

    def percentile(self, q: float) -> float:
        """
        Return a percentile ``q`` (0-100) [s]: the centre of the bin holding it.

        ``nan`` when empty; the exact maximum for ``q = 100`` or when the percentile falls in
        the overflow bin.
        """
        return self.percentiles((q,))[0]

    def percentiles(self, qs: Sequence[float]) -> List[float]:
        """Return the percentiles ``qs`` (as :meth:`percentile`) with one cumulative sum."""
        if self.count == 0:
            return [math.nan] * len(qs)
        cumulative = np.cumsum(self._counts)
        out = []
        for q in qs:
            if q >= 100.0:
                out.append(self.max_s)
                continue
            rank = max(1, int(math.ceil(q / 100.0 * self.count)))
            i = int(np.searchsorted(cumulative, rank))
            out.append(self.max_s if i >= self._bins
                       else min((i + 0.5) * self.resolution_s, self.max_s))
        return out

    @property
    def mean_s(self) -> float:
        """Mean of the values [s] (nan when empty)."""
        return self.sum_s / self.count if self.count else math.nan


class LoopTiming:
    """
    Period and lateness of a periodic loop: call :meth:`cycle` at the start of each cycle.

    Keeps two sets of statistics: ``total`` since construction (or :meth:`reset`) and
    ``window`` since the last :meth:`take_window` (what a diagnostics period reports).

    :param period_s: nominal period [s].
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.late_threshold_s = LATE_FACTOR * period_s
        self.very_late_threshold_s = VERY_LATE_FACTOR * period_s
        self.total = Histogram()
        self.window = Histogram()
        self.cycles = 0
        self.late = 0
        self.very_late = 0
        self.window_late = 0
        self._last_s: Optional[float] = None

    def reset(self) -> None:
        """Forget everything, including the last cycle time."""
        self.total.reset()
        self.window.reset()
        self.cycles = self.late = self.very_late = self.window_late = 0
        self._last_s = None

    def restart(self) -> None:
        """Forget the last cycle time only (after a pause that is not a late cycle)."""
        self._last_s = None

    def cycle(self, now_s: float) -> Optional[float]:
        """Note the start of a cycle at ``now_s``; return its period since the previous one."""
        self.cycles += 1
        last, self._last_s = self._last_s, now_s
        if last is None:
            return None
        period = now_s - last
        self.total.add(period)
        self.window.add(period)
        if period > self.late_threshold_s:
            self.late += 1
            self.window_late += 1
            if period > self.very_late_threshold_s:
                self.very_late += 1
        return period

    @property
    def late_fraction(self) -> float:
        """Fraction of measured periods later than ``LATE_FACTOR`` periods (0 when none)."""
        n = self.total.count
        return self.late / n if n else 0.0

    def summary(self, hist: Optional[Histogram] = None, late: Optional[int] = None
                ) -> Dict[str, float]:
        """
        Return period p50/p99/p99.9/max [s], count and late count of ``hist`` (total).

        The total adds ``late_3t``: periods longer than :data:`VERY_LATE_FACTOR` periods.
        """
        total = hist is None
        hist = self.total if hist is None else hist
        late = self.late if late is None else late
        p50, p99, p999 = hist.percentiles((50.0, 99.0, 99.9))
        out = {'period_p50_s': p50, 'period_p99_s': p99, 'period_p999_s': p999,
               'period_max_s': hist.max_s, 'periods': hist.count, 'late': late}
        if total:
            out['late_3t'] = self.very_late
        return out

    def take_window(self) -> Dict[str, float]:
        """Return the window's summary and start a new window."""
        hist, late = self.swap_window()
        return self.summary(hist, late)

    def swap_window(self) -> Tuple[Histogram, int]:
        """
        Start a new window; return the old one's histogram and late count.

        O(1) (a fresh histogram): a loop thread holds its lock only for the swap while another
        thread summarises the old window (:meth:`summary`).
        """
        old, late = self.window, self.window_late
        self.window = Histogram(old.resolution_s, old.range_s)
        self.window_late = 0
        return old, late


class CommandLatency:
    """
    Time from publishing a state sample to receiving the command that answers it.

    :param capacity: publish times kept for matching (older ones are forgotten and a late
        answer to them counts as ``unmatched``).
    """

    def __init__(self, capacity: int = 4096) -> None:
        self.capacity = capacity
        self._sent: 'OrderedDict[int, float]' = OrderedDict()
        self.total = Histogram()
        self.window = Histogram()
        self.unmatched = 0

    def sent(self, stamp_ns: int, now_s: float) -> None:
        """Note that the sample stamped ``stamp_ns`` was published at ``now_s``."""
        sent = self._sent
        sent[stamp_ns] = now_s
        if len(sent) > self.capacity:
            sent.popitem(last=False)

    def answered(self, stamp_ns: int, now_s: float) -> Optional[float]:
        """Note the arrival of the command for ``stamp_ns``; return its latency [s] or None."""
        t0 = self._sent.pop(stamp_ns, None)
        if t0 is None:
            self.unmatched += 1
            return None
        latency = now_s - t0
        self.total.add(latency)
        self.window.add(latency)
        return latency

    def clear(self) -> None:
        """Forget the pending publish times (e.g. after a fault)."""
        self._sent.clear()

    def summary(self, hist: Optional[Histogram] = None) -> Dict[str, float]:
        """Return latency p50/p99/max [s] and the count of ``hist`` (total by default)."""
        hist = self.total if hist is None else hist
        p50, p99 = hist.percentiles((50.0, 99.0))
        return {'latency_p50_s': p50, 'latency_p99_s': p99, 'latency_max_s': hist.max_s,
                'latencies': hist.count}

    def take_window(self) -> Dict[str, float]:
        """Return the window's summary and start a new window."""
        return self.summary(self.swap_window())

    def swap_window(self) -> Histogram:
        """Start a new window; return the old one's histogram (see LoopTiming.swap_window)."""
        old = self.window
        self.window = Histogram(old.resolution_s, old.range_s)
        return old
