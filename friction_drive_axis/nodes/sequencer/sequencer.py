"""
The step sequencer's logic, ROS-free: requests, set-point timing and the life of a job.

Plans start from the current set-point; the :class:`~core.steps.report.StepReport` of every
finished step becomes a step event and a one-line reply. The job state and the actions handed
out are in :mod:`nodes.sequencer.jobs`, the step windows and their metrics in
:mod:`core.steps.windows`.

Time base: the stamps of the samples fed to :meth:`StepSequencer.on_sample` (the driver's
``joint_states``: sim time ``t_k = k * period`` in lockstep, the node clock in realtime), as
integer nanoseconds. Wall time is never used, so a lockstep run is exact however fast it goes.

Set-points: the first step of a job takes effect ``lead`` after the latest sample,
``lead = max(1, ceil(lead_s / period))`` periods, so it lands on a servo tick of the driver's
time base; each set-point is handed out for publishing when the latest sample reaches its
effective time minus ``lead``. A set-point the sequencer itself would hand out less than half a
lead ahead (its input stalled) is re-timed: it and every later step move to ``lead`` after the
latest sample, and the re-timing is counted.
"""

import math
from typing import Dict, List, Optional, Sequence, Tuple

from friction_drive_axis.core.config.sequencer import SequencerConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.control.reference import move_profile_ns
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
from friction_drive_axis.core.steps.report import format_length
from friction_drive_axis.core.steps.windows import HOLD_MEAN_S, lead_ns
from friction_drive_axis.errors import CommandRejectedError
from friction_drive_axis.nodes.sequencer.jobs import (Action, Job, JobFinished, JobStarted,
                                                      JobStep, SetpointCommand)
from friction_drive_axis.nodes.sequencer.meter import StepMeter
from friction_drive_axis.nodes.sequencer.samples import SampleBuffer
from friction_drive_axis.timebase import NS_PER_S

__all__ = ['Action', 'IDLE_KEEP_S', 'JobFinished', 'JobStarted', 'SetpointCommand',
           'StepSequencer']

#: samples kept while no job runs (at least: the next job's before window and hold position)
IDLE_KEEP_S = 0.25


