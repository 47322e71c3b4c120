"""
The ``can`` backend: encoder and DAC of a CAN I/O module, frames described by a DBC.

The transport only moves frames; :class:`~friction_drive_axis.hardware.axis_io_codec.AxisIoCodec`
turns them into counts and codes. The bus is ``can.Bus(interface, channel, bitrate,
ignore_config=True)`` from the read-only ``can.*`` parameters, so neither ``~/.canrc`` nor the
environment can change it behind ROS's back. With ``can.simulated_device`` the backend starts
:class:`~friction_drive_axis.hardware.can_sim_device.SimulatedCanDevice` (the core plant behind
the same DBC) in-process on the ``virtual`` bus, which reproduces the ``sim`` backend bit for bit.

Modes (``can.mode``):

* **lockstep**: :meth:`write_command` sends the command of one period; the next :meth:`read`
  waits (at most ``can.feedback_timeout_s``) for the sample that ends that period. At open, and
  after a timeout, the current sample is requested with a remote frame (``can.remote_request``).
* **free_running**: the module samples on its own clock; :meth:`read` takes every queued frame
  and returns the latest sample; each :meth:`write_command` sends one command (the driver's cycle
  is the periodic send; the module zeroes its output if commands stop).

Faults, each counted in :meth:`diagnostics` (keys ``can_*``):

============================  ===========================================  ==================
fault                         handling                                     axis
============================  ===========================================  ==================
wrong DLC / checksum          frame dropped                                -
unknown ID, foreign frames    ignored                                      -
repeated counter              duplicate dropped                            -
counter jump (lost frames)    sample used, velocity over the real gap      trips if the gap
                                                                           >= stale_periods
stale feedback                lockstep: BackendTimeoutError per timed-out  trips after
                              cycle; free-running: wall time               stale_periods
module fault bits             sample used                                  trips
bus error (send/receive)      BackendError from the python-can error       trips
bus-off (error frame, state)  counted                                      trips
============================  ===========================================  ==================

A trip zeroes the output at once: a command with ENABLE = 0 repeating the last counter (which
replaces the current period's command instead of starting a new one).
"""

from dataclasses import dataclass
import gc
import time
from typing import Callable, Dict, Optional, Tuple

import can

from friction_drive_axis.core.can_config import check_can
from friction_drive_axis.core.config import DriverConfig, SharedConfig
from friction_drive_axis.core.errors import BackendError, BackendTimeoutError, \
    ConfigurationError
from friction_drive_axis.core.plant import FrictionDrivePlant
from friction_drive_axis.hardware.axis_io_codec import (AxisIoCodec, frame_bits_worst_case,
                                                        FrameError, Sample)
from friction_drive_axis.hardware.backend import AxisBackend
from friction_drive_axis.hardware.can_sim_device import CAN_ERR_BUSOFF, SimulatedCanDevice

BusWrapper = Callable[[can.BusABC], can.BusABC]


class _GcClock:
    """Wall time spent in garbage collections while registered (``gc.callbacks``)."""

    def __init__(self) -> None:
        self._total_s = 0.0
        self._start: Optional[float] = None

    def __call__(self, phase: str, info: dict) -> None:
        if phase == 'start':
            self._start = time.monotonic()
        elif self._start is not None:
            self._total_s += time.monotonic() - self._start
            self._start = None

    @property
    def total_s(self) -> float:
        """
        Return the time in collections so far, including one in progress.

        (Another thread's collection can hand this thread the GIL while it runs finalizers.)
        """
        start = self._start
        return self._total_s + (time.monotonic() - start if start is not None else 0.0)

    def register(self) -> None:
        if self not in gc.callbacks:
            gc.callbacks.append(self)

    def unregister(self) -> None:
        if self in gc.callbacks:
            gc.callbacks.remove(self)


@dataclass(frozen=True)
class _Latest:
    """The sample the backend currently holds."""

    counts: int
    counter: int
    tick: int
    applied_n: float
    stamp: Optional[int]  # device timestamp unwrapped [LSB], None: the frame has none


