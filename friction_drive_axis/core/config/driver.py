"""The hardware driver node (``axis_driver``) and its cross-check against the shared section."""

from dataclasses import dataclass
import re
from typing import Tuple

from friction_drive_axis.core.config.can import CanConfig, check_can
from friction_drive_axis.core.config.canopen import CanopenConfig, check_canopen
from friction_drive_axis.core.config.plant import PlantConfig
from friction_drive_axis.core.config.realtime import RealtimeConfig
from friction_drive_axis.core.config.schema import param, Section, section
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.errors import ConfigurationError


_FAULT_NAME = re.compile(r'[a-z][a-z0-9_]*')


def split_fault(text: str) -> Tuple[str, str]:
    """
    Split a fault to inject, ``'NAME [VALUE]'``, into its name and value.

    :param text: e.g. ``'emcy 0x2310'``, ``'lost_sync 10'``, ``'heartbeat_loss'``; ``''`` (or
        ``'none'``) is no fault.
    :returns: ``(name, value)``, both stripped; ``('', '')`` for no fault.
    :raises ConfigurationError: a name that is not a lower-case identifier.
    """
    name, _, value = text.strip().partition(' ')
    if name in ('', 'none'):
        return '', ''
    if not _FAULT_NAME.fullmatch(name):
        raise ConfigurationError('fault', text, "'NAME [VALUE]' with a lower-case NAME, e.g. "
                                 "'emcy 0x2310' ('' = none)")
    return name, value.strip()


@dataclass(frozen=True)
class SimulatedDeviceConfig(Section):
    """Fault injection into a simulated device (the backends' simulated drive or module)."""

    fault: str = param('', "Fault to inject into the simulated device, 'NAME [VALUE]' (e.g. "
                       "'emcy 0x2310'; '' = none: heals what a device can heal); read at "
                       'start-up and live; refused by a backend without a simulated device')

    def check(self) -> None:
        """Require the ``'NAME [VALUE]'`` form."""
        split_fault(self.fault)


@dataclass(frozen=True)
class LifecycleConfig(Section):
    """The driver as a managed (lifecycle) node."""

    autostart: bool = param(True, 'Configure (open the backend) and activate at start, as '
                            "'ros2 lifecycle set' would; the activation at start enables the "
                            'output only with start_enabled (false: the driver starts '
                            'unconfigured, backend closed, and waits for configure)',
                            read_only=True)


@dataclass(frozen=True)
class DriverConfig(Section):
    """The hardware driver node (``axis_driver``)."""

    backend: str = param('sim', 'Hardware backend', choices=('sim', 'can', 'canopen'),
                         read_only=True)
    watchdog_timeout_s: float = param(0.1, 'Wall time without a command before the output is '
                                      'zeroed and a fault latched', unit='s', low=1e-3,
                                      high=10.0)
    lockstep_watchdog_timeout_s: float = param(
        2.0, 'Lockstep: the watchdog timeout is the larger of this and watchdog_timeout_s (a '
        'simulation has no axis to protect from a slow host; a CAN module keeps its own '
        'command timeout)', unit='s', low=1e-3, high=60.0)
    force_limit_n: float = param(30.0, 'Force clamp applied by the driver', unit='N',
                                 low=0.0, high=1e4)
    start_enabled: bool = param(False, 'Enable the output at start-up (sim tests and demos): '
                                'the activation of lifecycle.autostart enables it; an '
                                "explicit 'activate' always does")
    lifecycle: LifecycleConfig = section(LifecycleConfig)
    start_subscribers: int = param(1, 'Lockstep: joint_states subscribers (the controller, a '
                                   'recorder, a test) matched before tick 0', low=1, high=64)
    diagnostics_period_s: float = param(1.0, 'Period of /diagnostics', unit='s', low=0.05,
                                        high=60.0)
    publish_true_state: bool = param(True, 'Simulated backends (sim, the simulated CAN I/O '
                                     "module): publish the carriage's true state every tick on "
                                     '~/sim/true_state (off: not published)')
    plant: PlantConfig = section(PlantConfig)
    can: CanConfig = section(CanConfig)
    canopen: CanopenConfig = section(CanopenConfig)
    sim: SimulatedDeviceConfig = section(SimulatedDeviceConfig)
    realtime: RealtimeConfig = section(RealtimeConfig)


def check_driver(shared: SharedConfig, driver: DriverConfig) -> None:
    """
    Cross-check the driver against the shared section.

    :raises ConfigurationError: servo period not shorter than tau_sys (paper eq. 7), a force
        limit above what the DAC can command, a start outside the travel limits, CAN /
        CANopen settings that do not fit the clock mode and servo rate, or ``start_enabled``
        without ``lifecycle.autostart`` (nothing activates at start then).
    """
    if driver.start_enabled and not driver.lifecycle.autostart:
        raise ConfigurationError('start_enabled', True,
                                 'false with lifecycle.autostart false (the driver starts '
                                 "unconfigured; 'ros2 lifecycle set ... activate' enables "
                                 'the output)')
    tau = driver.plant.tau_sys_s
    if shared.dt_s >= tau:
        raise ConfigurationError('rate_hz', shared.rate_hz,
                                 f'> {1.0 / tau:.0f} Hz (the servo period must be shorter than '
                                 f'tau_sys = 2 pi sqrt(M/K_T) = {tau * 1e3:.3f} ms, eq. 7)')
    if driver.force_limit_n > shared.force_max_n * (1.0 + 1e-12):
        raise ConfigurationError('force_limit_n', driver.force_limit_n,
                                 f'<= force_constant_n_per_a * current_max_a = '
                                 f'{shared.force_max_n!r} N')
    x0 = driver.plant.initial_position_m
    if not shared.position_min_m <= x0 <= shared.position_max_m:
        raise ConfigurationError('plant.initial_position_m', x0,
                                 f'[position_min_m, position_max_m] = [{shared.position_min_m!r}, '
                                 f'{shared.position_max_m!r}] m')
    if driver.backend == 'can':
        check_can(shared.clock_mode, driver.can)
    elif driver.backend == 'canopen':
        check_canopen(shared, driver.canopen)


def watchdog_timeout_s(shared: SharedConfig, driver: DriverConfig) -> float:
    """Return the watchdog timeout in effect: in lockstep at least lockstep_watchdog_timeout_s."""
    if shared.clock_mode == 'lockstep':
        return max(driver.watchdog_timeout_s, driver.lockstep_watchdog_timeout_s)
    return driver.watchdog_timeout_s