class StepSequencer:
    """
    Plans, times and measures steps on the stream of joint_states samples.

    Not thread-safe: the node serialises calls with a lock. Every method that may publish
    returns the actions to carry out, in order (:class:`SetpointCommand`, :class:`StepReport`,
    :class:`JobFinished`).

    :param shared: servo period and travel limits.
    :param config: plan, lead, settle timeout and metrics settings.
    """

    def __init__(self, shared: SharedConfig, config: SequencerConfig) -> None:
        self.samples = SampleBuffer(shared.period_ns)
        self._job: Optional[Job] = None
        self._pending_config: Optional[Tuple[SharedConfig, SequencerConfig]] = None
        self.configure(shared, config)
        self.controller_mode = 'unknown'
        #: the driver's output state (None until known); requests are refused while False
        self.output_enabled: Optional[bool] = None
        self.retimed = 0
        self.cancelled = 0
        self.restarts = 0
        self._setpoint_m: Optional[float] = None
        self._next_step_id = 1
        self._next_plan_id = 1
        self._next_action_ns = 0
        self._trim_countdown = 0

    # -- configuration ---------------------------------------------------------------------
    def configure(self, shared: SharedConfig, config: SequencerConfig) -> None:
        """Take new settings; while a job runs they wait for its end (it keeps its own)."""
        if self._job is not None:
            self._pending_config = (shared, config)
            return
        self.shared = shared
        self.config = config
        period = shared.period_ns
        self.period_ns = period
        self.samples.period_ns = period
        self.lead_ns = lead_ns(config, period)
        self.min_lead_ns = max(period, self.lead_ns // 2)
        self.meter = StepMeter(self.samples, shared, config)

    @property
    def close_after_ns(self) -> int:
        """Return how long after a window end its metrics are final [ns]."""
        return self.meter.close_after_ns

    # -- state -----------------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        """Return whether a job is running."""
        return self._job is not None

    @property
    def now_ns(self) -> Optional[int]:
        """Return the stamp of the latest sample (None before the first)."""
        return self.samples.last_ns

    @property
    def setpoint_m(self) -> Optional[float]:
        """Return the last target handed out (None before the first)."""
        return self._setpoint_m

    def current_setpoint_m(self) -> float:
        """
        Return the set-point a new job starts from.

        :returns: the last target handed out; before any, the mean measured position over the
            last ``HOLD_MEAN_S`` (the controller holds the measured position until then).
        :raises CommandRejectedError: no sample has arrived yet.
        """
        if self._setpoint_m is not None:
            return self._setpoint_m
        now = self.samples.last_ns
        if now is None:
            raise CommandRejectedError('no joint_states received yet: is the driver running?')
        return self.samples.mean_since(now - round(HOLD_MEAN_S * NS_PER_S) + 1)

    def describe(self) -> str:
        """Return a short description of what runs ('idle' when nothing)."""
        return self._job.describe() if self._job is not None else 'idle'

    def status(self) -> Dict[str, str]:
        """Return counters and state for diagnostics (values as strings)."""
        s = self.samples
        return {'state': self.describe(), 'setpoint_m': repr(self._setpoint_m),
                'samples_received': str(s.received), 'samples_missing': str(s.missing),
                'samples_duplicate': str(s.duplicates), 'time_base_restarts': str(self.restarts),
                'setpoints_retimed': str(self.retimed), 'setpoints_cancelled': str(self.cancelled),
                'controller': self.controller_mode, 'output_enabled': str(self.output_enabled)}

    # -- requests --------------------------------------------------------------------------
    def start_run(self) -> Tuple[JobStarted, List[Action]]:
        """
        Start the configured plan from the current set-point.

        :raises CommandRejectedError: busy, no samples yet, a zero or non-finite step, a target
            outside the travel limits; nothing is handed out then.
        """
        start, now = self._check_idle()
        c = self.config
        sizes = step_sizes(c.pattern, c.step_size_m, c.steps, c.custom_steps_m)
        dwell_ticks = max(1, round(round(c.dwell_s * NS_PER_S) / self.period_ns))
        dwell_ns = dwell_ticks * self.period_ns
        plan = make_plan(sizes, dwell_ns / NS_PER_S, start, 0.0, self._limits())
        t0 = now + self.lead_ns
        job = self._new_job('run', start, [(p.size_m, p.target_m, t0 + k * dwell_ns)
                                           for k, p in enumerate(plan.steps)], dwell_ns)
        duration = (job.steps[-1].time_ns + dwell_ns - now) / NS_PER_S
        size = format_length(c.step_size_m) if c.pattern != 'custom' else 'custom sizes'
        message = (f'accepted: {len(sizes)} steps ({c.pattern}, {size}, dwell '
                   f'{dwell_ns / 1e6:g} ms), plan {job.plan_id}, ~{duration:.1f} s')
        return self._started(job, duration, message)

    def start_step(self, direction: int) -> Tuple[JobStarted, List[Action]]:
        """
        Start one step of ``step_size_m`` (``direction`` +1 or -1) from the current set-point.

        :raises CommandRejectedError: busy, no samples yet, a zero or non-finite step, a target
            outside the travel limits.
        """
        start, now = self._check_idle()
        size = step_sizes('custom', 0.0, 0, (math.copysign(self.config.step_size_m,
                                                           direction),))[0]
        target = make_plan((size,), 1.0, start, 0.0, self._limits()).steps[0].target_m
        return self._start_single('step', start, size, target, now)

    def start_move(self, target_m: float) -> Tuple[JobStarted, List[Action]]:
        """
        Move to the absolute ``target_m``: a step, or on the move profile when it is far.

        A move of at least ``move_profile_min_m`` (when > 0) approaches the target within
        ``move_max_velocity_m_s`` and ``move_max_acceleration_m_s2`` (the set-point carries the
        limits to the controller); its in-position timeout starts when the profile ends.

        :raises CommandRejectedError: busy, no samples yet, a non-finite target, one outside
            the travel limits, or one equal to the current set-point.
        """
        start, now = self._check_idle()
        lo, hi = self._limits()
        if not math.isfinite(target_m):
            raise CommandRejectedError(f'target must be finite, got {target_m!r}')
        if not lo <= target_m <= hi:
            raise CommandRejectedError(f'target {target_m!r} m is outside the travel limits '
                                       f'[{lo!r}, {hi!r}] m')
        size = target_m - start
        if size == 0.0:
            raise CommandRejectedError(f'already at the target {target_m!r} m')
        c = self.config
        limits = (0.0, 0.0)
        if c.move_profile_min_m > 0.0 and abs(size) >= c.move_profile_min_m:
            limits = (c.move_max_velocity_m_s, c.move_max_acceleration_m_s2)
        return self._start_single('move', start, size, float(target_m), now, limits)

    def set_output_enabled(self, enabled: bool) -> List[Action]:
        """
        Take the driver's output state; a job running when it goes off is aborted.

        On every change the controller restarts from the measured position (the carriage may
        have moved while the output was off, or the encoder was zeroed), so the next job starts
        from the measured position too, not from the last target handed out.
        """
        changed = enabled != self.output_enabled
        self.output_enabled = enabled
        actions = self.abort('the driver disabled its output') if not enabled else []
        if changed:
            self._setpoint_m = None
        return actions

    def abort(self, reason: str = 'aborted by request') -> List[Action]:
        """
        End the running job now.

        Steps not handed out yet are dropped. A set-point handed out but not yet in effect is
        cancelled (the held target is handed out again with the same stamp, which the
        controller applies after it) when it is at least half a lead ahead; otherwise it stands.
        The step in progress is reported with its window cut at the latest sample.

        :returns: the actions, ending with the job's :class:`JobFinished` (none when idle).
        """
        job = self._job
        if job is None:
            return []
        now = self.samples.last_ns
        actions: List[Action] = []
        held = job.start_m
        for k, step in enumerate(job.steps):
            if not step.published:
                break
            if step.time_ns <= now:
                held = step.target_m
                if k >= job.current:
                    end = job.window_end(k)
                    cut = end is None or end > now
                    report = self.meter.measure(job, k, now + self.period_ns if cut else end,
                                                self.controller_mode, aborted=cut)
                    job.reports.append(report)
                    actions.append(report)
            elif step.time_ns - now >= self.min_lead_ns:
                actions.append(SetpointCommand(step.time_ns, held, -1))
                self.cancelled += 1
            else:
                held = step.target_m
        self._setpoint_m = held
        actions.append(self._finish(job, False, f'{reason}: {job.describe()} stopped'))
        return actions

    # -- samples ---------------------------------------------------------------------------
    def on_sample(self, t_ns: int, y_m: float) -> List[Action]:
        """Take one joint_states sample (stamp [ns], position [m]); return what to do now."""
        accepted = self.samples.append(t_ns, y_m)
        actions: List[Action] = []
        if accepted is None:  # time went backwards: the driver restarted
            self.restarts += 1
            actions = self.abort('joint_states time went backwards (driver restarted?)')
            self._setpoint_m = None
            self.samples.clear()
            self.samples.append(t_ns, y_m)
        elif not accepted:
            return []
        self._trim_countdown -= 1
        if self._trim_countdown <= 0:
            self._trim()
        job = self._job
        if job is None or t_ns < self._next_action_ns:
            return actions
        actions += self._hand_out(job, t_ns)
        actions += self._close_windows(job, t_ns)
        if self._job is not None:
            self._schedule(self._job)
        return actions

    # -- internals -------------------------------------------------------------------------
    def _limits(self) -> Tuple[float, float]:
        return self.shared.position_min_m, self.shared.position_max_m

    def _check_idle(self) -> Tuple[float, int]:
        if self._job is not None:
            raise CommandRejectedError(f'busy: {self._job.describe()} is running; wait for it '
                                       'or call ~/abort')
        if self.output_enabled is False:
            raise CommandRejectedError("the driver's output is disabled: call the driver's "
                                       '~/enable (after ~/reset_fault if it faulted)')
        start = self.current_setpoint_m()
        return start, self.samples.last_ns

    def _new_job(self, kind: str, start: float, steps: Sequence[Tuple[float, float, int]],
                 dwell_ns: Optional[int]) -> Job:
        items = [JobStep(self._next_step_id + k, k, size, target, time_ns)
                 for k, (size, target, time_ns) in enumerate(steps)]
        return Job(self._next_plan_id, kind, start, items, dwell_ns)

    def _start_single(self, kind: str, start: float, size: float, target: float, now: int,
                      limits: Tuple[float, float] = (0.0, 0.0)
                      ) -> Tuple[JobStarted, List[Action]]:
        job = self._new_job(kind, start, [(size, target, now + self.lead_ns)], None)
        message = (f'accepted: {kind} of {format_length(size, True)} to '
                   f'{format_length(target)}, plan {job.plan_id}')
        if limits != (0.0, 0.0):
            step = job.steps[0]
            step.max_velocity_m_s, step.max_acceleration_m_s2 = limits
            job.profile_ns = move_profile_ns(size, limits, self.period_ns)
            message += (f' on the move profile ({limits[0]:g} m/s, {limits[1]:g} m/s^2, '
                        f'{job.profile_ns / NS_PER_S:.2f} s)')
        duration = (self.lead_ns + job.profile_ns + self.meter.timeout_ns) / NS_PER_S
        return self._started(job, duration, message)

    def _started(self, job: Job, duration: float, message: str
                 ) -> Tuple[JobStarted, List[Action]]:
        self._next_plan_id += 1
        self._next_step_id += len(job.steps)
        self._job = job
        job.next_check_ns = job.steps[0].time_ns
        actions = self._hand_out(job, self.samples.last_ns)
        self._schedule(job)
        return JobStarted(job.plan_id, job.kind, len(job.steps), job.steps[0].time_ns,
                          duration, message), actions

    def _hand_out(self, job: Job, now: int) -> List[Action]:
        out, retimed = job.hand_out(now, self.lead_ns, self.min_lead_ns)
        self.retimed += retimed
        if out:
            self._setpoint_m = out[-1].target_m
        return out

    def _close_windows(self, job: Job, now: int) -> List[Action]:
        out: List[Action] = []
        if job.dwell_ns is None:
            self.meter.check_in_position(job, now)
        while job.current < len(job.steps):
            k = job.current
            end = job.window_end(k)
            if end is None or now < end + self.close_after_ns:
                break
            report = self.meter.measure(job, k, end, self.controller_mode,
                                        timed_out=job.timed_out)
            job.reports.append(report)
            out.append(report)
            job.current += 1
        if job.current == len(job.steps):
            out.append(self._finish(job, *job.verdict()))
        return out

    def _schedule(self, job: Job) -> None:
        self._next_action_ns = job.next_action_ns(self.lead_ns, self.close_after_ns,
                                                  self.period_ns)

    def _finish(self, job: Job, success: bool, message: str) -> JobFinished:
        self._job = None
        self._next_action_ns = 0
        if self._pending_config is not None:
            self.configure(*self._pending_config)
            self._pending_config = None
        return JobFinished(job.plan_id, job.kind, success, message, tuple(job.reports))

    def _trim(self) -> None:
        self._trim_countdown = 1000
        now = self.samples.last_ns
        job = self._job
        history = self.meter.history_ns
        if job is None:
            keep = now - max(round(IDLE_KEEP_S * NS_PER_S), history + self.lead_ns)
        else:
            first = job.steps[max(job.current - 1, 0)]
            keep = first.time_ns - 2 * history - self.close_after_ns
        self.samples.discard_before(keep)
