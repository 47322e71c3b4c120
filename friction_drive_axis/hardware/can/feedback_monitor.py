"""
The feedback frames the CAN backend receives: checked, counted, and the sample they carry.

Every fault is counted in the backend's counters (keys ``can_*``, shown in its diagnostics) and
handled as the table of :mod:`~friction_drive_axis.hardware.can.backend` says: bad frames are
dropped, duplicates dropped, counter jumps used (a jump of ``can.stale_periods`` or more trips),
module fault bits (``can.feedback.fault_signals``: by default also ``FB_CMD_TIMEOUT``, the module
zeroed its output, and ``FB_CMD_ERROR``, it rejected a command) and bus-off trip. Status bits
are counted on their rising edges, not in every frame. The sample's tick is the unwrapped
rolling counter; its device timestamp is unwrapped the same way.
"""

from collections import Counter
from dataclasses import dataclass
import time
from typing import Callable, Optional

import can

from friction_drive_axis.hardware.can.bus_link import CAN_ERR_BUSOFF
from friction_drive_axis.hardware.can.codec import AxisIoCodec, FrameError, Sample


@dataclass(frozen=True)
class LatestSample:
    """The sample the backend currently holds."""

    counts: int
    counter: int
    tick: int
    applied_n: float
    stamp: Optional[int]  # device timestamp unwrapped [LSB], None: the frame has none


class FeedbackMonitor:
    """
    Turn received frames into the latest sample; count and trip on what is wrong with them.

    :param codec: the frames (feedback ID, decoding, counter and timestamp moduli).
    :param counters: the backend's counters.
    :param trip: the backend's trip (latch a fault, zero the output).
    :param bus_off: tells whether the bus is bus-off (checked on error frames).
    :param stale_limit: a counter jump losing this many samples trips (``can.stale_periods``).
    """

    def __init__(self, codec: AxisIoCodec, counters: Counter, trip: Callable[[str], None],
                 bus_off: Callable[[], bool], stale_limit: int) -> None:
        self.codec = codec
        self.counters = counters
        self._trip = trip
        self._bus_off = bus_off
        self._stale_limit = stale_limit
        #: the latest sample; survives close/open, so ticks stay continuous
        self.sample: Optional[LatestSample] = None
        #: whether a fresh sample came since :meth:`reopen`
        self.fresh_since_open = False
        #: monotonic time of the last fresh sample [s]
        self.last_fresh_s = 0.0
        self.last_frame_error = ''
        self._status_seen: set = set()

    def reopen(self) -> None:
        """Start over at open: no fresh sample yet, the stale clock from now."""
        self.fresh_since_open = False
        self.last_fresh_s = time.monotonic()

    @property
    def device_time_s(self) -> Optional[float]:
        """Return the module's time of the current sample [s] (None: no timestamp signal)."""
        s = self.sample
        if s is None or s.stamp is None:
            return None
        return s.stamp * self.codec.timestamp_lsb_s

    def handle(self, msg: can.Message, applied_n: float) -> bool:
        """
        Process one received frame; True when it carried a fresh sample.

        :param applied_n: the force of the last command sent, held over the sample's period.
        """
        self.counters['can_frames_received'] += 1
        if msg.is_error_frame:
            self.counters['can_error_frames'] += 1
            if msg.arbitration_id & CAN_ERR_BUSOFF or self._bus_off():
                self.counters['can_bus_off'] += 1
                self._trip('CAN bus-off')
            return False
        if not self.codec.feedback.carries(msg):
            self.counters['can_unknown_id'] += 1
            return False
        if msg.is_remote_frame:
            self.counters['can_remote_frames'] += 1
            return False
        sample = self._decode(msg.data)
        return sample is not None and self._accept(sample, applied_n)

    def _decode(self, data: bytes) -> Optional[Sample]:
        """Decode a feedback payload; None (counted, the reason kept) when it is unusable."""
        try:
            return self.codec.decode_feedback(data)
        except FrameError as err:
            self.counters['can_bad_' + err.kind] += 1
            self.last_frame_error = str(err)
            return None

    def _accept(self, sample: Sample, applied_n: float) -> bool:
        prev = self.sample
        jump = 0
        if prev is None:
            tick = sample.counter
        else:
            delta = (sample.counter - prev.counter) % self.codec.feedback_counter_modulus
            if delta == 0:
                self.counters['can_duplicate_frames'] += 1
                return False
            tick = prev.tick + delta
            if delta > 1 and self.fresh_since_open:
                jump = delta - 1
                self.counters['can_counter_jumps'] += 1
                self.counters['can_lost_frames'] += jump
        applied = 0.0 if sample.enabled is False else applied_n
        self.sample = LatestSample(sample.counts, sample.counter, tick, applied,
                                   self._unwrap_stamp(sample, prev))
        self.fresh_since_open = True
        self.last_fresh_s = time.monotonic()
        self.counters['can_samples'] += 1
        status = set(sample.warnings) | set(sample.faults)
        for name in status - self._status_seen:   # rising edges, not every frame
            self.counters['can_status_' + name.lower()] += 1
        self._status_seen = status
        if sample.faults:
            self._trip('module fault: ' + ', '.join(sample.faults))
        if jump >= self._stale_limit:
            self._trip(f'feedback counter jump ({jump} samples lost)')
        return True

    def _unwrap_stamp(self, sample: Sample, prev: Optional[LatestSample]) -> Optional[int]:
        if sample.timestamp is None:
            return None
        if prev is None or prev.stamp is None:
            return sample.timestamp
        modulus = self.codec.timestamp_modulus
        return prev.stamp + (sample.timestamp - prev.stamp) % modulus
