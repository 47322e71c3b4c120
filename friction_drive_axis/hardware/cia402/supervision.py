"""
What a CiA 402 drive reports on its own, checked at every read: EMCY, heartbeat, statusword.

Each finding trips the axis with its reason (through the backend's ``trip``): an EMCY
(``drive EMCY 0x2310 (...)``, the error code kept), a lost heartbeat or an NMT state other than
operational once it was seen, the statusword's fault state (0x603F read by SDO), or the drive
leaving operation enabled while the axis is enabled. The drive's quick stop is reported, not
tripped on: entering and leaving quick stop active are counted (``canopen_quick_stop_active``,
``canopen_quick_stops_ended``).
"""

from collections import Counter
import time
from typing import Callable, Optional

import canopen

from friction_drive_axis.core.config.canopen import CanopenConfig
from friction_drive_axis.errors import BackendError
from friction_drive_axis.hardware.cia402.drive_link import DriveLink, NMT_OPERATIONAL
from friction_drive_axis.hardware.cia402.state_machine import FAULT_STATES, State, state_of


class DriveSupervisor:
    """
    The checks of what the drive reports asynchronously or in its statusword.

    :param link: the drive link (its EMCY queue, last heartbeat, SDO).
    :param config: the ``canopen.*`` section (heartbeat timeout).
    :param counters: the backend's counters.
    :param trip: the backend's trip (latch a fault, zero the output).
    :param fault: the backend's latched fault (None: none).
    :param enabled: whether the backend is enabled.
    """

    def __init__(self, link: DriveLink, config: CanopenConfig, counters: Counter,
                 trip: Callable[[str], None], fault: Callable[[], Optional[str]],
                 enabled: Callable[[], bool]) -> None:
        self.link, self.config, self.counters = link, config, counters
        self._trip, self._fault, self._enabled = trip, fault, enabled   # the backend's
        #: the drive's error code (0x603F or the last EMCY), and the last EMCY as text
        self.drive_error_code = 0
        self.last_emcy = ''
        #: the heartbeat said operational since the last :meth:`reopen`
        self.seen_operational = False
        #: the last statusword showed quick stop active
        self.quick_stopping = False
        self._last_check_s = time.monotonic()
        self._resumed_s = 0.0

    def reopen(self) -> None:
        """Start over at open: NMT operational not seen yet, the heartbeat clock from now."""
        self.seen_operational = False
        self._last_check_s = time.monotonic()

    def check_emcy(self) -> None:
        """Trip on every EMCY received (frames arrive in order: before the TPDO after it)."""
        link = self.link
        while link.emcy:
            entry = link.emcy.popleft()
            if entry.code & 0xFF00:     # 0x00xx: error reset / no error
                self.drive_error_code = entry.code
                self.last_emcy = str(entry)
                self.counters['canopen_emcy'] += 1
                self._trip(f'drive EMCY 0x{entry.code:04X} ({entry.get_desc() or "?"})')

    def check_async(self) -> None:
        """Check the EMCYs, the heartbeat's age (a stalled thread not counted) and NMT state."""
        link, cfg = self.link, self.config
        self.check_emcy()
        now = time.monotonic()
        if now - self._last_check_s > 0.5 * cfg.heartbeat_timeout_s:
            self._resumed_s = now   # this thread was stalled: the heartbeat gets its time again
        self._last_check_s = now
        t, state = link.heartbeat
        age = now - max(t, self._resumed_s)
        if state == NMT_OPERATIONAL:
            self.seen_operational = True
        if self._fault() is not None:
            return
        if age > cfg.heartbeat_timeout_s:
            self.counters['canopen_heartbeat_timeouts'] += 1
            self._trip(f'drive heartbeat lost ({(now - t) * 1e3:.0f} ms)')
        elif self.seen_operational and state is not None and state != NMT_OPERATIONAL:
            self._trip(f'drive NMT state {canopen.nmt.NMT_STATES.get(state, state)}')

    def check_statusword(self, sw: int) -> None:
        """Check a statusword: count the quick stop, trip on a fault or a lost enable."""
        state = state_of(sw)
        stopping = state is State.QUICK_STOP_ACTIVE
        if stopping != self.quick_stopping:     # the drive reports its quick stop
            self.quick_stopping = stopping
            self.counters['canopen_quick_stop_active' if stopping
                          else 'canopen_quick_stops_ended'] += 1
        if state in FAULT_STATES and self._fault() is None:
            try:
                self.drive_error_code = self.link.read(0x603F)
            except BackendError:
                self.counters['canopen_sdo_errors'] += 1
            self._trip(f'drive fault 0x{self.drive_error_code:04X} (statusword 0x{sw:04X})')
        elif self._enabled() and state is not State.OPERATION_ENABLED:
            self._trip(f'drive left operation enabled (statusword 0x{sw:04X})')
