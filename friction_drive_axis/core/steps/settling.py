"""
When a step settled, by the conventional rule, and when it was in position, by the vendors'.

* **Settling time** (python-control's ``step_info``): the time of the first sample after the
  *last* one outside the band ``|e| >= band``; nan, with its reason, when the band is not
  narrower than half the step (:data:`BAND_TOO_WIDE`: a band that wide cannot tell a settled
  step from one that never moved) or when the last sample of the window is still outside
  (:data:`NOT_SETTLED`). Two signals, two bands: the measured position after the transient
  smoothing in ``max(10 % of the step, 3 sigma_enc / sqrt(n_avg))`` (``n_avg`` samples in the
  smoothing window), and the true position in ``max(10 % of the step, true_settle_window_m)``.
* **In position**: the first time from which the smoothed measured position stays within the
  in-position window of the target for ``in_position_dwell_s`` -- an absolute window on top of
  the relative settling band: ``min(settling band, in_position_window_m)``, the window's default
  being the band's noise floor ``3 sigma_enc / sqrt(n_avg)``. This is what a single step waits
  for (the step services reply success only in position); it is a first entry, named for what
  it is, and never reported as the settling time.
"""

import math
from typing import Tuple

import numpy as np

#: the settling band is not narrower than half the step
BAND_TOO_WIDE = 'band not narrower than half the step'
#: the position is outside the band at the end of the window
NOT_SETTLED = 'not settled inside the window'


def settling_band_m(size_m: float, floor_m: float) -> float:
    """Return the settling half-band ``max(10 % of |size|, floor)`` [m]."""
    return max(0.1 * abs(size_m), floor_m)


def last_exit_settling(t: np.ndarray, err: np.ndarray, band_m: float,
                       size_m: float) -> Tuple[float, str]:
    """
    Return ``(settling time, reason)`` by the last-exit rule (``control.step_info``).

    :param t: sample times since the step [s].
    :param err: position minus target at those times [m].
    :param band_m: half-width of the band [m].
    :param size_m: the commanded step (the band must be narrower than half of it).
    :returns: the time of the first sample after the last one with ``|err| >= band`` (the
        first sample when none is outside) and ``''``; or nan and the reason.
    """
    if not band_m < 0.5 * abs(size_m):
        return math.nan, BAND_TOO_WIDE
    if len(t) == 0:
        return math.nan, NOT_SETTLED
    outside = np.flatnonzero(np.abs(err) >= band_m)
    first_inside = int(outside[-1]) + 1 if outside.size else 0
    if first_inside >= len(t):
        return math.nan, NOT_SETTLED
    return float(t[first_inside]), ''


def first_entry_held(t: np.ndarray, err: np.ndarray, window_m: float, dwell_s: float) -> float:
    """
    Return the first time from which ``|err| <= window`` holds for ``dwell_s`` (nan: never).

    :param t: sample times [s], increasing.
    :param err: position minus target [m].
    """
    n = len(t)
    outside = np.flatnonzero(np.abs(err) > window_m)
    # candidate starts: the first sample, and every sample right after an outside one
    starts = np.concatenate(([0], outside + 1))
    ends = np.concatenate((outside, [n]))  # first outside sample at or after each start
    for s, e in zip(starts.tolist(), ends.tolist()):
        if s < n and e > s and t[e - 1] - t[s] >= dwell_s - 1e-12:
            return float(t[s])
    return math.nan
