"""
The controller node's sample handling, ROS-free: one answer per joint_states sample.

Wraps the core :class:`~friction_drive_axis.core.control.controller.AxisController` and
:class:`~friction_drive_axis.core.control.setpoints.SetpointSchedule` and adds what a loop over
topics needs, in the order the offline ``simulate`` uses, so a lockstep ROS run is exact:

* samples are keyed by stamp: the first one resets the core at the measured position and
  drops set-points stamped before it (the transient-local history a restarted controller
  receives again: applying it would pull the axis back to an old target); a
  repeated stamp (the driver re-published a state) is answered again with the same command
  without updating the core twice; an older stamp than the last answered means the driver's
  time base changed (a restarted driver counts from 0 again): the loop starts over at that
  sample as at the first one (reference := measured position, set-point queue dropped,
  counted in ``timebase_resets``) instead of dropping every sample of the new driver;
* until the driver's ``enabled`` state is known, samples are buffered (tick 0 is computed with
  the right state); while the driver reports *disabled* the answer is a zero force and the core
  is re-initialised at the measured position every sample; on the change to *enabled* it is
  reset there once more (bumpless: the reference is the measured position);
* parameter changes, ``~/reset``, ``~/set_imc`` and ``~/excite`` are queued and applied at the
  next sample boundary, never in the middle of an update; a change of the proportional gain
  hands its step over to the integrator (:func:`.live_gains.bumpless_gains`); an excitation is
  refused (with the reason) while the output is off, feedback is stale, set-points are pending
  or the reference moves (:meth:`request_excitation`);
* a following error (reference - position) beyond ``following_error_max_m`` latches a fault:
  output zero (the core held at the measured position) until ``~/reset`` or the driver's
  next enable change;
* stale feedback (no sample for ``stale_timeout_s`` of wall time, :meth:`check_stale`) freezes
  the loop; when samples resume the core is reset at the measured position, keeping the held
  force (no jump). In lockstep a resume with the very next stamp means sim time did not run
  meanwhile (the driver waited), so nothing is reset and the run stays exact;
* set-points are scoped to an enable period (:mod:`.setpoint_scope`): one that is late
  (stamped at or before the last computed sample), beyond ``setpoint_horizon_s``, or sent
  while the driver is disabled is refused with the reason (counted, reported, never latched),
  and every change of the driver's enable state drops the queue.

Whenever the core is re-initialised at the measured position, the target in effect is dropped
(the reference becomes the measured position); set-points stamped in the future stay queued
until the enable state changes.
"""

from collections import Counter, deque
from typing import Callable, Deque, Optional, Sequence, Tuple

from friction_drive_axis.core.config.controller import ControllerConfig, transport_delay_samples
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.control.controller import AxisController
from friction_drive_axis.core.control.setpoints import SetpointSchedule
from friction_drive_axis.interface import CONTROLLER_STATE_FIELDS
from friction_drive_axis.nodes.controller.live_gains import bumpless_gains
from friction_drive_axis.nodes.controller.setpoint_scope import Refusal, refusal, SetpointScope
from friction_drive_axis.timebase import s_to_ns

#: samples kept while waiting for the driver's enable state
DEFER_CAPACITY = 1000
#: index of output_n in the controller_state values (applied_n follows it)
_OUTPUT = CONTROLLER_STATE_FIELDS.index('output_n')

Answer = Callable[[int, float, Sequence[float]], None]


