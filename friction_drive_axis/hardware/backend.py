"""
The one small interface every axis backend implements.

Template methods (python-can's ``BusABC.recv`` -> ``_recv_internal`` pattern): the public
methods check state, clamp, run the watchdog and count; subclasses implement only
``_open``, ``_close``, ``_read``, ``_write_command`` and ``_stop_output``, and, where the device
has its own power state (a CiA 402 drive), the hooks ``_enable``, ``_disable`` and
``_reset_fault``. The driver
node talks to this interface only, so a backend is a drop-in. A backend with a simulated device
offers that device's faults (:meth:`AxisBackend.fault_menu`, :mod:`.fault_injection`).

The tick contract (shared with the plant): :meth:`read` returns the feedback of the current
tick; :meth:`write_command` holds a force for one period. Time is handed in (``now_s``,
monotonic wall time) so the watchdog is testable without sleeping. A backend that simulates its
axis (``_knows_truth``) also hands the carriage's true state along with each sample, when the
driver's ``publish_true_state`` asks for it.
"""

from abc import ABC, abstractmethod
from collections import Counter
from dataclasses import dataclass
import math
from typing import Callable, Dict, Optional, Tuple

from friction_drive_axis.core.config.driver import DriverConfig, watchdog_timeout_s
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.actuator import ForceDac
from friction_drive_axis.errors import BackendError, BackendStateError, ConfigurationError
from friction_drive_axis.hardware.braking import BrakingStop, QuickStop
from friction_drive_axis.hardware.fault_injection import FAULT_PARAMETER, FaultMenu

#: a blocking wait of a backend (lockstep feedback) is cut in slices this long at most, and the
#: driver is served between them (:meth:`AxisBackend.serve_wait`) [s]
WAIT_SLICE_S = 0.002


@dataclass(frozen=True)
class TrueState:
    """A simulated carriage's true state at a sample (SI units, the encoder's frame)."""

    position_m: float       # true position, zero offset applied (comparable with the encoder)
    velocity_m_s: float     # true velocity
    friction_n: float       # pre-rolling friction force


@dataclass(frozen=True)
class Feedback:
    """One encoder sample, as the driver publishes it (SI units)."""

    position_m: float       # encoder position, zero offset applied
    velocity_m_s: float     # backward difference of consecutive samples
    counts: int             # raw encoder counts
    tick: int               # sample index since open (lockstep: k)
    applied_force_n: float  # force applied over the period that ended at this sample
    truth: Optional[TrueState] = None  # a simulated axis' true state (publish_true_state)


