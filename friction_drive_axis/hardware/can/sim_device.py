"""
A simulated CAN I/O module: the core plant behind the axis DBC, answering in a thread.

The module speaks the frames of ``config/axis_io.dbc`` (through the same
:class:`~friction_drive_axis.hardware.can.codec.AxisIoCodec` as the backend) on a python-can
bus, normally the ``virtual`` one (no vcan here; the virtual bus connects threads of one
process). Behaviour, as a real module would implement it:

* **lockstep**: a command with a new rolling counter is held for one period (the plant advances
  one tick) and answered by the sample at the end of that period; a command repeating the last
  counter replaces the held command without advancing (how the driver zeroes the output at once);
  a remote frame on the feedback ID is answered with the current sample.
* **free-running**: the module samples on its own clock at the servo rate and sends every sample;
  the command latched at a period boundary is held for that period; without a valid command for
  ``command_timeout_s`` an enabled output goes to zero and ``FB_CMD_TIMEOUT`` is reported.
* Rejected commands (length, checksum) are not applied and set ``FB_CMD_ERROR`` in the next
  sample; a counter gap is applied and reported the same way.

Fault injection (thread-safe; each acts on the next frames the module sends or receives): the
hooks :meth:`SimulatedCanDevice.send_wrong_dlc`, :meth:`~SimulatedCanDevice.send_unknown_id`,
:meth:`~SimulatedCanDevice.jump_counter`, :meth:`~SimulatedCanDevice.silence`,
:meth:`~SimulatedCanDevice.set_fault`, :meth:`~SimulatedCanDevice.corrupt_commands`,
:meth:`~SimulatedCanDevice.command_timeout` and :meth:`~SimulatedCanDevice.bus_off`, offered to
the driver's ``sim.fault`` parameter as a
:class:`~friction_drive_axis.hardware.fault_injection.FaultMenu` (:meth:`~SimulatedCanDevice.
faults`); transport faults through
:class:`~friction_drive_axis.hardware.can_fault_bus.FaultInjectingBus` (tests).
"""

from collections import Counter
import threading
import time
from typing import Optional, Tuple

import can

from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.hardware.can.bus_link import BusWrapper, CAN_ERR_BUSOFF
from friction_drive_axis.hardware.can.codec import AxisIoCodec, FrameError
from friction_drive_axis.hardware.fault_injection import (FaultMenu, InjectableFault, integer,
                                                          no_value)
from friction_drive_axis.timebase import ns_to_s

#: the status bits the module sets about the commands it receives (not latched faults)
COMMAND_STATUS_BITS = ('FB_CMD_TIMEOUT', 'FB_CMD_ERROR')


