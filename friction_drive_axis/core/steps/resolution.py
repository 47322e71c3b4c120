"""
Whether a step was resolved: a statistical test of the move, and its accuracy.

A step of size ``s`` moves the mean measured position from the window before it (the previous
step's steady state, or the pre-step baseline for the first step of a plan) to its own steady
state. Two questions, answered separately and both required for ``resolved``:

* **significant** -- is the shift real? Welch's t-test of the two window means
  (``scipy.stats.ttest_ind_from_stats``), one-sided in the step's direction, at the level
  ``alpha`` (``metrics.significance_alpha``, 0.01). Consecutive samples are not independent
  once the carriage's own motion (the loop's response to the noise it feeds back, a slow
  wander) adds to the encoder noise, so the standard error of a window mean comes from *batch
  means*: the window is cut into ``metrics.significance_batches`` (5) consecutive batches of at
  least ``metrics.significance_batch_min_s`` (30 ms; a shorter window gets fewer, at least 2),
  and the spread of their means gives the standard error (``std(batch means) /
  sqrt(batches)``, with ``batches - 1`` degrees of freedom): the window's effective sample
  count is ``s^2 / SE^2`` for samples of deviation ``s``. An AR(1) correction from the lag-1
  autocorrelation was tried first: with the 1 nm encoder the carriage wanders over tens of
  milliseconds, and it let 13 % of the zero-size steps of PID + IMC at rest pass at alpha =
  0.01; batch means of 30 ms or more hold it near 1 % (``test_core_headline.py``; 3 % with
  20 ms batches). Their limit: a correlation time that is not short against a batch still
  leaks, e.g. 2.5 % for a synthetic AR(1) wander of 1.9 nm with a 5 ms time constant on top
  of the 16 nm encoder's noise (``test_core_metrics.py``), 6 % with 25 ms; 8 batches give 5 %
  more power but leak more (4.5 % and 9.5 % there);
* **accurate** -- did it go where it was sent? ``|achieved - commanded| <= max(fraction x |s|,
  k x SE)``: the steady-state mean against the step's target (the commanded position), with
  ``fraction`` = ``metrics.accuracy_fraction`` (10 %) of the step and ``k`` standard errors of
  the step's window mean (``metrics.accuracy_standard_errors``, 3). PID's slow pre-rolling
  creep shows here, step after step (a staircase that lags its targets by a constant
  shortfall moves by full steps after the first, yet never arrives), and a step that started
  while the axis was still moving (a plan right after a controller switch) is judged by where
  it ended.

The *floor* is the smallest step the test detects half of the time on white encoder noise of
``sigma`` with windows of ``n_before`` and ``n_after`` samples: ``t_(1-alpha) sigma sqrt(1/n_b
+ 1/n_a)``; a step of twice the floor is detected with probability ~0.99. On the real axis the
carriage's own motion adds to the encoder noise, so the floor measured in a run (from its
standard errors) is what a user can expect; the configured one is its lower bound.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy import stats  # type: ignore[import-untyped]


@dataclass(frozen=True)
class WindowMean:
    """The mean of one window and its batch-means standard error (SI units)."""

    mean: float
    samples: int
    batches: int
    standard_error: float  #: std(batch means, ddof 1) / sqrt(batches); nan below 2 batches

    @property
    def batch_std(self) -> float:
        """Return the standard deviation of the batch means (what the t-test is given)."""
        return self.standard_error * math.sqrt(self.batches)


def window_mean(x: np.ndarray, batches: int, min_batch_samples: int = 1) -> WindowMean:
    """
    Return the mean of a window and its standard error from its batch means.

    The window is cut into ``batches`` consecutive batches of (nearly) equal size
    (``numpy.array_split``), fewer when a batch would hold less than ``min_batch_samples``, and
    never fewer than 2 (while the window holds 2 samples); fewer than 2 batches give a nan
    standard error.
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n == 0:
        return WindowMean(math.nan, 0, 0, math.nan)
    b = batch_count(n, batches, min_batch_samples)
    if b < 2:
        return WindowMean(float(np.mean(x)), n, max(b, 1), math.nan)
    means = np.array([float(np.mean(part)) for part in np.array_split(x, b)])
    return WindowMean(float(np.mean(x)), n, b, float(np.std(means, ddof=1)) / math.sqrt(b))


