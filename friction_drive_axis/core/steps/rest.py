"""
Jitter at rest: how much the carriage itself moves once a step has come to rest.

One definition for every controller, study and benchmark of the package (step metrics, IMC
studies, realtime runs): the RMS of the *true* carriage position about its least-squares
quadratic trend over the second half of the step's dwell, ``[step time + 0.5 dwell, next step
time)``. The quadratic trend takes out PID's slow pre-rolling creep, which is an error of the
position (it shows in the steady-state error and in ``accurate``), not jitter; what remains is
the motion a metrology user sees as noise of the carriage: the loop's response to the encoder
noise fed back (the IMC's price) and DAC limit cycles.

It is meant for the true position (a simulator knows it); on a measured signal the same number
includes the encoder noise.
"""

import math
from typing import Tuple

import numpy as np

#: the rest window starts this fraction of the dwell after the step
REST_START_FRACTION = 0.5
#: fewest samples a quadratic trend is fitted to
MIN_REST_SAMPLES = 8


def rest_window(step_time_s: float, next_step_s: float) -> Tuple[float, float]:
    """Return the rest window ``[step + 0.5 dwell, next step)`` of a step [s]."""
    return step_time_s + REST_START_FRACTION * (next_step_s - step_time_s), next_step_s


def rms_about_quadratic_trend(t_s: np.ndarray, x_m: np.ndarray) -> float:
    """
    Return the RMS of ``x`` about its least-squares quadratic fit in ``t`` (nan: too few).

    The fit is ``numpy.polynomial.Polynomial.fit`` (scaled domain, well conditioned for
    nanometres on a 0.1 m travel); non-finite samples are left out.
    """
    t_s = np.asarray(t_s, dtype=float)
    x_m = np.asarray(x_m, dtype=float)
    ok = np.isfinite(x_m)
    if np.count_nonzero(ok) < MIN_REST_SAMPLES:
        return math.nan
    t, x = t_s[ok], x_m[ok]
    x0 = float(x[0])  # fit the deviation: the absolute position carries no information
    trend = np.polynomial.Polynomial.fit(t, x - x0, 2)
    residual = (x - x0) - trend(t)
    return float(math.sqrt(np.mean(residual * residual)))


def jitter_at_rest_m(t_s: np.ndarray, x_m: np.ndarray, step_time_s: float,
                     next_step_s: float) -> float:
    """
    Return the jitter at rest of one step: RMS about the quadratic trend over its rest window.

    :param t_s: sample times [s], increasing.
    :param x_m: the true carriage position at those times [m].
    :param step_time_s: time of the step [s].
    :param next_step_s: time of the next step (the end of this step's dwell) [s].
    :returns: the RMS [m]; nan when the rest window holds fewer than
        :data:`MIN_REST_SAMPLES` samples.
    """
    begin, end = rest_window(step_time_s, next_step_s)
    eps = 1e-12
    t_s = np.asarray(t_s, dtype=float)
    i, j = np.searchsorted(t_s, [begin - eps, end - eps])
    return rms_about_quadratic_trend(t_s[i:j], np.asarray(x_m)[i:j])
