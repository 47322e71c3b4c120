"""
A python-can bus that fails on request: transport faults for the CAN backend's tests.

Wrap either end's bus with it (``CanBackend(..., wrap_bus=FaultInjectingBus)``, or
``wrap_device_bus`` for the simulated module) and make sends or receives fail, stall a
receive, deliver error frames, or go bus-off and recover.
"""

import threading
import time
from typing import Optional, Tuple

import can

from friction_drive_axis.hardware.can.bus_link import CAN_ERR_BUSOFF


class FaultInjectingBus(can.BusABC):
    """
    A python-can bus around another one that fails on request (transport faults for tests).

    :param bus: the bus that carries the frames.
    """

    def __init__(self, bus: can.BusABC) -> None:
        super().__init__(channel=bus.channel_info)
        self.bus = bus
        self.channel_info = f'fault-injecting {bus.channel_info}'
        self._lock = threading.Lock()
        self._send_failures = 0
        self._recv_failures = 0
        self._bus_off = False
        self._error_frames = []
        self._stall_s = 0.0

    def fail_sends(self, count: int = 1) -> None:
        """Make the next ``count`` sends raise ``can.CanOperationError``."""
        with self._lock:
            self._send_failures += count

    def fail_receives(self, count: int = 1) -> None:
        """Make the next ``count`` receives raise ``can.CanOperationError``."""
        with self._lock:
            self._recv_failures += count

    def stall(self, seconds: float) -> None:
        """Block the next receive for ``seconds`` first (a thread the scheduler starves)."""
        with self._lock:
            self._stall_s = seconds

    def error_frame(self, error_class: int = 0x04) -> None:
        """Deliver one error frame (default class: controller problems, CAN_ERR_CRTL)."""
        with self._lock:
            self._error_frames.append(can.Message(arbitration_id=error_class,
                                                  is_error_frame=True, dlc=8))

    def bus_off(self) -> None:
        """Go bus-off: state ERROR, an error frame with CAN_ERR_BUSOFF, every send fails."""
        with self._lock:
            self._bus_off = True
        self.error_frame(CAN_ERR_BUSOFF)

    def recover(self) -> None:
        """Leave bus-off and clear pending failures."""
        with self._lock:
            self._bus_off = False
            self._send_failures = self._recv_failures = 0

    @property
    def state(self) -> can.BusState:
        """ERROR while bus-off, else the wrapped bus's state."""
        return can.BusState.ERROR if self._bus_off else self.bus.state

    def send(self, msg: can.Message, timeout: Optional[float] = None) -> None:
        """Send through the wrapped bus, or fail as injected."""
        with self._lock:
            if self._bus_off:
                raise can.CanOperationError('bus-off: transmitter disabled')
            if self._send_failures:
                self._send_failures -= 1
                raise can.CanOperationError('transmit failed (injected)')
        self.bus.send(msg, timeout)

    def _recv_internal(self, timeout: Optional[float]) -> Tuple[Optional[can.Message], bool]:
        with self._lock:
            stall, self._stall_s = self._stall_s, 0.0
        if stall:
            time.sleep(stall)
        with self._lock:
            if self._recv_failures:
                self._recv_failures -= 1
                raise can.CanOperationError('receive failed (injected)')
            if self._error_frames:
                return self._error_frames.pop(0), False
        return self.bus.recv(timeout), False

    def shutdown(self) -> None:
        """Shut the wrapped bus down too."""
        super().shutdown()
        self.bus.shutdown()
