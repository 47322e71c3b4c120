"""The PID + IMC controller node (``axis_controller``) and its cross-checks."""

from dataclasses import dataclass

from friction_drive_axis.core.config.realtime import RealtimeConfig
from friction_drive_axis.core.config.schema import param, Section, section
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.errors import ConfigurationError


@dataclass(frozen=True)
class PidConfig(Section):
    """PID on position with force output (2 kHz design, ``doc/plant_model.md`` section 5)."""

    kp_n_per_m: float = param(2.36e5, 'Proportional gain', unit='N/m', low=0.0, high=1e10)
    ki_n_per_m_s: float = param(4.45e6, 'Integral gain', unit='N/(m s)', low=0.0, high=1e13)
    kd_n_s_per_m: float = param(2720.0, 'Derivative gain (on the measurement)', unit='N s/m',
                                low=0.0, high=1e8)
    derivative_filter_s: float = param(0.68e-3, 'Time constant of the derivative low-pass',
                                       unit='s', low=0.0, high=1.0)
    setpoint_weight: float = param(0.7, 'Set-point weight b of the proportional term',
                                   low=0.0, high=1.0)
    anti_windup: str = param('back_calculation', 'Integrator anti-windup strategy',
                             choices=('none', 'clamping', 'back_calculation'))
    tracking_time_s: float = param(24.7e-3, 'Back-calculation tracking time constant Tt',
                                   unit='s', low=1e-6, high=100.0)
    velocity_feedforward_n_s_per_m: float = param(0.0, 'Force per reference velocity',
                                                  unit='N s/m', low=0.0, high=1e6)
    acceleration_feedforward_kg: float = param(0.0, 'Force per reference acceleration '
                                               '(mass_eq_kg for full feed-forward)', unit='kg',
                                               low=0.0, high=1e4)


@dataclass(frozen=True)
class ImcConfig(Section):
    """The paper's IMC compensator: an acceleration-level disturbance observer."""

    enabled: bool = param(True, 'Add the IMC compensation to the PID output')
    cutoff_hz: float = param(300.0, 'Butterworth cut-off of the modelling-error filter; must '
                             'sit well above the servo bandwidth (see README)', unit='Hz',
                             low=0.1, high=1e5)
    order: int = param(2, 'Butterworth order', low=1, high=2)
    warmup_s: float = param(0.05, 'Compensation held at zero while the filter settles',
                            unit='s', low=0.0, high=10.0)
    limit_n: float = param(10.0, 'Clamp of the compensation force', unit='N', low=0.0,
                           high=1e4)
    model_input: str = param('applied', 'Forces that drive the model: applied = the force the '
                             'driver reports it applied (joint_states effort), command = own '
                             'commands delayed by transport_delay_samples',
                             choices=('applied', 'command'))
    transport_delay_samples: int = param(-1, 'model_input command: samples between a command '
                                         'and its action; -1: 0 in lockstep, '
                                         'command_delay_samples in realtime', low=-1, high=8)


@dataclass(frozen=True)
class ProfileConfig(Section):
    """Reference motion profile toward a new target (0 = step straight to it)."""

    max_velocity_m_s: float = param(0.0, 'Velocity limit of the reference (0 = none)',
                                    unit='m/s', low=0.0, high=10.0)
    max_acceleration_m_s2: float = param(0.0, 'Acceleration limit of the reference (0 = none)',
                                         unit='m/s^2', low=0.0, high=1e4)


@dataclass(frozen=True)
class ControllerConfig(Section):
    """The PID + IMC controller node (``axis_controller``)."""

    realtime: RealtimeConfig = section(RealtimeConfig)
    stale_timeout_s: float = param(0.05, 'Wall time without joint_states before the '
                                   'controller stops commanding', unit='s', low=1e-3,
                                   high=10.0)
    pid: PidConfig = section(PidConfig)
    imc: ImcConfig = section(ImcConfig)
    profile: ProfileConfig = section(ProfileConfig)


def check_controller(shared: SharedConfig, controller: ControllerConfig) -> None:
    """
    Cross-check the controller against the shared section.

    :raises ConfigurationError: an IMC cut-off at or above a quarter of the servo rate, or a
        back-calculation tracking time shorter than the servo period.
    """
    if controller.imc.cutoff_hz >= shared.rate_hz / 4.0:
        raise ConfigurationError('imc.cutoff_hz', controller.imc.cutoff_hz,
                                 f'< rate_hz / 4 = {shared.rate_hz / 4.0!r} Hz')
    pid = controller.pid
    if pid.anti_windup == 'back_calculation' and pid.tracking_time_s < shared.dt_s:
        # the integrator's tracking pole is 1 - dt / Tt: oscillating below dt, unstable < dt/2
        raise ConfigurationError('pid.tracking_time_s', pid.tracking_time_s,
                                 f'>= the servo period {shared.dt_s!r} s with back_calculation')


def transport_delay_samples(shared: SharedConfig, imc: ImcConfig) -> int:
    """Resolve ``imc.transport_delay_samples = -1``: the loop's command delay (0 in lockstep)."""
    if imc.transport_delay_samples >= 0:
        return imc.transport_delay_samples
    return shared.command_delay
