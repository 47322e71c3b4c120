"""
The step sequencer's jobs: the state of an accepted request and the actions it hands out.

A job is one ``run`` (the configured plan), ``step`` or ``move`` (a single step): its steps
with their set-point times and whether each was handed out, the first step whose window is
still open and the reports of the steps measured so far. The sequencer returns the actions to
carry out in order: a :class:`SetpointCommand` to publish, a
:class:`~core.steps.report.StepReport` for every finished step and the :class:`JobFinished` of
the job.
"""

from dataclasses import dataclass, field
import math
from typing import List, Optional, Tuple, Union

from friction_drive_axis.core.steps.metrics import timed
from friction_drive_axis.core.steps.report import (format_length, format_ms, format_step_reply,
                                                   StepReport)
import numpy as np


@dataclass(frozen=True)
class SetpointCommand:
    """A set-point to publish now: ``target_m`` takes effect at ``time_ns``."""

    time_ns: int
    target_m: float
    step_id: int  #: the step it starts, -1 for a cancellation (holds the previous target)
    max_velocity_m_s: float = 0.0      #: with the next: the move's profile (0, 0: a step)
    max_acceleration_m_s2: float = 0.0


@dataclass(frozen=True)
class JobStarted:
    """An accepted request: what will run."""

    plan_id: int
    kind: str
    steps: int
    first_stamp_ns: int
    duration_s: float  #: axis time from now to the end of the last window (single: at most)
    message: str


@dataclass(frozen=True)
class JobFinished:
    """A job that ended: its reports and the one-line result."""

    plan_id: int
    kind: str
    success: bool
    message: str
    reports: Tuple[StepReport, ...]


Action = Union[SetpointCommand, StepReport, JobFinished]


@dataclass
class JobStep:
    """One step of a job: its size, target and set-point time, and whether it was handed out."""

    step_id: int
    index: int
    size_m: float
    target_m: float
    time_ns: int
    published: bool = False
    max_velocity_m_s: float = 0.0      #: with the next: the move's profile (0, 0: a step)
    max_acceleration_m_s2: float = 0.0


@dataclass
class Job:
    """A running job: its steps, how far it got and the reports so far."""

    plan_id: int
    kind: str
    start_m: float
    steps: List[JobStep]
    dwell_ns: Optional[int]   # None: a single step whose window ends when it has settled
    current: int = 0          # first step whose window is still open
    end_ns: Optional[int] = None   # window end of a single step, once known
    timed_out: bool = False
    next_check_ns: int = 0
    reports: List[StepReport] = field(default_factory=list)
    profile_ns: int = 0       # a profiled move: how long its profile runs (adds to the timeout)

    def window_end(self, k: int) -> Optional[int]:
        """Return the window end of step ``k`` (None: a single step not settled yet)."""
        if self.dwell_ns is None:
            return self.end_ns
        if k + 1 < len(self.steps):
            return self.steps[k + 1].time_ns
        return self.steps[k].time_ns + self.dwell_ns

    def describe(self) -> str:
        """Return a short description: plan, kind and progress or step size."""
        if self.kind == 'run':
            return f'plan {self.plan_id} (run, step {self.current + 1} of {len(self.steps)})'
        return f'plan {self.plan_id} ({self.kind} of {format_length(self.steps[0].size_m, True)})'

    def hand_out(self, now: int, lead_ns: int, min_lead_ns: int
                 ) -> Tuple[List[SetpointCommand], int]:
        """
        Mark the set-points due at the latest sample ``now`` as handed out.

        A set-point is due ``lead_ns`` before it takes effect; one due less than
        ``min_lead_ns`` ahead is re-timed, with every later step, to ``lead_ns`` after ``now``.

        :returns: the set-points to publish, in order, and how many re-timings there were.
        """
        out: List[SetpointCommand] = []
        retimed = 0
        for k, step in enumerate(self.steps):
            if step.published:
                continue
            if now < step.time_ns - lead_ns:
                break
            if step.time_ns - now < min_lead_ns:
                shift = now + lead_ns - step.time_ns
                for later in self.steps[k:]:
                    later.time_ns += shift
                retimed += 1
            step.published = True
            out.append(SetpointCommand(step.time_ns, step.target_m, step.step_id,
                                       step.max_velocity_m_s, step.max_acceleration_m_s2))
        return out, retimed

    def next_action_ns(self, lead_ns: int, close_after_ns: int, period_ns: int) -> int:
        """Return the stamp of the next sample that can change anything (0: the next one)."""
        times = [s.time_ns - lead_ns for s in self.steps if not s.published][:1]
        if self.current < len(self.steps):
            end = self.window_end(self.current)
            if end is not None:
                times.append(end + close_after_ns)
            else:
                times.append(max(self.next_check_ns, self.steps[0].time_ns + period_ns))
        return min(times) if times else 0

    def verdict(self) -> Tuple[bool, str]:
        """
        Return the success and the one-line result of a job whose steps were all measured.

        A single step succeeds when it was in position (without timing out) and resolved, a
        plan when every step was resolved.
        """
        reports = self.reports
        if self.kind != 'run':
            report = reports[0]
            return report.ok, format_step_reply(report)
        resolved = sum(r.metrics.resolved for r in reports)
        significant = sum(r.metrics.significant for r in reports)
        accurate = sum(r.metrics.accurate for r in reports)
        settled = sum(math.isfinite(r.metrics.settling_time_s) for r in reports)
        t90 = [r.metrics.t90_s for r in reports
               if timed(r.metrics) and math.isfinite(r.metrics.t90_s)]
        median = format_ms(float(np.median(t90))) if t90 else 'n/a'
        return resolved == len(reports), (
            f'plan {self.plan_id} done: {len(reports)} steps, {resolved} resolved '
            f'({significant} significant, {accurate} accurate), {settled} settled, median t90 '
            f'{median}')