class CanBackend(AxisBackend):
    """
    One axis behind a CAN I/O module (or the simulated one).

    :param shared: servo rate, DAC, encoder and travel (scaling and range checks).
    :param driver: force limit, watchdog, ``can.*`` and (simulated module) ``plant.*``.
    :param wrap_bus: optional wrapper around the backend's bus (tests inject transport faults
        with :class:`~friction_drive_axis.hardware.can_sim_device.FaultInjectingBus`).
    :param wrap_device_bus: the same for the simulated module's bus.
    :raises ConfigurationError: a DBC that does not match the parameters, a simulated module on
        a bus other than ``virtual``, or a free-running module under a lockstep clock.
    """

    name = 'can'

    def __init__(self, shared: SharedConfig, driver: DriverConfig, *,
                 wrap_bus: Optional[BusWrapper] = None,
                 wrap_device_bus: Optional[BusWrapper] = None) -> None:
        super().__init__(shared, driver)
        cfg = self.can_config = driver.can
        check_can(shared.clock_mode, cfg)
        if cfg.simulated_device and cfg.interface != 'virtual':
            raise ConfigurationError('can.simulated_device', True,
                                     "false unless can.interface is 'virtual' (the simulated "
                                     'module runs in-process)')
        self.codec = AxisIoCodec(shared, cfg)
        self.lockstep = cfg.mode == 'lockstep'
        codec = self.codec
        #: worst-case (bit-stuffed) share of the bus the two frames take at the servo rate
        self.bus_load = shared.rate_hz / cfg.bitrate * (
            frame_bits_worst_case(codec.command_dlc, codec.command_extended)
            + frame_bits_worst_case(codec.feedback_dlc, codec.feedback_extended))
        if self.bus_load > 1.0 and cfg.interface != 'virtual':
            raise ConfigurationError('can.bitrate', cfg.bitrate,
                                     f'enough for one command and one feedback frame per '
                                     f'period at {shared.rate_hz:g} Hz (worst case '
                                     f'{100.0 * self.bus_load:.0f} % of the bus)')
        self.bus: Optional[can.BusABC] = None
        self.device: Optional[SimulatedCanDevice] = None
        if cfg.simulated_device:
            self.device = SimulatedCanDevice(
                self.codec, FrictionDrivePlant(driver.plant, shared), mode=cfg.mode,
                period_ns=shared.period_ns, channel=cfg.channel, interface=cfg.interface,
                command_timeout_s=driver.watchdog_timeout_s, wrap_bus=wrap_device_bus)
        self._wrap_bus = wrap_bus
        self._gc_clock = _GcClock()
        self._stale_limit = cfg.stale_periods
        self._stale_s = cfg.stale_periods * shared.dt_s
        self._counter = 0                       # rolling counter of the last command
        self._sent_counter: Optional[int] = None  # ... that went out (None: none yet)
        self._applied_n = 0.0                   # force of the last command sent
        self._sample: Optional[_Latest] = None  # survives close/open: ticks stay continuous
        self._expected: Optional[int] = None    # lockstep: tick of the sample to wait for
        self._fresh_since_open = False
        self._last_fresh_s = 0.0
        self._timeouts = 0                      # consecutive stale reads (lockstep timeouts)
        self._resync = False
        self._status_seen: set = set()
        self.last_frame_error = ''

    # -- lifecycle -----------------------------------------------------------------------------
    def _open(self) -> None:
        cfg = self.can_config
        try:
            bus = can.Bus(interface=cfg.interface, channel=cfg.channel, bitrate=cfg.bitrate,
                          ignore_config=True)
        except (can.CanError, ImportError, OSError, ValueError, TypeError) as err:
            raise BackendError(f'cannot open CAN interface {cfg.interface!r} channel '
                               f'{cfg.channel!r}: {err}') from err
        self.bus = self._wrap_bus(bus) if self._wrap_bus else bus
        self._gc_clock.register()
        if self.device is not None:
            try:
                self.device.start()
            except (can.CanError, OSError, ValueError) as err:
                self._close()
                raise BackendError(f'cannot start the simulated CAN I/O module: {err}') from err
        self._expected = None
        self._fresh_since_open = False
        self._last_fresh_s = time.monotonic()
        self._timeouts = 0
        self._resync = False
        if self.lockstep and self.can_config.remote_request:
            try:
                self._anchor_at_open()
            except BackendError:
                self._close()
                raise

    def _anchor_at_open(self) -> None:
        """Take the current sample before the first command (lockstep; silence: see read)."""
        self._request_sample()
        budget = self.can_config.open_timeout_s
        while not self._fresh_since_open:
            msg, budget = self._recv_timed(budget)
            if msg is None:
                self._resync = True
                return
            if self._handle(msg):
                self._anchor()

    def _close(self) -> None:
        self._gc_clock.unregister()
        if self.device is not None:
            self.device.stop()
        if self.bus is not None:
            try:
                self.bus.shutdown()
            except can.CanError:
                self.counters['can_bus_errors'] += 1
            self.bus = None

    # -- the tick ------------------------------------------------------------------------------
    def _read(self):
        if self.lockstep:
            self._await_lockstep()
        else:
            self._await_free_running()
        s = self._sample
        return s.counts, s.tick, s.applied_n, self.codec.position_m(s.counts)

    def _write_command(self, force_n: float) -> float:
        code = self.codec.code_from_force(force_n)
        enable = self.enabled
        self._counter = (self._counter + 1) % self.codec.command_counter_modulus
        self._send_command(code, enable, self._counter)
        if self._expected is not None:
            self._expected += 1
        self._applied_n = self.dac.force_n(code)
        return self._applied_n

    def _stop_output(self) -> None:
        # ENABLE = 0 with the last counter: replaces this period's command, starts no new one
        self._applied_n = 0.0
        if self.bus is None:
            return
        try:
            self._send_command(0, False, self._counter, trip_on_error=False)
        except BackendError:
            self.counters['can_stop_send_errors'] += 1

    # -- lockstep and free-running waits -------------------------------------------------------
    def _await_lockstep(self) -> None:
        """
        Wait for the sample that ends the period of the last command.

        Frames from one sender arrive in order, and the module answers every command and
        every remote request; so after a remote request (sent after all commands) the last
        frame of a wait is the module's current sample. A wait that times out after one
        re-anchors there (the module missed commands); any other timeout raises.
        """
        s = self._sample
        if s is not None and self._expected is not None and s.tick >= self._expected:
            self._poll()    # this period's sample is in; still see error frames at once
            if self._sample.tick > self._expected:
                self._anchor()  # the module's counter jumped ahead
            return
        resync = self._resync
        if resync:
            self._request_sample()
            self._resync = False
        budget = self.can_config.feedback_timeout_s
        grace = self.can_config.open_timeout_s
        fresh = False
        while True:
            msg, budget = self._recv_timed(budget)
            if msg is None:
                if grace > 0.0 and self._module_late():
                    self.counters['can_module_late'] += 1
                    budget = min(grace, self.can_config.feedback_timeout_s)
                    grace -= budget
                    continue
                break
            if self._handle(msg):
                fresh = True
                if self._expected is None or self._sample.tick >= self._expected:
                    self._anchor()
                    return
        if fresh and resync:
            self.counters['can_lost_commands'] += self._expected - self._sample.tick
            self._anchor()
            return
        self._resync = self.can_config.remote_request
        self._stale(f'no feedback frame within {self.can_config.feedback_timeout_s!r} s',
                    self._timeouts + 1 >= self._stale_limit)

    def _module_late(self) -> bool:
        """
        Whether the in-process simulated module has not yet handled what was sent to it.

        Its thread can be starved by the scheduler of a loaded machine: then it is late, not
        silent, and the wait goes on (at most ``open_timeout_s`` more). A real module's lateness
        is not observable, so this is False without the simulated module.
        """
        device = self.device
        if device is None or not self.lockstep or not device.running:
            return False
        counter, requests = device.handled
        return (counter != self._sent_counter
                or requests < self.counters['can_remote_requests'])

    def _anchor(self) -> None:
        self._expected = self._sample.tick
        self._timeouts = 0

    def _poll(self) -> bool:
        """Handle every frame already queued; True if one carried a fresh sample."""
        fresh = False
        while True:
            msg = self._recv(0.0)
            if msg is None:
                return fresh
            fresh = self._handle(msg) or fresh

    def _await_free_running(self) -> None:
        fresh = self._poll()
        if not self._fresh_since_open:
            budget = self.can_config.open_timeout_s
            while not fresh:
                msg, budget = self._recv_timed(budget)
                if msg is None:
                    self._stale(f'no feedback frame within '
                                f'{self.can_config.open_timeout_s!r} s of opening', False)
                fresh = self._handle(msg)
        if fresh:
            self._timeouts = 0
            return
        self.counters['can_stale_reads'] += 1
        age = time.monotonic() - self._last_fresh_s
        if age > self._stale_s:
            self._stale(f'no fresh sample for {age * 1e3:.1f} ms', True)

    def _stale(self, why: str, trip: bool) -> None:
        """Count a read without a fresh sample, trip the axis if ``trip``, raise."""
        self.counters['can_feedback_timeouts'] += 1
        self._timeouts += 1
        if trip and self.fault is None:
            self.counters['can_stale_trips'] += 1
            self.trip('stale feedback')
        raise BackendTimeoutError(f'CAN feedback stale: {why}')

    # -- frames --------------------------------------------------------------------------------
    def _handle(self, msg: can.Message) -> bool:
        """Process one received frame; True when it carried a fresh sample."""
        self.counters['can_frames_received'] += 1
        if msg.is_error_frame:
            self.counters['can_error_frames'] += 1
            if msg.arbitration_id & CAN_ERR_BUSOFF or self._bus_state() is can.BusState.ERROR:
                self.counters['can_bus_off'] += 1
                self.trip('CAN bus-off')
            return False
        codec = self.codec
        if msg.arbitration_id != codec.feedback_id \
                or msg.is_extended_id != codec.feedback_extended:
            self.counters['can_unknown_id'] += 1
            return False
        if msg.is_remote_frame:
            self.counters['can_remote_frames'] += 1
            return False
        try:
            sample = codec.decode_feedback(msg.data)
        except FrameError as err:
            self.counters['can_bad_' + err.kind] += 1
            self.last_frame_error = str(err)
            return False
        return self._accept(sample)

    def _accept(self, sample: Sample) -> bool:
        prev = self._sample
        jump = 0
        if prev is None:
            tick = sample.counter
        else:
            delta = (sample.counter - prev.counter) % self.codec.feedback_counter_modulus
            if delta == 0:
                self.counters['can_duplicate_frames'] += 1
                return False
            tick = prev.tick + delta
            if delta > 1 and self._fresh_since_open:
                jump = delta - 1
                self.counters['can_counter_jumps'] += 1
                self.counters['can_lost_frames'] += jump
        applied = 0.0 if sample.enabled is False else self._applied_n
        self._sample = _Latest(sample.counts, sample.counter, tick, applied,
                               self._unwrap_stamp(sample, prev))
        self._fresh_since_open = True
        self._last_fresh_s = time.monotonic()
        self.counters['can_samples'] += 1
        status = set(sample.warnings) | set(sample.faults)
        for name in status - self._status_seen:   # rising edges, not every frame
            self.counters['can_status_' + name.lower()] += 1
        self._status_seen = status
        if sample.faults:
            self.trip('module fault: ' + ', '.join(sample.faults))
        if jump >= self._stale_limit:
            self.trip(f'feedback counter jump ({jump} samples lost)')
        return True

    def _unwrap_stamp(self, sample: Sample, prev: Optional[_Latest]) -> Optional[int]:
        if sample.timestamp is None:
            return None
        if prev is None or prev.stamp is None:
            return sample.timestamp
        modulus = self.codec.timestamp_modulus
        return prev.stamp + (sample.timestamp - prev.stamp) % modulus

    @property
    def device_time_s(self) -> Optional[float]:
        """Return the module's time of the current sample [s] (None: no timestamp signal)."""
        s = self._sample
        if s is None or s.stamp is None:
            return None
        return s.stamp * self.codec.timestamp_lsb_s

    def _request_sample(self) -> None:
        if not self.can_config.remote_request:
            return
        codec = self.codec
        self._send(can.Message(arbitration_id=codec.feedback_id, is_remote_frame=True,
                               is_extended_id=codec.feedback_extended, dlc=codec.feedback_dlc),
                   trip_on_error=True)
        self.counters['can_remote_requests'] += 1

    def _send_command(self, code: int, enable: bool, counter: int,
                      trip_on_error: bool = True) -> None:
        codec = self.codec
        try:
            data = codec.encode_command(code, enable, counter)
        except FrameError as err:
            self.trip('command not encodable')
            raise BackendError(str(err)) from err
        self._send(can.Message(arbitration_id=codec.command_id, data=data,
                               is_extended_id=codec.command_extended), trip_on_error)
        self._sent_counter = counter

    def _send(self, msg: can.Message, trip_on_error: bool) -> None:
        try:
            self.bus.send(msg, timeout=self.can_config.send_timeout_s)
        except can.CanError as err:
            self.counters['can_bus_errors'] += 1
            if trip_on_error:
                self._bus_fault(err)
            raise BackendError(f'CAN send failed: {err}') from err
        self.counters['can_frames_sent'] += 1

    def _recv(self, timeout: float) -> Optional[can.Message]:
        try:
            return self.bus.recv(timeout)
        except can.CanError as err:
            self.counters['can_bus_errors'] += 1
            self._bus_fault(err)
            raise BackendError(f'CAN receive failed: {err}') from err

    def _recv_timed(self, budget_s: float) -> Tuple[Optional[can.Message], float]:
        """
        Receive within a budget that only time spent blocked in the bus consumes.

        A pause of this thread between waits (the scheduler on a loaded machine) is then not
        mistaken for the module's silence, nor is a garbage collection (it stops every thread
        of the process; frames received meanwhile wait in the queue). A None message means the
        bus stayed empty for the whole remaining budget.
        """
        while True:
            t0 = time.monotonic()
            gc0 = self._gc_clock.total_s
            msg = self._recv(max(0.0, budget_s))
            budget_s -= (time.monotonic() - t0) - (self._gc_clock.total_s - gc0)
            if msg is not None or budget_s <= 0.0:
                return msg, budget_s

    def _bus_fault(self, err: can.CanError) -> None:
        if self._bus_state() is can.BusState.ERROR:
            self.counters['can_bus_off'] += 1
            self.trip('CAN bus-off')
        else:
            self.trip('CAN bus error')

    def _bus_state(self) -> Optional[can.BusState]:
        try:
            return self.bus.state if self.bus is not None else None
        except (can.CanError, NotImplementedError):
            return None

    # -- diagnostics ---------------------------------------------------------------------------
    def _diagnostics(self) -> Dict[str, str]:
        cfg = self.can_config
        s = self._sample
        state = self._bus_state()
        device_time = self.device_time_s
        out = {'can_interface': cfg.interface, 'can_channel': cfg.channel,
               'can_bitrate': str(cfg.bitrate), 'can_mode': cfg.mode,
               'can_bus_load_worst_case': f'{self.bus_load:.3f}',
               'can_module': 'simulated' if self.device is not None else 'external',
               'can_bus_state': state.name if state is not None else '',
               'can_tick': str(s.tick) if s is not None else '',
               'can_device_time_s': repr(device_time) if device_time is not None else '',
               'can_last_frame_error': self.last_frame_error}
        if self.device is not None:
            out.update({f'can_module_{k}': str(v)
                        for k, v in sorted(self.device.counters.items())})
        return out