class ControlLoop:
    """
    Answer every state sample with one force command.

    :param shared: servo rate, clock mode, DAC.
    :param config: the controller section.
    :param answer: called with ``(stamp_ns, force_n, state_values)`` once per sample;
        ``state_values`` follow ``STATE_FIELDS`` (empty while :attr:`record_state` is False).
    """

    def __init__(self, shared: SharedConfig, config: ControllerConfig, answer: Answer) -> None:
        self.shared = shared
        self.config = config
        self.lockstep = shared.clock_mode == 'lockstep'
        self.period_ns = shared.period_ns
        self.ctrl = AxisController(shared, config)
        self.schedule = SetpointSchedule()
        self._answer = answer
        self.counters: Counter = Counter()
        #: the driver's enable state (None until received)
        self.driver_enabled: Optional[bool] = None
        self.stale = False
        self.last_sample_s: Optional[float] = None
        self.last_stamp_ns: Optional[int] = None
        self.first_stamp_ns: Optional[int] = None
        self.last_late_ns: Optional[int] = None
        self.scope = SetpointScope()
        #: the driver's ~/set_zero offset (joint_states LOOP_STATUS velocity) [m]
        self.zero_offset_m = 0.0
        #: the following-error fault latched (None: none): output zero until cleared
        self.fault: Optional[str] = None
        self._last_force = 0.0
        self._last_values: Tuple[float, ...] = ()
        #: build the controller_state values (only when someone subscribes to them)
        self.record_state = True
        self._acting = False  # the last computed sample was enabled
        self._deferred: Deque[Tuple[int, float, Optional[float]]] = deque()
        self._pending_config: Optional[ControllerConfig] = None
        self._pending_imc: Optional[bool] = None
        self._pending_reset = False
        self._pending_excite: Optional[bool] = None

    # -- inputs --------------------------------------------------------------------------------
    def on_enabled(self, enabled: bool) -> None:
        """
        Take the driver's enable state; answer the samples buffered until it was known.

        A change of the state (estop, fault, disable, enable) drops the set-point queue.
        """
        if self.driver_enabled is not None and enabled != self.driver_enabled:
            self.counters['scope_dropped'] += self.schedule.pending
            self.schedule.clear()
            self.fault = None  # a new enable period
        self.driver_enabled = enabled
        while self._deferred:
            self._compute(*self._deferred.popleft())

    def on_sample(self, stamp_ns: int, y: float, now_s: float,
                  acted_n: Optional[float] = None, force_limit_n: Optional[float] = None
                  ) -> None:
        """
        Take one joint_states sample at wall time ``now_s``.

        :param stamp_ns: the sample's stamp [ns].
        :param y: measured position [m].
        :param acted_n: the force the driver applied over the period ending at this sample
            (joint_states effort) [N]; the IMC model uses it (``imc.model_input: applied``).
        :param force_limit_n: the driver's live force limit (joint_states ``LOOP_STATUS``
            effort) [N]: the output clamp follows it, so the integrator cannot wind up against
            a clamp it does not see (None: the DAC's full scale).
        """
        self.last_sample_s = now_s
        if force_limit_n is not None:
            self.set_force_limit(force_limit_n)
        if self.driver_enabled is None:
            if len(self._deferred) >= DEFER_CAPACITY:
                self._deferred.popleft()
                self.counters['deferred_dropped'] += 1
            self._deferred.append((stamp_ns, y, acted_n))
            self.counters['deferred'] += 1
            return
        self._compute(stamp_ns, y, acted_n)

    def on_setpoint(self, stamp_ns: int, target_m: float, max_velocity_m_s: float = 0.0,
                    max_acceleration_m_s2: float = 0.0) -> Optional[str]:
        """
        Queue a target effective at ``stamp_ns``; return why it was refused (None: queued).

        Move limits (velocity, acceleration) other than 0 make the reference approach the
        target on that profile (a ``~/move_to`` of the sequencer); 0, 0: a step.

        A set-point stamped before the first sample this controller computed is history (what
        a transient-local publisher hands a restarted controller): dropped and counted.
        """
        if self.first_stamp_ns is not None and stamp_ns < self.first_stamp_ns:
            self.counters['history_dropped'] += 1
            return None
        why = refusal(stamp_ns, self.last_stamp_ns, s_to_ns(self.config.setpoint_horizon_s),
                      self.driver_enabled, self.schedule.pending)
        lo = self.shared.position_min_m - self.zero_offset_m  # machine -> joint_states
        hi = self.shared.position_max_m - self.zero_offset_m
        if why is None and not lo <= target_m <= hi:
            why = Refusal('travel_setpoints', f'target {target_m!r} m outside the travel '
                          f'limits [{lo!r}, {hi!r}] m (machine limits minus the zero offset '
                          f'{self.zero_offset_m!r} m)')
        if why is not None:
            self.counters[why.counter] += 1
            self.scope.refused(why)
            if why.counter == 'late_setpoints':
                self.last_late_ns = stamp_ns
            return why.reason
        self.schedule.push(stamp_ns, target_m, max_velocity_m_s, max_acceleration_m_s2)
        self.counters['setpoints'] += 1
        return None

    def set_force_limit(self, force_limit_n: float) -> None:
        """Clamp the output to ``force_limit_n`` (at most the DAC's full scale) from now on."""
        full = self.ctrl.dac.force_max_n
        limit = min(force_limit_n, full) if force_limit_n >= 0.0 else full
        if limit != self.ctrl.pid.output_limit_n:
            self.ctrl.set_force_limit(limit)
            self.counters['force_limit_changes'] += 1

    def check_stale(self, now_s: float) -> bool:
        """Freeze when no sample came for ``stale_timeout_s``; True when stale."""
        if (not self.stale and self.last_sample_s is not None
                and now_s - self.last_sample_s > self.config.stale_timeout_s):
            self.stale = True
            self.counters['stale_events'] += 1
        return self.stale

    # -- commands queued for the next sample boundary -----------------------------------------
    def reconfigure(self, config: ControllerConfig) -> None:
        """Apply a validated controller section at the next sample."""
        self._pending_config = config

    def set_imc(self, enabled: bool) -> None:
        """Engage or disengage the IMC at the next sample (bumpless, in the core)."""
        self._pending_imc = enabled

    def request_reset(self) -> None:
        """Bumpless reset at the next sample: reference := measured position, queue cleared."""
        self._pending_reset = True

    def excitation_refusal(self) -> str:
        """Return why an excitation cannot start now ('' when it can)."""
        if self.driver_enabled is None:
            return "the output is off: the driver's state is not known yet"
        if not self.driver_enabled:
            return 'the output is off (the driver is disabled)'
        if self.stale:
            return 'stale feedback: no joint_states'
        if self.schedule.pending:
            return (f'the reference is moving: {self.schedule.pending} set-point(s) pending '
                    '(a step is running)')
        return self.ctrl.excitation_refusal()

    def request_excitation(self, start: bool) -> str:
        """
        Start (or fade out) the configured excitation at the next sample.

        :returns: '' when queued, else why a start is refused (nothing is queued then).
        """
        if start:
            reason = self.excitation_refusal()
            if reason:
                self.counters['excitations_refused'] += 1
                return reason
        self._pending_excite = start
        return ''

    # -- the sample ----------------------------------------------------------------------------
    def _reinit(self, y: float, hold_n: float = 0.0) -> None:
        self.ctrl.reset(y, hold_n)
        self.schedule.current_m = None  # the reference is the measured position

    def _drop_history(self, stamp_ns: int) -> None:
        """Forget set-points stamped before the first sample (transient-local history)."""
        before = self.schedule.pending
        self.schedule.advance(stamp_ns - 1)
        self.schedule.current_m = None
        self.counters['history_dropped'] += before - self.schedule.pending

    def _compute(self, stamp_ns: int, y: float, acted_n: Optional[float] = None) -> None:
        last = self.last_stamp_ns
        if last is not None and stamp_ns <= last:
            if stamp_ns == last:  # a re-published state: same answer, core untouched
                self.counters['duplicates'] += 1
                self._answer(stamp_ns, self._last_force, self._last_values)
                return
            # stamps went back: a new time base (driver restarted); start over at this sample
            self.counters['timebase_resets'] += 1
            self.counters['scope_dropped'] += self.schedule.pending
            self.schedule.clear()
            self.schedule.now_ns = None
            last = None
            self._acting = False
        ctrl = self.ctrl
        # sample boundary: queued changes first
        if self._pending_config is not None:
            bumpless_gains(ctrl, self._pending_config)
            self.config = self._pending_config
            self._pending_config = None
        if self._pending_imc is not None:
            ctrl.set_imc(self._pending_imc)
            self._pending_imc = None
        first = last is None
        if first:
            ctrl.reset(y)
            self.stale = False
            self.first_stamp_ns = stamp_ns
            self._drop_history(stamp_ns)
        elif self.stale:
            self.stale = False
            if not (self.lockstep and stamp_ns == last + self.period_ns):
                self._reinit(y, ctrl.held_force_n() if self._acting else 0.0)
                self.counters['stale_resets'] += 1
        if self._pending_reset:
            self._pending_reset = False
            self.fault = None
            ctrl.reset(y, ctrl.held_force_n() if self._acting else 0.0)
            self.schedule.clear()
            self.counters['resets'] += 1
        if self._pending_excite is not None:
            self._start_or_stop_excitation(self._pending_excite)
        enabled = bool(self.driver_enabled) and self.fault is None
        if not enabled:
            self._reinit(y)
        elif not self._acting and not first:
            self._reinit(y)  # the driver just enabled: start at the measured position
            self.counters['enable_resets'] += 1
        target = self.schedule.advance(stamp_ns)
        if enabled:
            ctrl.set_move_limits(*self.schedule.current_limits)
            force = ctrl.update(y, ctrl.target_m if target is None else target, acted_n)
            if ctrl.pid.saturated:
                self.counters['saturated'] += 1
            limit = self.config.following_error_max_m
            r = ctrl.target_m if ctrl.profile.is_step else ctrl.profile.position_m
            if limit > 0.0 and not abs(r - y) <= limit:
                self.fault = (f'following error {r - y!r} m beyond {limit!r} m at '
                              f'{stamp_ns} ns: output zero until ~/reset or the next enable')
                self.counters['following_error_faults'] += 1
                force = 0.0
                enabled = False
        else:
            force = 0.0
        self._acting = enabled
        self.last_stamp_ns = stamp_ns
        self.counters['samples'] += 1
        values = ctrl.state_values() if self.record_state else ()
        if values and not enabled:  # output_n, applied_n: nothing commanded
            values = values[:_OUTPUT] + (0.0, 0.0) + values[_OUTPUT + 2:]
        self._last_force, self._last_values = force, values
        self._answer(stamp_ns, force, values)

    def _start_or_stop_excitation(self, start: bool) -> None:
        self._pending_excite = None
        if not start:
            self.ctrl.stop_excitation('stopped by ~/excite')
        elif self.excitation_refusal():  # the state changed since the request
            self.counters['excitations_refused'] += 1
        else:
            self.ctrl.start_excitation()
            self.counters['excitations'] += 1

    # -- reporting -----------------------------------------------------------------------------
    def refusals_to_report(self) -> Optional[str]:
        """Return a sentence on the set-points refused since the last call (None: none)."""
        n = self.scope.take_unreported()
        if not n or self.scope.last is None:
            return None
        return f'{n} set-point(s) refused, the last: {self.scope.last.reason}'

    def diagnostic_values(self) -> Sequence[Tuple[str, str]]:
        """Return key/values for the controller's /diagnostics status."""
        ctrl = self.ctrl
        c = self.counters
        keys = ('samples', 'duplicates', 'timebase_resets', 'deferred', 'deferred_dropped',
                'setpoints', 'late_setpoints', 'far_setpoints', 'disabled_setpoints',
                'travel_setpoints',
                'overflow_setpoints', 'scope_dropped', 'history_dropped', 'saturated',
                'stale_events', 'stale_resets', 'enable_resets', 'resets',
                'following_error_faults', 'force_limit_changes', 'excitations',
                'excitations_refused')
        values = [('clock_mode', self.shared.clock_mode), ('fault', self.fault or ''),
                  ('driver_enabled', str(self.driver_enabled)), ('stale', str(self.stale)),
                  ('imc_enabled', str(ctrl.imc.enabled)), ('imc_engaged', str(ctrl.imc.engaged)),
                  ('imc_transport_delay_samples',
                   str(transport_delay_samples(self.shared, self.config.imc))),
                  ('target_m', repr(ctrl.target_m)),
                  ('setpoints_pending', str(self.schedule.pending)),
                  ('last_stamp_ns', str(self.last_stamp_ns)),
                  ('last_late_setpoint_ns', str(self.last_late_ns)),
                  ('last_refused_setpoint',
                   self.scope.last.reason if self.scope.last is not None else ''),
                  ('held_force_n', repr(ctrl.held_force_n())),
                  ('force_limit_n', repr(ctrl.pid.output_limit_n)),
                  ('excitation_active', str(ctrl.excitation.active)),
                  ('excitation_ended', ctrl.excitation.reason)]
        values += [(k, str(c[k])) for k in keys]
        return values