class SimulatedCanDevice:
    """
    The plant as a CAN I/O module on a python-can bus, run in a daemon thread.

    The plant is owned by the device and survives stop/start (its noise stream is never
    reseeded), like the simulated backend's.

    :param codec: the frame codec (the backend's).
    :param plant: the simulated axis.
    :param mode: ``'lockstep'`` or ``'free_running'``.
    :param period_ns: servo period (free-running clock and device timestamps).
    :param channel: python-can channel of the bus to answer on.
    :param interface: python-can interface (``virtual``).
    :param command_timeout_s: free-running: output to zero without a valid command this long.
    :param wrap_bus: optional wrapper around the module's bus (e.g. a
        :class:`~friction_drive_axis.hardware.can_fault_bus.FaultInjectingBus`).
    """

    def __init__(self, codec: AxisIoCodec, plant: FrictionDrivePlant, *, mode: str,
                 period_ns: int, channel: str, interface: str = 'virtual',
                 command_timeout_s: float = 0.1, wrap_bus: Optional[BusWrapper] = None) -> None:
        if mode not in ('lockstep', 'free_running'):
            raise ValueError(f'mode must be lockstep or free_running, got {mode!r}')
        self.codec = codec
        self.plant = plant
        self.mode = mode
        self.period_ns = period_ns
        self.channel = channel
        self.interface = interface
        self.command_timeout_s = command_timeout_s
        self.counters: Counter = Counter()
        self.bus: Optional[can.BusABC] = None
        self._wrap_bus = wrap_bus
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        # the command held by the output stage
        self._code = 0
        self._enable = False
        self._last_counter: Optional[int] = None
        self._command_frames = 0
        #: (command frames handled - applied or rejected -, remote requests handled), set once
        #: answered
        self.handled: Tuple[int, int] = (0, 0)
        self._last_command_s = 0.0
        self._enabled_last_period = False
        self._cmd_error = False
        self._cmd_timeout = False
        self._t0 = time.monotonic()
        # fault injection
        self._counter_offset = 0
        self._wrong_dlc = 0
        self._unknown = 0
        self._unknown_id = 0x7FF
        self._silent = 0
        self._faults: Tuple[str, ...] = ()
        self._corrupt = 0           # commands received with a corrupt checksum (-1: all)
        self._timed_out = False     # act as if commands stopped (output off, FB_CMD_TIMEOUT)
        self._bus_off = False       # send nothing after one bus-off error frame

    # -- lifecycle -----------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        """Whether the module's thread runs."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def held_command(self) -> Tuple[int, bool]:
        """Return the command the output stage holds: (DAC code, enable)."""
        return self._code, self._enable

    def start(self) -> None:
        """Connect to the bus (before returning, so no frame is missed) and start answering."""
        if self.running:
            return
        bus = can.Bus(interface=self.interface, channel=self.channel, ignore_config=True)
        self.bus = self._wrap_bus(bus) if self._wrap_bus else bus
        self._stop.clear()
        self._last_command_s = time.monotonic()
        target = self._run_lockstep if self.mode == 'lockstep' else self._run_free
        self._thread = threading.Thread(target=target, name='simulated-can-io', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Handle what is queued, stop the thread and disconnect (idempotent)."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=5.0)
            self._thread = None
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None

    # -- fault injection -----------------------------------------------------------------------
    def send_wrong_dlc(self, count: int = 1) -> None:
        """Send the next ``count`` feedback frames one byte short."""
        with self._lock:
            self._wrong_dlc += count

    def send_unknown_id(self, count: int = 1, frame_id: int = 0x7FF) -> None:
        """Send a frame with an unknown ID before each of the next ``count`` feedback frames."""
        with self._lock:
            self._unknown += count
            self._unknown_id = frame_id

    def jump_counter(self, skip: int) -> None:
        """Skip ``skip`` values of the feedback counter from the next frame on (lost frames)."""
        with self._lock:
            self._counter_offset += skip

    def silence(self, periods: int) -> None:
        """Send nothing for the next ``periods`` samples (the plant keeps running; 0 ends it)."""
        with self._lock:
            self._silent = max(0, periods)

    def set_fault(self, *names: str) -> None:
        """Report these status bits in every sample, output off (no names: clear)."""
        with self._lock:
            self._faults = tuple(names)

    def corrupt_commands(self, count: int = -1) -> None:
        """Receive the next ``count`` commands with a corrupt checksum (-1: until healed)."""
        with self._lock:
            self._corrupt = count

    def command_timeout(self, on: bool = True) -> None:
        """Act as if commands stopped: output off, ``FB_CMD_TIMEOUT`` in every sample."""
        with self._lock:
            self._timed_out = on

    def bus_off(self, on: bool = True) -> None:
        """Go bus-off: one error frame (``CAN_ERR_BUSOFF``), then nothing until healed."""
        with self._lock:
            self._bus_off = on
        if on and self.bus is not None:
            try:
                self.bus.send(can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True,
                                          dlc=8, data=bytes(8)))
            except can.CanError:
                self.counters['bus_errors'] += 1

    def heal(self) -> None:
        """End every injected condition (the axis' latched fault stays: ``~/reset_fault``)."""
        self.silence(0)
        self.set_fault()
        self.corrupt_commands(0)
        self.command_timeout(False)
        self.bus_off(False)
        with self._lock:
            self._wrong_dlc = 0
            self._unknown = 0

    def faults(self) -> FaultMenu:
        """Return the faults this module simulates (the driver's ``sim.fault``)."""
        count = integer(1, 10**6)
        # the bits the module latches itself (FB_CMD_*: the faults below set them)
        fault_bits = tuple(n for n in self.codec.fault_names if n not in COMMAND_STATUS_BITS)

        def fault_bit(text: str) -> str:
            name = text or (fault_bits[0] if fault_bits else '')
            if name not in fault_bits:
                raise ValueError(f'one of the DBC fault bits {", ".join(fault_bits)}, '
                                 f'got {text!r}')
            return name

        def corrupt(text: str) -> int:
            if not self.codec.command_has_checksum:
                raise ValueError('the command frame has no checksum (can.checksum, '
                                 'can.command.checksum_signal)')
            return count(text) if text else -1
        return FaultMenu('simulated CAN I/O module', [
            InjectableFault('drop_feedback', 'N', 'send none of the next N feedback frames '
                            '(the plant keeps running)', count, self.silence),
            InjectableFault('fault_bit', '[NAME]', 'report the fault bit NAME (default the '
                            "DBC's first) in every sample, output off, until healed",
                            fault_bit, self.set_fault),
            InjectableFault('bad_checksum', '[N]', 'receive the next N commands (none: every '
                            'one until healed) with a corrupt checksum: rejected, not applied, '
                            'FB_CMD_ERROR reported', corrupt, self.corrupt_commands),
            InjectableFault('cmd_timeout', '', 'act as if commands stopped: output off, '
                            'FB_CMD_TIMEOUT in every sample, until healed', no_value,
                            lambda _: self.command_timeout(True)),
            InjectableFault('bus_off', '', 'go bus-off: one bus-off error frame, then no '
                            'frame at all until healed', no_value, lambda _: self.bus_off(True)),
            InjectableFault('wrong_dlc', 'N', 'send the next N feedback frames one byte short',
                            count, self.send_wrong_dlc),
            InjectableFault('counter_jump', 'N', 'skip N values of the feedback counter (lost '
                            'samples)', count, self.jump_counter),
        ], self.heal)

    # -- the module ----------------------------------------------------------------------------
    def _run_lockstep(self) -> None:
        bus = self.bus
        while True:
            try:
                msg = bus.recv(0.0 if self._stop.is_set() else 0.05)
            except can.CanError:
                self.counters['bus_errors'] += 1
                msg = None
            if msg is None:
                if self._stop.is_set():
                    return
                continue
            if self._bus_off:   # received, answered never (handled: not late, silent)
                self.counters['bus_off_dropped'] += 1
                if self._is_sample_request(msg):
                    self.counters['remote_requests'] += 1
                elif self.codec.command.carries(msg):
                    self._command_frames += 1
            elif self._is_sample_request(msg):
                self.counters['remote_requests'] += 1
                self._send_sample()
            elif self._take_command(msg):
                self._advance(self._code if self._enable else 0, self._enable)
                self._send_sample()
            self.handled = (self._command_frames, self.counters['remote_requests'])

    def _run_free(self) -> None:
        bus = self.bus
        period_s = ns_to_s(self.period_ns)
        deadline = time.monotonic()
        while not self._stop.is_set():
            self._send_sample()
            now = time.monotonic()
            if self._enable and now - self._last_command_s > self.command_timeout_s:
                # (an output that is off has nothing to time out: no FB_CMD_TIMEOUT at start-up)
                self._cmd_timeout = True
                self._enable = False
            code, enable = (self._code if self._enable else 0), self._enable
            deadline += period_s
            while True:
                remaining = deadline - time.monotonic()
                try:
                    msg = bus.recv(max(0.0, remaining))
                except can.CanError:
                    self.counters['bus_errors'] += 1
                    msg = None
                if msg is not None:
                    if self._is_sample_request(msg):
                        self.counters['remote_requests'] += 1
                    else:
                        self._take_command(msg)
                if remaining <= 0.0 and msg is None:
                    break
            if time.monotonic() - deadline > 10 * period_s:
                self.counters['overruns'] += 1
                deadline = time.monotonic()
            self._advance(code, enable)

    def _is_sample_request(self, msg: can.Message) -> bool:
        return msg.is_remote_frame and msg.arbitration_id == self.codec.feedback.frame_id

    def _take_command(self, msg: can.Message) -> bool:
        """Hold a received command; True when it starts a new period."""
        if not self.codec.command.carries(msg) or msg.is_remote_frame or msg.is_error_frame:
            self.counters['ignored_frames'] += 1
            return False
        self._command_frames += 1
        data = msg.data
        with self._lock:
            corrupt = self._corrupt != 0
            self._corrupt -= self._corrupt > 0
        if corrupt:   # the checksum byte damaged on the way in: the decode rejects it
            data = self.codec.corrupt_command_checksum(data)
        try:
            cmd = self.codec.decode_command(data)
        except FrameError as err:
            self.counters['rejected_' + err.kind] += 1
            self._cmd_error = True
            return False
        self.counters['commands'] += 1
        self._last_command_s = time.monotonic()
        self._cmd_timeout = False
        last = self._last_counter
        self._code, self._enable = cmd.code, cmd.enable
        if last is not None and cmd.counter == last:
            self.counters['replaced_commands'] += 1
            return False
        if last is not None and cmd.counter != (last + 1) % self.codec.command_counter_modulus:
            self.counters['command_counter_jumps'] += 1
            self._cmd_error = True
        self._last_counter = cmd.counter
        return True

    def _advance(self, code: int, enable: bool) -> None:
        if self._faults or self._timed_out:
            code, enable = 0, False
        self.plant.apply_code(code)
        self._enabled_last_period = enable

    def _timestamp(self) -> int:
        if self.mode == 'lockstep':
            t_s = ns_to_s(self.plant.tick * self.period_ns)
        else:
            t_s = time.monotonic() - self._t0
        return round(t_s / self.codec.timestamp_lsb_s)

    def _send_sample(self) -> None:
        codec = self.codec
        with self._lock:
            if self._bus_off:
                return
            if self._silent:
                self._silent -= 1
                self.counters['silenced'] += 1
                return
            wrong_dlc = self._wrong_dlc > 0
            self._wrong_dlc -= wrong_dlc
            unknown = self._unknown > 0
            self._unknown -= unknown
            counter = self.plant.tick + self._counter_offset
            faults = self._faults
        counts = self.plant.output_counts()
        fit = codec.saturate_counts(counts)
        if fit != counts:
            faults = faults + ('FB_ENCODER_ERROR',)
        warnings = tuple(name for name, on in (('FB_CMD_TIMEOUT',
                                                self._cmd_timeout or self._timed_out),
                                               ('FB_CMD_ERROR', self._cmd_error)) if on)
        self._cmd_error = False
        known = codec.feedback_signals  # another module's DBC may lack some status bits
        data = codec.encode_feedback(fit, counter, self._enabled_last_period,
                                     [n for n in faults if n in known],
                                     [n for n in warnings if n in known],
                                     self._timestamp() if codec.timestamp_modulus else 0)
        if wrong_dlc:
            data = data[:-1]
        try:
            if unknown:
                self.bus.send(can.Message(arbitration_id=self._unknown_id, data=bytes(8),
                                          is_extended_id=self._unknown_id > 0x7FF))
            self.bus.send(can.Message(arbitration_id=codec.feedback.frame_id, data=data,
                                      is_extended_id=codec.feedback.is_extended))
            self.counters['samples_sent'] += 1
        except can.CanError:
            self.counters['bus_errors'] += 1
