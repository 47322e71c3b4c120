"""
The time bases of a recording: where the driver's stamps restart, and which samples hold a stamp.

A driver that restarts (or a lockstep run started again) begins its stamps at 0 again, so the
recorded ``joint_states`` (in receive order) fall into segments, each with its own time base.
Steps, from step events or from set-points, are found and measured within one segment.
"""

from typing import List, Optional, Sequence, Tuple

from friction_drive_axis.analysis.recorded import RecordedRun
from friction_drive_axis.timebase import ns_to_s
import numpy as np


def segments(stamp_ns: np.ndarray) -> List[Tuple[int, int]]:
    """Split samples (receive order) into time bases: a new one where the stamp goes back."""
    if len(stamp_ns) == 0:
        return []
    cuts = np.flatnonzero(np.diff(stamp_ns) < 0) + 1
    bounds = [0, *cuts.tolist(), len(stamp_ns)]
    return list(zip(bounds[:-1], bounds[1:]))


class Signals:
    """
    One time base of the recording: stamps, times and positions, duplicates dropped.

    ``x_true_m`` is the carriage's true position at the same stamps when the bag holds the
    simulated backend's true state for this time base (nan where a sample is missing), else
    None.
    """

    def __init__(self, run: RecordedRun, begin: int, end: int) -> None:
        stamp = run.joint_states.stamp_ns[begin:end]
        y = run.joint_states.values[begin:end, 0]
        keep = np.concatenate(([True], np.diff(stamp) > 0)) if len(stamp) else stamp > 0
        self.stamp_ns = stamp[keep]
        self.t_s = ns_to_s(self.stamp_ns)
        self.y_m = y[keep]
        self.log_ns = run.joint_states.log_ns[begin:end][keep]
        self.x_true_m = _true_position(run, self.stamp_ns, self.log_ns)

    def contains(self, t_ns: int) -> bool:
        """Return True when ``t_ns`` lies within this time base's samples."""
        return len(self.stamp_ns) > 0 and self.stamp_ns[0] <= t_ns <= self.stamp_ns[-1]

    def mean_between(self, begin_ns: int, end_ns: int) -> Optional[float]:
        """Return the mean position of the samples stamped begin..end (None: no sample)."""
        i, j = np.searchsorted(self.stamp_ns, [begin_ns, end_ns + 1])
        return float(np.mean(self.y_m[i:j])) if j > i else None


def _true_position(run: RecordedRun, stamp_ns: np.ndarray, log_ns: np.ndarray
                   ) -> Optional[np.ndarray]:
    """Return the true position at each stamp of one time base (None: none recorded)."""
    truth = run.true_state
    if len(truth) == 0 or len(stamp_ns) == 0:
        return None
    for b, e in segments(truth.stamp_ns):  # the true state's own time bases
        ts, tl = truth.stamp_ns[b:e], truth.log_ns[b:e]
        # the same time base: its samples were received while this one's were
        if not (ts[0] <= stamp_ns[-1] and ts[-1] >= stamp_ns[0]
                and tl[0] <= log_ns[-1] and tl[-1] >= log_ns[0]):
            continue
        keep = np.concatenate(([True], np.diff(ts) > 0))
        ts, xs = ts[keep], truth.values[b:e, 0][keep]
        i = np.clip(np.searchsorted(ts, stamp_ns), 0, len(ts) - 1)
        return np.where(ts[i] == stamp_ns, xs[i], np.nan)
    return None


def segment_of(signals: Sequence[Signals], t_ns: int, log_ns: int) -> Optional[int]:
    """Return the time base of a stamp: the latest started before ``log_ns`` that holds it."""
    candidates = [k for k, s in enumerate(signals) if s.contains(t_ns)]
    if not candidates:
        return None
    started = [k for k in candidates if signals[k].log_ns[0] <= log_ns]
    return (started or candidates)[-1]
