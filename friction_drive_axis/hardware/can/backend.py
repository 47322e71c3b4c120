"""
The ``can`` backend: encoder and DAC of a CAN I/O module, frames described by a DBC.

The transport only moves frames; :class:`~friction_drive_axis.hardware.can.codec.AxisIoCodec`
turns them into counts and codes. The bus link
(:class:`~friction_drive_axis.hardware.can.bus_link.CanLink`: ``can.Bus(...,
ignore_config=True)`` from the read-only ``can.*`` parameters, errors wrapped) sends and
receives, the feedback monitor
(:class:`~friction_drive_axis.hardware.can.feedback_monitor.FeedbackMonitor`) checks and counts
the received frames and holds the latest sample, and this module waits for it, lockstep or
free-running. With ``can.simulated_device`` the backend starts
:class:`~friction_drive_axis.hardware.can.sim_device.SimulatedCanDevice` (the core plant behind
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
module fault bits (also       sample used                                  trips
FB_CMD_TIMEOUT, FB_CMD_ERROR)
bus error (send/receive)      BackendError from the python-can error       trips
bus-off (error frame, state)  counted                                      trips
============================  ===========================================  ==================

A trip zeroes the output at once: a command with ENABLE = 0 repeating the last counter (which
replaces the current period's command instead of starting a new one). The lockstep wait for
feedback is cut into slices of :data:`~friction_drive_axis.hardware.backend.WAIT_SLICE_S`, between
which the driver serves an ``~/estop`` (its executor is blocked in the wait). The simulated
module's faults are offered to the driver's ``sim.fault`` (:meth:`CanBackend.fault_menu`).
"""

import time
from typing import Dict, Optional, Tuple

import can

from friction_drive_axis.core.config.can import check_can
from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.errors import BackendError, BackendTimeoutError, ConfigurationError
from friction_drive_axis.hardware.backend import AxisBackend, WAIT_SLICE_S
from friction_drive_axis.hardware.can.bus_link import BusWrapper, CanLink
from friction_drive_axis.hardware.can.codec import AxisIoCodec
from friction_drive_axis.hardware.can.feedback_monitor import FeedbackMonitor
from friction_drive_axis.hardware.can.layout import frame_bits_worst_case
from friction_drive_axis.hardware.can.sim_device import SimulatedCanDevice
from friction_drive_axis.hardware.fault_injection import FaultMenu


