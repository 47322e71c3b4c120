"""
The step sequencer's step meter: when a single step is in position, and every step's metrics.

The window rules are :mod:`friction_drive_axis.core.steps.windows` (shared with the analysis of a
recording, which replays them); the metrics are :func:`core.steps.metrics.analyze_steps` on the
sequencer's samples, so a recording analyzed the same way gets the same numbers, bit for bit.
"""

from dataclasses import replace
import math
from typing import List

from friction_drive_axis.core.config.sequencer import SequencerConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.steps.metrics import (analyze_steps, in_position_time_s,
                                                    StepMetrics, StepWindow)
from friction_drive_axis.core.steps.report import StepReport
from friction_drive_axis.core.steps.windows import (close_after_ns, in_position_window_end_ns,
                                                    SETTLE_CHECK_S)
from friction_drive_axis.nodes.sequencer.jobs import Job
from friction_drive_axis.nodes.sequencer.samples import SampleBuffer
from friction_drive_axis.timebase import NS_PER_S, ns_to_s


class StepMeter:
    """
    Measure the steps of a job on the samples (see the module docstring).

    :param samples: the sequencer's samples (only read here).
    :param shared: servo period and encoder noise.
    :param config: settle timeout and metrics settings.
    """

    def __init__(self, samples: SampleBuffer, shared: SharedConfig,
                 config: SequencerConfig) -> None:
        period = shared.period_ns
        self.samples = samples
        self.period_ns = period
        self.metrics_config = config.metrics
        #: how long after a window end its metrics are final (half the transient smoothing)
        self.close_after_ns = close_after_ns(config.metrics, shared)
        #: how far before a plan's first step its metrics reach back (baseline, before window)
        self.history_ns = round(config.metrics.history_s * NS_PER_S)
        self.noise_std_m = shared.encoder.effective[0]
        #: longest single-step window (``settle_timeout_s`` rounded up to a tick)
        self.timeout_ns = math.ceil(round(config.settle_timeout_s * NS_PER_S) / period) * period

    def check_in_position(self, job: Job, now: int) -> None:
        """Set the window end of a single step once in position or timed out (throttled)."""
        step = job.steps[0]
        if job.end_ns is not None or now < job.next_check_ns or now <= step.time_ns:
            return
        job.next_check_ns = now + round(SETTLE_CHECK_S * NS_PER_S)
        timeout = step.time_ns + job.profile_ns + self.timeout_ns
        final = now - self.close_after_ns + self.period_ns  # last sample with final smoothing
        if final > step.time_ns:
            since = step.time_ns - self.close_after_ns - self.period_ns
            t_ns, y = self.samples.view(since)
            window = StepWindow(ns_to_s(step.time_ns), step.size_m, step.target_m,
                                ns_to_s(final + 1))
            t_ip = in_position_time_s(ns_to_s(t_ns), y, window, self.metrics_config,
                                      self.noise_std_m)
            if math.isfinite(t_ip):
                job.end_ns = in_position_window_end_ns(step.time_ns, t_ip, self.metrics_config,
                                                       self.period_ns, timeout)
                return
        if now >= timeout:
            job.end_ns = timeout
            job.timed_out = True

    def metrics(self, job: Job, k: int, end_ns: int) -> StepMetrics:
        """Return the metrics of step ``k`` with its window ending at ``end_ns``."""
        first = job.steps[max(k - 1, 0)]
        since = first.time_ns - self.history_ns - self.close_after_ns - self.period_ns
        t_ns, y = self.samples.view(since)
        metrics = analyze_steps(ns_to_s(t_ns), y, _windows(job, k, end_ns),
                                self.metrics_config, self.noise_std_m)[-1]
        return replace(metrics, index=k)

    def measure(self, job: Job, k: int, end_ns: int, controller: str, timed_out: bool = False,
                aborted: bool = False) -> StepReport:
        """Return the report of step ``k`` with its window ending at ``end_ns``."""
        step = job.steps[k]
        metrics = self.metrics(job, k, end_ns)
        received = self.samples.count(step.time_ns, end_ns)
        expected = -(-(end_ns - step.time_ns) // self.period_ns)
        return StepReport(step.step_id, job.plan_id, job.kind, step.size_m, step.target_m,
                          step.time_ns, end_ns, metrics, received, max(0, expected - received),
                          timed_out, aborted, controller)


def _windows(job: Job, k: int, end_ns: int) -> List[StepWindow]:
    """Return the windows of step ``k`` and of the step before it, if any."""
    out = []
    if k > 0:
        p = job.steps[k - 1]
        out.append(StepWindow(ns_to_s(p.time_ns), p.size_m, p.target_m,
                              ns_to_s(job.steps[k].time_ns)))
    s = job.steps[k]
    out.append(StepWindow(ns_to_s(s.time_ns), s.size_m, s.target_m, ns_to_s(end_ns)))
    return out
