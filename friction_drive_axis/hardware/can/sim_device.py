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
  ``command_timeout_s`` the output goes to zero and ``FB_CMD_TIMEOUT`` is reported.
* Rejected commands (length, checksum) are not applied and set ``FB_CMD_ERROR`` in the next
  sample; a counter gap is applied and reported the same way.

Fault injection hooks for tests (thread-safe; they act on the next frames the module sends):
:meth:`SimulatedCanDevice.send_wrong_dlc`, :meth:`~SimulatedCanDevice.send_unknown_id`,
:meth:`~SimulatedCanDevice.jump_counter`, :meth:`~SimulatedCanDevice.silence`,
:meth:`~SimulatedCanDevice.set_fault`; transport faults through
:class:`~friction_drive_axis.hardware.can_fault_bus.FaultInjectingBus`.
"""

from collections import Counter
import threading
import time
from typing import Optional, Tuple

import can

from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.hardware.can.bus_link import BusWrapper
from friction_drive_axis.hardware.can.codec import AxisIoCodec, FrameError
from friction_drive_axis.timebase import ns_to_s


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
        #: (counter of the last command handled, remote requests handled), set once answered
        self.handled: Tuple[Optional[int], int] = (None, 0)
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
            if self._is_sample_request(msg):
                self.counters['remote_requests'] += 1
                self._send_sample()
            elif self._take_command(msg):
                self._advance(self._code if self._enable else 0, self._enable)
                self._send_sample()
            self.handled = (self._last_counter, self.counters['remote_requests'])

    def _run_free(self) -> None:
        bus = self.bus
        period_s = ns_to_s(self.period_ns)
        deadline = time.monotonic()
        while not self._stop.is_set():
            self._send_sample()
            now = time.monotonic()
            if now - self._last_command_s > self.command_timeout_s:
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
        try:
            cmd = self.codec.decode_command(msg.data)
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
        if self._faults:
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
        warnings = tuple(name for name, on in (('FB_CMD_TIMEOUT', self._cmd_timeout),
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