class AxisBackend(ABC):
    """
    One positioning axis: read the encoder, write a force command.

    :param shared: servo rate, DAC, force constant, encoder.
    :param driver: force limit, watchdog and the backend's own settings.
    """

    name = 'abstract'

    def __init__(self, shared: SharedConfig, driver: DriverConfig) -> None:
        self.shared = shared
        self.driver = driver
        self.dac = ForceDac(shared.dac_bits, shared.current_max_a, shared.force_constant_n_per_a)
        self.force_limit_n = min(driver.force_limit_n, self.dac.force_max_n)
        self.watchdog_timeout_s = watchdog_timeout_s(shared, driver)
        self.counters: Counter = Counter()
        self.fault: Optional[str] = None
        self.zero_offset_m = 0.0
        self._is_open = False
        self._enabled = False
        self._last_command_s: Optional[float] = None
        self._previous: Optional[Feedback] = None
        #: read() hands the true state along (a simulated axis with publish_true_state; set
        #: by open())
        self.publishes_truth = False
        #: called between the slices of a blocking wait (:meth:`serve_wait`): the driver serves
        #: an estop that came meanwhile; returns True when it latched a fault
        self.wait_hook: Optional[Callable[[], bool]] = None

    # -- lifecycle -----------------------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        """Tell whether the backend is open (between :meth:`open` and :meth:`close`)."""
        return self._is_open

    def open(self) -> None:  # noqa: A003 (the name python-can and files use)
        """Connect to the axis (idempotent)."""
        if not self._is_open:
            self._open()
            self._is_open = True
            self.publishes_truth = self.driver.publish_true_state and self._knows_truth()

    def close(self) -> None:
        """Zero the output and disconnect (idempotent)."""
        if self._is_open:
            self._enabled = False
            try:
                self._stop_output()
            finally:
                self._close()
                self._is_open = False

    def __enter__(self) -> 'AxisBackend':
        """Open on entering a ``with`` block."""
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        """Close on leaving a ``with`` block."""
        self.close()

    # -- enable and faults ---------------------------------------------------------------------
    @property
    def enabled(self) -> bool:
        """Tell whether commands reach the actuator."""
        return self._enabled and self.fault is None

    def enable(self, now_s: Optional[float] = None, first_command_s: float = 0.0) -> None:
        """
        Let commands through; with ``now_s`` the watchdog arms now, else at the first command.

        :param now_s: monotonic wall time of the enable [s]: a command must arrive within
            ``max(watchdog_timeout_s, first_command_s)`` of it.
        :param first_command_s: the longest wait for the first command after the enable [s].

        :raises BackendStateError: when closed or while a fault is latched.
        :raises BackendError: the device refused (``_enable``): the fault ``enable refused``
            is latched and the output stays off.
        """
        self._require_open()
        if self.fault is not None:
            raise BackendStateError(f'fault latched ({self.fault}): call reset_fault first')
        try:
            self._enable()
        except BackendError as err:
            self.trip(f'enable refused: {err}')
            raise
        self._enabled = True
        self._last_command_s = (None if now_s is None
                                else now_s + max(0.0, first_command_s - self.watchdog_timeout_s))

    def disable(self) -> None:
        """Zero the output from the next period on."""
        self._enabled = False
        self._disable()

    def trip(self, reason: str) -> None:
        """Latch a fault and zero the output now."""
        if self.fault is None:
            self.fault = reason
            self.counters['faults'] += 1
        self._enabled = False
        if self._is_open:
            self._stop_output()

    def estop(self) -> None:
        """Emergency stop: output to zero now, fault latched."""
        self.counters['estops'] += 1
        self.trip('estop')

    def reset_fault(self) -> None:
        """Clear a latched fault; the axis stays disabled until :meth:`enable`."""
        self.fault = None
        self._enabled = False
        if self._is_open:
            self._reset_fault()

    # -- the tick ------------------------------------------------------------------------------
    def read(self) -> Feedback:
        """Return the feedback of the current tick."""
        self._require_open()
        counts, tick, applied, raw_m = self._read()
        position = raw_m - self.zero_offset_m
        prev = self._previous
        if prev is not None and tick > prev.tick:
            velocity = (position - prev.position_m) / ((tick - prev.tick) * self.shared.dt_s)
        else:
            velocity = prev.velocity_m_s if prev is not None else 0.0
        truth = None
        if self.publishes_truth:
            x, v, f = self._truth()
            truth = TrueState(x - self.zero_offset_m, v, f)
        fb = Feedback(position, velocity, counts, tick, applied, truth)
        self._previous = fb
        return fb

    def serve_wait(self) -> None:
        """
        Let the driver act during a blocking wait (between slices of :data:`WAIT_SLICE_S`).

        :raises BackendStateError: the driver latched a fault meanwhile (an estop): the wait
            ends, the output is already zero.
        """
        hook = self.wait_hook
        if hook is not None and hook():
            self.counters['waits_cut'] += 1
            raise BackendStateError(f'wait ended: fault latched ({self.fault})')

    def feed_watchdog(self, now_s: float) -> None:
        """Note that a command arrived at ``now_s`` (arms the watchdog while enabled)."""
        self._last_command_s = now_s

    @property
    def watchdog_deadline_s(self) -> Optional[float]:
        """Wall time at which the watchdog trips while enabled (None: not armed)."""
        last = self._last_command_s
        return None if last is None else last + self.watchdog_timeout_s

    def check_watchdog(self, now_s: float) -> bool:
        """Trip the watchdog if enabled and no command came for the timeout; True if tripped."""
        last = self._last_command_s
        if self.enabled and last is not None and now_s - last > self.watchdog_timeout_s:
            self.counters['watchdog_trips'] += 1
            self.trip('watchdog')
            return True
        return False

    def write_command(self, force_n: float, now_s: float) -> float:
        """
        Hold a force for one period: clamp, check watchdog and enable, then write.

        :param force_n: commanded force at the carriage [N].
        :param now_s: monotonic wall time [s], for the watchdog.
        :returns: the force actually applied after clamp and DAC quantisation [N].
        """
        self._require_open()
        self.check_watchdog(now_s)
        if not math.isfinite(force_n):
            self.trip('non-finite command')
            force_n = 0.0
        lim = self.force_limit_n
        if force_n > lim or force_n < -lim:
            self.counters['clamped'] += 1
            force_n = lim if force_n > 0.0 else -lim
        if not self.enabled:
            force_n = 0.0
        self.counters['commands'] += 1
        return self._write_command(force_n)

    def set_zero(self) -> None:
        """
        Make the current encoder position read zero.

        :raises BackendStateError: while enabled (the controller would see a jump).
        """
        self._require_open()
        if self.enabled:
            raise BackendStateError('disable the axis before setting the encoder zero')
        self.zero_offset_m += self.read().position_m
        self._previous = None

    def diagnostics(self) -> Dict[str, str]:
        """Return key/values for /diagnostics: state, fault and counters."""
        out = {'backend': self.name, 'open': str(self._is_open), 'enabled': str(self.enabled),
               'fault': self.fault or '', 'zero_offset_m': repr(self.zero_offset_m)}
        out.update({k: str(v) for k, v in sorted(self.counters.items())})
        out.update(self._diagnostics())
        return out

    def _require_open(self) -> None:
        if not self._is_open:
            raise BackendStateError(f'{self.name} backend is not open')

    def quick_stop(self) -> QuickStop:
        """
        Return how this axis stops at a travel limit (the driver's servo loop runs it).

        The generic stop: the driver commands the available force against the motion until the
        carriage stands, then latches the fault (:class:`~.braking.BrakingStop`). A device with
        a quick stop of its own (a CiA 402 drive) returns a :class:`~.braking.DeviceQuickStop`.
        """
        return BrakingStop(self.shared.mass_eq_kg, self.shared.dt_s)

    # -- fault injection into a simulated device -----------------------------------------------
    def fault_menu(self) -> Optional[FaultMenu]:
        """Return the faults the backend's simulated device offers (None: no such device)."""
        return None

    def check_fault(self, name: str, value: str = '') -> None:
        """
        Check a fault to inject (``name`` ``''``: none) without injecting it.

        :raises ConfigurationError: no simulated device, an unknown fault or a bad value.
        """
        menu = self.fault_menu()
        if menu is None:
            if name:
                raise ConfigurationError(FAULT_PARAMETER, f'{name} {value}'.strip(),
                                         f"'' (the {self.name} backend has no simulated device "
                                         'to inject faults into)')
            return
        menu.check(name, value)

    def inject_fault(self, name: str, value: str = '') -> None:
        """
        Inject a fault into the simulated device (``name`` ``''``: heal what it can heal).

        :raises ConfigurationError: as :meth:`check_fault`.
        """
        self.check_fault(name, value)
        menu = self.fault_menu()
        if menu is not None:
            menu.inject(name, value)
            self.counters['injected_faults'] += bool(name)

    # -- what a backend implements -------------------------------------------------------------
    @abstractmethod
    def _open(self) -> None:
        """Connect to the hardware."""

    @abstractmethod
    def _close(self) -> None:
        """Disconnect from the hardware."""

    @abstractmethod
    def _read(self):
        """Return ``(counts, tick, applied_force_n, raw_position_m)`` of the current tick."""

    @abstractmethod
    def _write_command(self, force_n: float) -> float:
        """Write an already clamped force for one period; return the applied force [N]."""

    @abstractmethod
    def _stop_output(self) -> None:
        """Zero the actuator output immediately (estop, watchdog, close)."""

    def _enable(self) -> None:
        """Bring the device to where it applies commands (raise BackendError if it refuses)."""

    def _disable(self) -> None:
        """Take the device out of applying commands (called open or closed; never raises)."""

    def _reset_fault(self) -> None:
        """Clear the device's own fault (open; never raises: trips again if it persists)."""

    def _diagnostics(self) -> Dict[str, str]:
        """Backend-specific key/values (CAN counters, ...)."""
        return {}

    def _knows_truth(self) -> bool:
        """Tell whether the backend simulates its axis (and :meth:`_truth` answers)."""
        return False

    def _truth(self) -> Tuple[float, float, float]:
        """Return the simulated carriage's ``(position, velocity, friction force)`` now."""
        raise NotImplementedError(f'{self.name} backend does not know the true state')