def batch_count(samples: int, batches: int, min_batch_samples: int) -> int:
    """Return the batches :func:`window_mean` cuts a window of ``samples`` into."""
    return max(min(batches, samples // max(min_batch_samples, 1)), min(2, samples // 2))


@dataclass(frozen=True)
class ShiftTest:
    """The move between two windows: shift, its standard error, the test's p-value."""

    shift_m: float
    standard_error_m: float
    p_value: float
    significant: bool


def shift_test(before: WindowMean, after: WindowMean, direction: int,
               alpha: float) -> ShiftTest:
    """
    Test whether the mean moved from ``before`` to ``after`` in ``direction`` (+1 or -1).

    Welch's t-test of the batch means of the two windows, one-sided, significant when
    ``p < alpha``. A window without a standard error gives nan and not significant.
    """
    shift = after.mean - before.mean
    if not (math.isfinite(before.standard_error) and math.isfinite(after.standard_error)):
        return ShiftTest(shift, math.nan, math.nan, False)
    se = math.hypot(before.standard_error, after.standard_error)
    if se == 0.0:  # noise-free: any shift in the direction is real
        moved = shift * direction > 0.0
        return ShiftTest(shift, 0.0, 0.0 if moved else 1.0, moved)
    result = stats.ttest_ind_from_stats(
        after.mean * direction, after.batch_std, after.batches, before.mean * direction,
        before.batch_std, before.batches, equal_var=False, alternative='greater')
    p = float(result.pvalue)
    return ShiftTest(shift, se, p, p < alpha)


def accuracy_tolerance_m(size_m: float, after: WindowMean, fraction: float,
                         standard_errors: float) -> float:
    """Return the tolerance of ``accurate``: ``max(fraction |size|, k SE(after))``."""
    se = after.standard_error
    return max(fraction * abs(size_m), standard_errors * se if math.isfinite(se) else 0.0)


def critical_value(alpha: float, batches_before: int, batches_after: int) -> float:
    """
    Return the one-sided critical t of the test for two windows of these batch counts.

    ``t_(1-alpha)`` with the Welch degrees of freedom of equally noisy windows; nan below 2
    batches.
    """
    if batches_before < 2 or batches_after < 2:
        return math.nan
    a, b = 1.0 / batches_before, 1.0 / batches_after
    dof = (a + b) ** 2 / (a * a / (batches_before - 1) + b * b / (batches_after - 1))
    return float(stats.t.ppf(1.0 - alpha, dof))


def resolution_floor_m(noise_std_m: float, n_before: int, n_after: int, alpha: float,
                       batches: int, min_batch_samples: int = 1) -> float:
    """
    Return the smallest step the test detects half of the time on white noise [m].

    ``t_(1-alpha, dof) sigma sqrt(1/n_before + 1/n_after)`` (:func:`critical_value` of the
    windows' batch counts, :func:`batch_count`); nan for windows of fewer than 4 samples.
    """
    crit = critical_value(alpha, batch_count(n_before, batches, min_batch_samples),
                          batch_count(n_after, batches, min_batch_samples))
    if not math.isfinite(crit):
        return math.nan
    return crit * noise_std_m * math.sqrt(1.0 / n_before + 1.0 / n_after)


def steady_state_samples(dwell_s: float, fraction: float, dt_s: float) -> int:
    """Return the samples of the steady-state window of a step of ``dwell_s`` [s]."""
    return max(0, math.ceil(round(fraction * dwell_s / dt_s, 9)))


@dataclass(frozen=True)
class Floor:
    """The resolution floor between two steady states of a dwell: configured and measured."""

    configured_m: float   #: from the encoder noise alone (white)
    critical_t: float     #: the test's critical value for these windows
    window_samples: int   #: samples of each steady-state window
    alpha: float

    def measured_m(self, shift_se_m: float) -> float:
        """Return the floor a measured standard error of the shift implies [m]."""
        return self.critical_t * shift_se_m


def resolution_floor(noise_std_m: float, dwell_s: float, dt_s: float, fraction: float,
                     alpha: float, batches: int, min_batch_samples: int) -> Floor:
    """Return the floor of a step between two steady-state windows of ``dwell_s``."""
    n = steady_state_samples(dwell_s, fraction, dt_s)
    b = batch_count(n, batches, min_batch_samples)
    return Floor(resolution_floor_m(noise_std_m, n, n, alpha, batches, min_batch_samples),
                 critical_value(alpha, b, b), n, alpha)
