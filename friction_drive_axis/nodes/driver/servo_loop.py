"""
The driver's servo loop, ROS-free: lockstep and realtime ticking, enable state and watchdog.

The driver node only wires timers, the joint_command subscription and its services to this
object, and publishes what it hands back, so the tick logic is unit-tested without a ROS graph.
Times are handed in (``now_s``: monotonic wall time); stamps are integer nanoseconds.

Clock modes:

* **lockstep** - tick k is stamped ``t_k = k * period_ns``. While the backend is enabled the loop
  *waits*: state k is published, the command stamped t_k is applied for one period
  (:meth:`command`), then state k+1 is published at once. While disabled or faulted it
  *free-runs*: the node's wall timer calls :meth:`cycle` at the servo rate, zero force is
  applied and sim time keeps running at about real time (the axis holds position). A state that
  got no answer for :data:`REPUBLISH_S` is published again (:meth:`republish`), so a controller
  that (re)starts late still picks the loop up.
* **realtime** - the servo thread calls :meth:`cycle` at each deadline, after handing in every
  command that arrived (:meth:`command`): read, publish the state stamped with the node clock,
  write the force the command playout (:class:`~friction_drive_axis.core.control.playout.
  CommandPlayout`) picks: the answer to the state published ``command_delay_samples`` cycles
  earlier, a later one paid back when it arrives. A command answers the state whose stamp it
  carries; commands answering states from before the last enable are ignored, one that answers
  a state too old to act any more is dropped (``too_late_commands``, it does not feed the
  watchdog), and the playout is reset on every enable change, so a stale command never acts
  after a re-enable.

While the backend is closed (the lifecycle driver unconfigured, :mod:`.lifecycle`) the loop
ticks on as while disabled, but reads and writes nothing: each state carries position and
velocity NaN (unknown: a closed device cannot be read) and zero force.

Leaving the travel limits (``position_min_m`` .. ``position_max_m``, machine coordinates: the
encoder reading plus the ``~/set_zero`` offset) while enabled starts the backend's quick stop
(:mod:`~friction_drive_axis.hardware.braking`): generically the available force against the
motion, commands ignored, until the carriage stands, then the ``travel limit`` fault is latched
(output zero); a CiA 402 drive latches the fault at once and stops on its own quick stop. A
lockstep loop free-runs meanwhile (the driver commands, nobody is waited for).

The watchdog runs on wall time in both modes and arms at every enable: the first command must
come within :data:`FIRST_COMMAND_S` (or the timeout, if longer), so a controller that never
answers - one that lost the driver's time base - trips it instead of leaving an enabled axis
without commands. (The one exception: a realtime driver enabled at start-up starts before
discovery, so that first enable arms at the first command; a lockstep driver starts once its
partners matched.) It is fed with the
publish time of the state a command answers (not the command's arrival), so it trips
``watchdog_timeout_s`` after the last state that got an answer: a controller that falls behind
by more than the timeout, or a queue of answers still in flight from a killed controller,
cannot keep the output alive.
:attr:`watchdog_deadline_s` tells the node when to check.
"""

from collections import Counter
import math
from typing import Callable, Optional

from friction_drive_axis.core.control.playout import CommandPlayout
from friction_drive_axis.errors import BackendError, BackendStateError
from friction_drive_axis.hardware.backend import AxisBackend, Feedback
from friction_drive_axis.nodes.driver.commander import carries, new_token
from friction_drive_axis.nodes.driver.loop_timing import CommandLatency, LoopTiming

#: a lockstep state without an answer for this long is published again [s]
REPUBLISH_S = 0.2
#: the longest wait for the first command after an enable [s]
FIRST_COMMAND_S = 1.0

PublishState = Callable[[int, Feedback], None]


