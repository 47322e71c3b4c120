"""
The CAN backend's link to the bus: open it, move the axis frames, count and wrap its errors.

The bus is ``can.Bus(interface, channel, bitrate, ignore_config=True)`` from the read-only
``can.*`` parameters, so neither ``~/.canrc`` nor the environment can change it behind ROS's
back. A python-can error becomes :class:`~friction_drive_axis.errors.BackendError`
(``raise ... from err``) and trips the axis: ``CAN bus-off`` when the bus state is ERROR, else
``CAN bus error``. Receive budgets count only the time spent blocked in the bus.
"""

from collections import Counter
import gc
import time
from typing import Callable, Optional, Tuple

import can

from friction_drive_axis.core.config.can import CanConfig
from friction_drive_axis.errors import BackendError
from friction_drive_axis.hardware.can.codec import AxisIoCodec, FrameError

#: socketcan's error class for bus-off (CAN_ERR_BUSOFF, linux/can/error.h), in an error frame
CAN_ERR_BUSOFF = 0x40

#: wraps a freshly opened bus (tests inject transport faults this way)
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


class CanLink:
    """
    One python-can bus carrying the command frames out and the feedback frames in.

    :param config: interface, channel, bitrate, send timeout, remote requests.
    :param codec: the frames (IDs, encoding of the command).
    :param counters: the backend's counters; the ``can_*`` of the transport are counted here.
    :param trip: the backend's trip (latch a fault, zero the output).
    :param wrap_bus: optional wrapper around the bus once opened.
    """

    def __init__(self, config: CanConfig, codec: AxisIoCodec, counters: Counter,
                 trip: Callable[[str], None], wrap_bus: Optional[BusWrapper] = None) -> None:
        self.config = config
        self.codec = codec
        self.counters = counters
        self._trip = trip
        self._wrap_bus = wrap_bus
        self._gc_clock = _GcClock()
        self.bus: Optional[can.BusABC] = None
        #: rolling counter of the last command that went out (None: none yet)
        self.sent_counter: Optional[int] = None
        #: command frames sent since the link was made
        self.commands_sent = 0

    # -- lifecycle -----------------------------------------------------------------------------
    def open(self) -> None:  # noqa: A003 (the name python-can and files use)
        """
        Open the bus.

        :raises BackendError: the interface cannot be opened.
        """
        cfg = self.config
        try:
            bus = can.Bus(interface=cfg.interface, channel=cfg.channel, bitrate=cfg.bitrate,
                          ignore_config=True)
        except (can.CanError, ImportError, OSError, ValueError, TypeError) as err:
            raise BackendError(f'cannot open CAN interface {cfg.interface!r} channel '
                               f'{cfg.channel!r}: {err}') from err
        self.bus = self._wrap_bus(bus) if self._wrap_bus else bus
        self._gc_clock.register()

    def close(self) -> None:
        """Shut the bus down (idempotent; an error on the way is counted)."""
        self._gc_clock.unregister()
        if self.bus is not None:
            try:
                self.bus.shutdown()
            except can.CanError:
                self.counters['can_bus_errors'] += 1
            self.bus = None

    # -- frames out ----------------------------------------------------------------------------
    def send_command(self, code: int, enable: bool, counter: int,
                     trip_on_error: bool = True) -> None:
        """
        Send one command frame.

        :raises BackendError: not encodable (trips), or the send failed (trips if asked).
        """
        codec = self.codec
        try:
            data = codec.encode_command(code, enable, counter)
        except FrameError as err:
            self._trip('command not encodable')
            raise BackendError(str(err)) from err
        frame = codec.command
        self._send(can.Message(arbitration_id=frame.frame_id, data=data,
                               is_extended_id=frame.is_extended), trip_on_error)
        self.sent_counter = counter
        self.commands_sent += 1

    def request_sample(self) -> None:
        """Ask the module for its current sample with a remote frame (if ``remote_request``)."""
        if not self.config.remote_request:
            return
        frame = self.codec.feedback
        self._send(can.Message(arbitration_id=frame.frame_id, is_remote_frame=True,
                               is_extended_id=frame.is_extended, dlc=frame.dlc),
                   trip_on_error=True)
        self.counters['can_remote_requests'] += 1

    def _send(self, msg: can.Message, trip_on_error: bool) -> None:
        try:
            self.bus.send(msg, timeout=self.config.send_timeout_s)
        except can.CanError as err:
            self.counters['can_bus_errors'] += 1
            if trip_on_error:
                self._bus_fault()
            raise BackendError(f'CAN send failed: {err}') from err
        self.counters['can_frames_sent'] += 1

    # -- frames in -----------------------------------------------------------------------------
    def recv(self, timeout: float) -> Optional[can.Message]:
        """
        Receive one frame within ``timeout`` [s] (None: none came).

        :raises BackendError: the bus failed (trips).
        """
        try:
            return self.bus.recv(timeout)
        except can.CanError as err:
            self.counters['can_bus_errors'] += 1
            self._bus_fault()
            raise BackendError(f'CAN receive failed: {err}') from err

    def recv_timed(self, budget_s: float) -> Tuple[Optional[can.Message], float]:
        """
        Receive within a budget that only time spent blocked in the bus consumes.

        A pause of this thread between waits (the scheduler on a loaded machine) is then not
        mistaken for the module's silence, nor is a garbage collection (it stops every thread
        of the process; frames received meanwhile wait in the queue). A None message means the
        bus stayed empty for the whole remaining budget.

        :returns: the frame (or None) and what is left of the budget [s].
        """
        while True:
            t0 = time.monotonic()
            gc0 = self._gc_clock.total_s
            msg = self.recv(max(0.0, budget_s))
            budget_s -= (time.monotonic() - t0) - (self._gc_clock.total_s - gc0)
            if msg is not None or budget_s <= 0.0:
                return msg, budget_s

    # -- bus state -----------------------------------------------------------------------------
    def state(self) -> Optional[can.BusState]:
        """Return what python-can reports of the bus (None: closed, or it cannot tell)."""
        try:
            return self.bus.state if self.bus is not None else None
        except (can.CanError, NotImplementedError):
            return None

    def bus_off(self) -> bool:
        """Tell whether the bus is bus-off (state ERROR)."""
        return self.state() is can.BusState.ERROR

    def _bus_fault(self) -> None:
        if self.bus_off():
            self.counters['can_bus_off'] += 1
            self._trip('CAN bus-off')
        else:
            self._trip('CAN bus error')