class CanBackend(AxisBackend):
    """
    One axis behind a CAN I/O module (or the simulated one).

    :param shared: servo rate, DAC, encoder and travel (scaling and range checks).
    :param driver: force limit, watchdog, ``can.*`` and (simulated module) ``plant.*``.
    :param wrap_bus: optional wrapper around the backend's bus (tests inject transport faults
        with :class:`~friction_drive_axis.hardware.can_fault_bus.FaultInjectingBus`).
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
        #: worst-case (bit-stuffed) share of the bus the two frames take at the servo rate
        self.bus_load = shared.rate_hz / cfg.bitrate * sum(
            frame_bits_worst_case(frame.dlc, frame.is_extended)
            for frame in (self.codec.command, self.codec.feedback))
        if self.bus_load > 1.0 and cfg.interface != 'virtual':
            raise ConfigurationError('can.bitrate', cfg.bitrate,
                                     f'enough for one command and one feedback frame per '
                                     f'period at {shared.rate_hz:g} Hz (worst case '
                                     f'{100.0 * self.bus_load:.0f} % of the bus)')
        self.link = CanLink(cfg, self.codec, self.counters, self.trip, wrap_bus)
        self.monitor = FeedbackMonitor(self.codec, self.counters, self.trip, self.link.bus_off,
                                       cfg.stale_periods)
        self.device: Optional[SimulatedCanDevice] = None
        if cfg.simulated_device:
            self.device = SimulatedCanDevice(
                self.codec, FrictionDrivePlant(driver.plant, shared), mode=cfg.mode,
                period_ns=shared.period_ns, channel=cfg.channel, interface=cfg.interface,
                command_timeout_s=driver.watchdog_timeout_s, wrap_bus=wrap_device_bus)
        self._stale_limit = cfg.stale_periods
        self._stale_s = cfg.stale_periods * shared.dt_s
        self._counter = 0                       # rolling counter of the last command
        self._applied_n = 0.0                   # force of the last command sent
        self._applied_before_n = 0.0            # ... and of the one sent before it
        self._expected: Optional[int] = None    # lockstep: tick of the sample to wait for
        self._timeouts = 0                      # consecutive stale reads (lockstep timeouts)
        self._resync = False

    def _knows_truth(self) -> bool:
        return self.device is not None

    def _truth(self) -> Tuple[float, float, float]:
        # lockstep: the plant has just advanced to the sample read (the module waits for the
        # next command); free-running: its latest state, which may be a period ahead
        plant = self.device.plant
        return plant.position_m, plant.velocity_m_s, plant.friction_force_n

    @property
    def device_time_s(self) -> Optional[float]:
        """Return the module's time of the current sample [s] (None: no timestamp signal)."""
        return self.monitor.device_time_s

    # -- lifecycle -----------------------------------------------------------------------------
    def _open(self) -> None:
        self.link.open()
        if self.device is not None:
            try:
                self.device.start()
            except (can.CanError, OSError, ValueError) as err:
                self._close()
                raise BackendError(f'cannot start the simulated CAN I/O module: {err}') from err
        self._expected = None
        self.monitor.reopen()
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
        self.link.request_sample()
        budget = self.can_config.open_timeout_s
        while not self.monitor.fresh_since_open:
            msg, budget = self.link.recv_timed(budget)
            if msg is None:
                self._resync = True
                return
            if self._handle(msg):
                self._anchor()

    def _close(self) -> None:
        if self.device is not None:
            self.device.stop()
        self.link.close()

    # -- the tick ------------------------------------------------------------------------------
    def _read(self):
        if self.lockstep:
            self._await_lockstep()
        else:
            self._await_free_running()
        s = self.monitor.sample
        return s.counts, s.tick, s.applied_n, self.codec.position_m(s.counts)

    def _write_command(self, force_n: float) -> float:
        code = self.codec.code_from_force(force_n)
        enable = self.enabled
        self._counter = (self._counter + 1) % self.codec.command_counter_modulus
        self.link.send_command(code, enable, self._counter)
        if self._expected is not None:
            self._expected += 1
        self._applied_before_n = self._applied_n
        self._applied_n = self.dac.force_n(code)
        return self._applied_n

    def _stop_output(self) -> None:
        # ENABLE = 0 with the last counter: replaces this period's command, starts no new one
        self._applied_n = self._applied_before_n = 0.0
        if self.link.bus is None:
            return
        try:
            self.link.send_command(0, False, self._counter, trip_on_error=False)
        except BackendError:
            self.counters['can_stop_send_errors'] += 1

    def _handle(self, msg: can.Message) -> bool:
        """
        Process one received frame; True when it carried a fresh sample.

        The force reported with a sample is the one that acted over the period it ends. In
        lockstep that is the last command sent (the module answers it with this sample). A
        free-running module latches a command at its next sample, so the last command sent
        acts *after* the sample taken since, and the one before it acted before: exact when one
        command arrives per module period, as the driver's cycle sends them.
        """
        return self.monitor.handle(msg, self._applied_n if self.lockstep
                                   else self._applied_before_n)

    # -- lockstep and free-running waits -------------------------------------------------------
    def _await_lockstep(self) -> None:
        """
        Wait for the sample that ends the period of the last command.

        Frames from one sender arrive in order, and the module answers every command and
        every remote request; so after a remote request (sent after all commands) the last
        frame of a wait is the module's current sample. A wait that times out after one
        re-anchors there (the module missed commands); any other timeout raises.
        """
        monitor = self.monitor
        s = monitor.sample
        if s is not None and self._expected is not None and s.tick >= self._expected:
            self._poll()    # this period's sample is in; still see error frames at once
            if monitor.sample.tick > self._expected:
                self._anchor()  # the module's counter jumped ahead
            return
        resync = self._resync
        if resync:
            self.link.request_sample()
            self._resync = False
        budget = self.can_config.feedback_timeout_s
        grace = self.can_config.open_timeout_s
        fresh = False
        while True:
            msg, budget = self._recv_sliced(budget)
            if msg is None:
                if grace > 0.0 and self._module_late():
                    self.counters['can_module_late'] += 1
                    budget = min(grace, self.can_config.feedback_timeout_s)
                    grace -= budget
                    continue
                break
            if self._handle(msg):
                fresh = True
                if self._expected is None or monitor.sample.tick >= self._expected:
                    self._anchor()
                    return
        if fresh and resync:
            self.counters['can_lost_commands'] += self._expected - monitor.sample.tick
            self._anchor()
            return
        self._resync = self.can_config.remote_request
        self._stale(f'no feedback frame within {self.can_config.feedback_timeout_s!r} s',
                    self._timeouts + 1 >= self._stale_limit)

    def _recv_sliced(self, budget_s: float) -> Tuple[Optional[can.Message], float]:
        """
        Receive within a budget in slices of :data:`WAIT_SLICE_S`, serving the driver between.

        Between slices :meth:`~friction_drive_axis.hardware.backend.AxisBackend.serve_wait`
        lets the driver act on an ``~/estop`` that came during the wait (its executor is blocked
        here); if that latched a fault the wait ends with BackendStateError.
        """
        while True:
            step = min(budget_s, WAIT_SLICE_S)
            msg, left = self.link.recv_timed(step)
            budget_s -= step - left
            if msg is not None or budget_s <= 0.0:
                return msg, budget_s
            self.serve_wait()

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
        commands, requests = device.handled
        return (commands < self.link.commands_sent
                or requests < self.counters['can_remote_requests'])

    def _anchor(self) -> None:
        self._expected = self.monitor.sample.tick
        self._timeouts = 0

    def _poll(self) -> bool:
        """Handle every frame already queued; True if one carried a fresh sample."""
        fresh = False
        while True:
            msg = self.link.recv(0.0)
            if msg is None:
                return fresh
            fresh = self._handle(msg) or fresh

    def _await_free_running(self) -> None:
        fresh = self._poll()
        if not self.monitor.fresh_since_open:
            budget = self.can_config.open_timeout_s
            while not fresh:
                msg, budget = self.link.recv_timed(budget)
                if msg is None:
                    self._stale(f'no feedback frame within '
                                f'{self.can_config.open_timeout_s!r} s of opening', False)
                fresh = self._handle(msg)
        if fresh:
            self._timeouts = 0
            return
        self.counters['can_stale_reads'] += 1
        age = time.monotonic() - self.monitor.last_fresh_s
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

    # -- diagnostics and fault injection -------------------------------------------------------
    def fault_menu(self) -> Optional[FaultMenu]:
        """Return the simulated module's faults (``sim.fault``; None with a real module)."""
        return None if self.device is None else self.device.faults()

    def _diagnostics(self) -> Dict[str, str]:
        cfg = self.can_config
        s = self.monitor.sample
        state = self.link.state()
        device_time = self.device_time_s
        out = {'can_interface': cfg.interface, 'can_channel': cfg.channel,
               'can_bitrate': str(cfg.bitrate), 'can_mode': cfg.mode,
               'can_bus_load_worst_case': f'{self.bus_load:.3f}',
               'can_module': 'simulated' if self.device is not None else 'external',
               'can_bus_state': state.name if state is not None else '',
               'can_tick': str(s.tick) if s is not None else '',
               'can_device_time_s': repr(device_time) if device_time is not None else '',
               'can_last_frame_error': self.monitor.last_frame_error,
               'can_fault_signals': ' '.join(self.codec.fault_names)}
        if self.device is not None:
            out.update({f'can_module_{k}': str(v)
                        for k, v in sorted(self.device.counters.items())})
        return out