class ServoLoop:
    """
    Tick a backend in lockstep or realtime and keep its enable state and watchdog.

    :param backend: the backend (closed: states without a reading, see above).
    :param lockstep: clock mode (True: lockstep, False: realtime).
    :param stamp_ns: realtime stamp source (node clock now, integer ns).
    :param publish_state: called with ``(stamp_ns, feedback)`` for every state to publish.
    :param enabled_changed: called with the new enable state on every change (and at start).
    """

    def __init__(self, backend: AxisBackend, lockstep: bool, stamp_ns: Callable[[], int],
                 publish_state: PublishState, enabled_changed: Callable[[bool], None]) -> None:
        self.backend = backend
        self.lockstep = lockstep
        self.period_ns = backend.shared.period_ns
        self.period_s = backend.shared.dt_s
        self._stamp_ns = stamp_ns
        self._publish_state = publish_state
        self._enabled_changed = enabled_changed
        self.timing = LoopTiming(self.period_s)
        self.latency = CommandLatency()
        self.counters: Counter = Counter()
        self.started = False
        self.enabled = False
        #: lockstep: state published, its command not yet applied
        self.waiting = False
        #: ticks applied since start (lockstep: the index of the state published last)
        self.tick = 0
        #: stamp of the state published last
        self.pending_ns: Optional[int] = None
        #: realtime: which command acts over each period (None in lockstep)
        self.playout = None if lockstep else CommandPlayout(backend.shared.command_delay)
        #: realtime: the force written for the current period [N]
        self.held_n = 0.0
        self.last_command_s: Optional[float] = None
        self.last_publish_s: Optional[float] = None
        self.watchdog_overrun_s = math.nan
        self.watchdog_overrun_max_s = math.nan
        #: monotonic wall time of the last fault latched (nan: none)
        self.fault_at_s = math.nan
        self._accept_from_ns = 0
        self._last_fb: Optional[Feedback] = None
        #: text of the last backend error (read or write), for the diagnostics
        self.last_backend_error = ''
        self._travel_min_m = backend.shared.position_min_m
        #: the enable token (:mod:`.commander`): new at each enable, 0 while disabled
        self.token = 0
        #: the quick stop at a travel limit: the backend's (:mod:`~friction_drive_axis.
        #: hardware.braking`)
        self.brake = backend.quick_stop()
        self._travel_max_m = backend.shared.position_max_m

    # -- start-up and the tick -----------------------------------------------------------------
    def start(self, now_s: float, enable: bool, arm: bool = True) -> None:
        """
        Publish the first state (t = 0 in lockstep), enabling the backend first if asked.

        :param arm: arm the watchdog at this enable (False: at the first command - a realtime
            driver starts before discovery, so its controller may not be there yet).
        """
        if enable:
            try:
                self.backend.enable(now_s if arm else None, FIRST_COMMAND_S)
            except BackendError as err:  # the device refused: its fault is latched, output off
                self.counters['backend_errors'] += 1
                self.last_backend_error = str(err)
        self.started = True
        self.enabled = self.backend.enabled
        self.token = new_token() if self.enabled else 0
        self._enabled_changed(self.enabled)
        self._accept_from_ns = 0 if self.lockstep else self._stamp_ns()
        self.waiting = self._publish_tick(now_s) and self.lockstep and self._acting

    @property
    def timer_needed(self) -> bool:
        """Tell whether the wall timer must call :meth:`cycle` (all but lockstep waiting)."""
        return self.started and not self.waiting

    def cycle(self, now_s: float) -> None:
        """Run one wall-timer cycle: a realtime servo cycle, or a lockstep free-run tick."""
        if not self.started or self.waiting:
            return
        self.timing.cycle(now_s)
        if self.lockstep:
            self._write(self._brake_force(now_s) if self.brake.active else 0.0, now_s)
            self.tick += 1
            self._sync(now_s)
            self.waiting = self._publish_tick(now_s) and self._acting
        else:
            force = self.playout.force(self.backend.force_limit_n) if self.enabled else 0.0
            self._publish_tick(now_s)
            self.held_n = force if self.enabled else 0.0
            self._write(self._brake_force(now_s) if self.brake.active else self.held_n, now_s)
            self.tick += 1
            self._sync(now_s)

    def command(self, stamp_ns: int, force_n: float, now_s: float, token: float) -> bool:
        """
        Take the command answering the state stamped ``stamp_ns``, echoing ``token``.

        A command that does not echo the current enable token (another publisher, or one
        answering a state of an earlier enable period) is counted in ``foreign_commands`` and
        ignored: it neither acts nor feeds the watchdog.

        :returns: True when it was applied (lockstep) or handed to the playout (realtime);
            False when ignored (not started, disabled, a duplicate, stale or too late).
        """
        if not self.started:
            return False
        if self.brake.active:  # the driver brakes on its own until the carriage stands
            self.counters['ignored_commands'] += 1
            return False
        if self.enabled and not carries(self.token, token):
            self.counters['foreign_commands'] += 1
            return False
        if self.lockstep:
            if not self.waiting or stamp_ns != self.pending_ns:
                self.counters['ignored_commands'] += 1
                return False
            latency = self.latency.answered(stamp_ns, now_s)
            self._feed(now_s - latency if latency is not None else now_s)
            self.timing.cycle(now_s)
            self._write(force_n, now_s)
            self.tick += 1
            self._sync(now_s)
            self.waiting = self._publish_tick(now_s) and self._acting
            return True
        latency = self.latency.answered(stamp_ns, now_s)
        if stamp_ns != self.pending_ns:
            # a cycle started since the state it answers: it acts 2 or more samples late
            self.counters['late_commands'] += 1
        if not self.enabled or stamp_ns < self._accept_from_ns:
            self.counters['ignored_commands'] += 1
            return False
        if latency is None or latency > self.backend.watchdog_timeout_s:
            # answers a state older than the watchdog timeout: proof of a backlog, not of life
            self.counters['stale_commands'] += 1
            return False
        if not self.playout.received(stamp_ns, force_n):
            # answers a state too old to act: it cannot keep the output alive either
            self.counters['too_late_commands'] += 1
            return False
        self._feed(now_s - latency)
        return True

    def republish_due(self, now_s: float) -> bool:
        """Tell whether the lockstep state published last has waited :data:`REPUBLISH_S`."""
        return (self.waiting and self.last_publish_s is not None
                and now_s - self.last_publish_s > REPUBLISH_S)

    def republish(self, now_s: float) -> None:
        """Publish the waiting lockstep state again, same stamp (the controller answers again)."""
        if self.waiting and self._last_fb is not None:
            self.counters['republished'] += 1
            self.last_publish_s = now_s
            self.latency.sent(self.pending_ns, now_s)  # an answer to it is fresh from now
            self._publish_state(self.pending_ns, self._last_fb)

    @property
    def last_feedback(self) -> Optional[Feedback]:
        """Return the feedback of the state published last (None before the first)."""
        return self._last_fb

    # -- watchdog ------------------------------------------------------------------------------
    @property
    def watchdog_deadline_s(self) -> Optional[float]:
        """Wall time at which the armed watchdog trips (None: not armed)."""
        return self.backend.watchdog_deadline_s if self.enabled else None

    def check_watchdog(self, now_s: float) -> bool:
        """Trip the watchdog if its timeout passed; True if it tripped now."""
        tripped = self.backend.check_watchdog(now_s)
        self._sync(now_s)
        return tripped

    # -- enable and faults ---------------------------------------------------------------------
    def enable(self, now_s: float) -> bool:
        """
        Enable the output; False if it already was.

        :raises BackendStateError: while a fault is latched, or when enabling trips the axis at
            once (outside the travel limits): the output stays off.
        """
        if self.backend.enabled:
            return False
        self.backend.enable(now_s, FIRST_COMMAND_S)
        self._sync(now_s)
        if not self.backend.enabled:
            raise BackendStateError(f'tripped on enabling: {self.backend.fault}')
        return True

    def disable(self, now_s: float) -> None:
        """Disable the output (zero force from the next period on)."""
        self.backend.disable()
        self._sync(now_s)

    def estop(self, now_s: float) -> None:
        """Emergency stop: zero output now, fault latched."""
        self.backend.estop()
        self._sync(now_s)

    def reset_fault(self, now_s: float) -> Optional[str]:
        """Clear a latched fault (the output stays disabled); return the fault cleared."""
        fault = self.backend.fault
        self.backend.reset_fault()
        self._sync(now_s)
        return fault

    def set_zero(self) -> float:
        """
        Make the current encoder position read zero; return the new zero offset [m].

        :raises BackendStateError: while enabled.
        """
        self.backend.set_zero()
        return self.backend.zero_offset_m

    # -- internals -----------------------------------------------------------------------------
    def _feed(self, published_s: float) -> None:
        # the watchdog is fed with the time the answered state was *published*: it bounds the
        # age of the loop's information, so a backlog of old answers cannot keep it alive
        self.backend.feed_watchdog(published_s)
        self.last_command_s = published_s
        self.counters['commands'] += 1

    def _write(self, force_n: float, now_s: float) -> None:
        """Write a command; a backend error is counted (the backend trips itself if unsafe)."""
        if not self.backend.is_open:  # unconfigured (lifecycle): no actuator to write to
            return
        try:
            self.backend.write_command(force_n, now_s)
        except BackendError as err:
            self._backend_error(err, now_s)

    @property
    def _acting(self) -> bool:
        """Tell whether the loop waits for the controller (enabled, not braking)."""
        return self.enabled and not self.brake.active

    def _brake_force(self, now_s: float) -> float:
        """Return the quick stop's force for this period; latch the fault once it stands."""
        fb = self._last_fb
        force = self.brake.force(fb.velocity_m_s if fb is not None else math.nan,
                                 self.backend.force_limit_n)
        if force is None:
            self.counters['braking_stops'] += 1
            self.backend.trip(self.brake.reason)
            self._sync(now_s)
            return 0.0
        self.backend.feed_watchdog(now_s)  # the driver itself commands the stop
        return force

    def _backend_error(self, err: BackendError, now_s: float) -> None:
        self.counters['backend_errors'] += 1
        self.last_backend_error = str(err)
        self._sync(now_s)

    def _publish_tick(self, now_s: float) -> bool:
        """Read the backend and publish the state; False when the read failed."""
        try:
            fb = self.backend.read() if self.backend.is_open else self._unread()
        except BackendError as err:
            # no feedback this tick: nothing to publish; the wall timer retries next period
            # (lockstep does not wait for an answer to a state that was never published)
            self._backend_error(err, now_s)
            return False
        # the travel limits are physical: machine coordinates, whatever ~/set_zero did
        machine_m = fb.position_m + self.backend.zero_offset_m
        if (not self._travel_min_m <= machine_m <= self._travel_max_m and self.enabled
                and not self.brake.active):
            reason = (f'travel limit: machine position {machine_m!r} m outside '
                      f'[{self._travel_min_m!r}, {self._travel_max_m!r}] m')
            self.counters['travel_trips'] += 1
            if not self.brake.start(reason, fb.velocity_m_s, self.backend.force_limit_n):
                self.backend.trip(reason)  # standing already: nothing to brake
                self._sync(now_s)
        t_ns = self.tick * self.period_ns if self.lockstep else self._stamp_ns()
        if self.playout is not None:
            self.playout.sent(t_ns)
        self.pending_ns = t_ns
        self.last_publish_s = now_s
        self._last_fb = fb
        self.latency.sent(t_ns, now_s)
        self._publish_state(t_ns, fb)
        return True

    def _unread(self) -> Feedback:
        """Return the state of a closed backend: position and velocity unknown, zero force."""
        return Feedback(math.nan, math.nan, 0, self.tick, 0.0)

    def _sync(self, now_s: float) -> None:
        """React to an enable change of the backend (service, watchdog, fault)."""
        enabled = self.backend.enabled
        if enabled == self.enabled or not self.started:
            return
        self.enabled = enabled
        self.token = new_token() if enabled else 0
        self.brake.cancel()
        self.held_n = 0.0
        if self.playout is not None:
            self.playout.reset()
        self.timing.restart()
        if not enabled:
            if self.backend.fault is not None:
                self.fault_at_s = now_s
            deadline = self.backend.watchdog_deadline_s
            if self.backend.fault == 'watchdog' and deadline is not None:
                overrun = now_s - deadline
                self.watchdog_overrun_s = overrun
                if not overrun <= self.watchdog_overrun_max_s:
                    self.watchdog_overrun_max_s = overrun
            self.last_command_s = None
            self.waiting = False
            self._enabled_changed(False)
            return
        self.last_command_s = None
        # the loop statistics ('total.*' in the diagnostics) run from the last enable
        self.timing.reset()
        self.latency.total.reset()
        self._enabled_changed(True)
        if self.lockstep:
            # the state published last was answered while disabled: advance one tick with
            # zero force and wait for the answer to the next one
            self._write(0.0, now_s)
            self.tick += 1
            # (publishing can trip the axis again, at the travel limit: then nothing waits)
            self.waiting = self._publish_tick(now_s) and self._acting
        else:
            self._accept_from_ns = self._stamp_ns()
