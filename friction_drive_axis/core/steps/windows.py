"""
The timing rules of step windows: where a window ends, when set-points are handed out.

The step sequencer applies them live (``nodes.sequencer``) and the analysis of a recording
replays them (``analysis.setpoint_steps``), so both measure the same windows. Step windows, on
which the metrics are computed with :func:`core.steps.metrics.analyze_steps`:

* a plan step (``~/run``): ``[step time, next step time)``; the last one ends after its dwell;
* a single step (``~/step_forward``, ``~/step_reverse``, ``~/move_to``): the window ends when its
  steady-state part (the last ``steady_state_fraction``) starts after the step was confirmed
  in position and spans at least ``baseline_s``: ``L = max(t_confirmed / (1 - fraction),
  baseline_s / fraction)`` with ``t_confirmed = in_position_s + in_position_dwell_s``, rounded
  up to a tick, at most ``settle_timeout_s`` (then the step has *timed out*: it was never in
  position; a profiled ``~/move_to``: ``settle_timeout_s`` after its profile ends,
  ``core.control.reference.move_profile_ns``). The in-position check
  (:func:`~friction_drive_axis.core.steps.metrics.in_position_time_s`) runs every
  ``SETTLE_CHECK_S`` of sample time.

A step's metrics are those :func:`analyze_steps` gives for it over the whole recording with the
windows of its plan: it is called on the samples from the previous step's baseline on, with the
previous and the current window (``resolved`` and ``first_after_reversal`` depend on the
previous step only), once the samples reach the window end plus half the transient smoothing.
Sample times are ``ns_to_s(stamp_ns)``. An analysis of a recording that does the same (see
:func:`core.steps.report.windows_of`) gets the same numbers, bit for bit.
"""

import math

from friction_drive_axis.core.config.sequencer import MetricsConfig, SequencerConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.timebase import NS_PER_S

#: how often a single step is checked for being in position (sample time)
SETTLE_CHECK_S = 0.005
#: the current set-point before any was sent: the mean measured position over this span
HOLD_MEAN_S = 0.01


def lead_ns(config: SequencerConfig, period_ns: int) -> int:
    """Return how far ahead of its effective time a set-point is handed out (>= one period)."""
    return max(1, math.ceil(round(config.lead_s * NS_PER_S) / period_ns)) * period_ns


def close_after_ns(config: MetricsConfig, shared: SharedConfig) -> int:
    """Return how long after a window end its metrics are final: half the transient smoothing."""
    smoothing = round(config.transient_smoothing_s / shared.dt_s)
    return (smoothing // 2 + 1) * shared.period_ns


def in_position_window_end_ns(step_ns: int, in_position_s: float, config: MetricsConfig,
                              period_ns: int, timeout_ns: int) -> int:
    """
    Return the end of a single step's window once it is in position [ns].

    The window is long enough that its steady-state part (the last ``steady_state_fraction``)
    starts after the step was confirmed in position (``in_position_dwell_s`` after
    ``in_position_s``) and spans at least ``baseline_s``; it ends on a servo tick, at the latest
    at ``timeout_ns``.
    """
    f = config.steady_state_fraction
    confirmed = in_position_s + config.in_position_dwell_s
    length = max(confirmed / (1.0 - f) if f < 1.0 else confirmed, config.baseline_s / f)
    ticks = math.ceil(round(length * NS_PER_S) / period_ns)
    return min(step_ns + ticks * period_ns, timeout_ns)
