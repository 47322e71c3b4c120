"""
A growing buffer of time-stamped position samples with gap counting.

Stamps are integer nanoseconds on the driver's time base. A stamp more than 1.5 periods after
the previous one counts the ticks in between as missing; an equal stamp is a duplicate and
dropped; an earlier one means the time base restarted (the caller decides what to do).
"""

from typing import Optional, Tuple

import numpy as np


class SampleBuffer:
    """
    Samples ``(t_ns, y_m)`` in stamp order, appended one by one and read as numpy views.

    :param period_ns: servo period, for the gap count.
    :param capacity: initial number of samples held before the arrays grow.
    """

    def __init__(self, period_ns: int, capacity: int = 8192) -> None:
        self.period_ns = period_ns
        self._t = np.empty(capacity, dtype=np.int64)
        self._y = np.empty(capacity, dtype=np.float64)
        self._start = 0
        self._end = 0
        self.received = 0
        self.missing = 0
        self.duplicates = 0

    def __len__(self) -> int:
        """Return the number of samples held."""
        return self._end - self._start

    @property
    def last_ns(self) -> Optional[int]:
        """Return the latest stamp (None when empty)."""
        return int(self._t[self._end - 1]) if self._end > self._start else None

    def append(self, t_ns: int, y_m: float) -> Optional[bool]:
        """
        Add a sample.

        :returns: True when stored, False for a duplicate stamp (dropped), None when the stamp
            is earlier than the latest one (not stored).
        """
        last = self.last_ns
        if last is not None:
            if t_ns == last:
                self.duplicates += 1
                return False
            if t_ns < last:
                return None
            gap = t_ns - last
            if 2 * gap > 3 * self.period_ns:
                self.missing += round(gap / self.period_ns) - 1
        if self._end == len(self._t):
            self._make_room()
        self._t[self._end] = t_ns
        self._y[self._end] = y_m
        self._end += 1
        self.received += 1
        return True

    def _make_room(self) -> None:
        n = len(self)
        if n * 2 > len(self._t):
            t = np.empty(2 * len(self._t), dtype=np.int64)
            y = np.empty(2 * len(self._y), dtype=np.float64)
        else:
            t, y = self._t, self._y
        t[:n] = self._t[self._start:self._end]
        y[:n] = self._y[self._start:self._end]
        self._t, self._y, self._start, self._end = t, y, 0, n

    def view(self, since_ns: Optional[int] = None) -> Tuple[np.ndarray, np.ndarray]:
        """Return (stamps [ns], positions [m]) of the samples at or after ``since_ns``."""
        t = self._t[self._start:self._end]
        i = 0 if since_ns is None else int(np.searchsorted(t, since_ns, side='left'))
        return t[i:], self._y[self._start + i:self._end]

    def count(self, begin_ns: int, end_ns: int) -> int:
        """Return the number of samples with ``begin_ns <= t < end_ns``."""
        t = self._t[self._start:self._end]
        return int(np.searchsorted(t, end_ns, side='left')
                   - np.searchsorted(t, begin_ns, side='left'))

    def mean_since(self, since_ns: int) -> float:
        """
        Return the mean position of the samples at or after ``since_ns``.

        :raises ValueError: when there is none.
        """
        _, y = self.view(since_ns)
        if not len(y):
            raise ValueError('no samples in the requested span')
        return float(np.mean(y))

    def discard_before(self, t_ns: int) -> None:
        """Forget the samples stamped before ``t_ns`` (the latest one is always kept)."""
        t = self._t[self._start:self._end]
        i = int(np.searchsorted(t, t_ns, side='left'))
        self._start += min(i, max(len(t) - 1, 0))

    def clear(self) -> None:
        """Forget every sample (the counters stay)."""
        self._start = self._end = 0
