"""The PID + IMC controller node (``axis_controller``) and its cross-checks."""

from dataclasses import dataclass
from typing import Mapping

from friction_drive_axis.core.config.excitation import check_excitation, ExcitationConfig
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

    enabled: bool = param(False, 'Add the IMC compensation to the PID output (the shipped '
                          "default is the quiet mode 'pid+friction' instead; see README)")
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
    rest_cutoff_hz: float = param(0.0, 'Scheduled IMC: cut-off at rest; cutoff_hz is used '
                                  'while a move is under way (0 = no scheduling)', unit='Hz',
                                  low=0.0, high=1e5)
    move_hold_s: float = param(
        0.15, 'Scheduled IMC: time after a target change during which the move cut-off is held',
        unit='s', low=0.0, high=10.0)
    blend_up_s: float = param(
        0.002, 'Scheduled IMC: cross-fade time rest -> move', unit='s', low=0.0, high=1.0)
    blend_down_s: float = param(
        0.05, 'Scheduled IMC: cross-fade time move -> rest', unit='s', low=0.0, high=1.0)


@dataclass(frozen=True)
class FrictionCompConfig(Section):
    """The controller's own pre-rolling (Dahl) model: feed-forward and stiffness integrator."""

    feedforward: bool = param(True, 'Add the Dahl force of the nominal trajectory (a noise-free '
                              'copy of the PID loop on the rigid mass) to the command')
    stiffness_n_per_m: float = param(2.0e6, 'Model sigma0 (configured or identified)',
                                     unit='N/m', low=1.0, high=1e10)
    rolling_resistance_n: float = param(2.0, 'Model F_r (configured or identified)', unit='N',
                                        low=1e-6, high=1e4)
    exponent: float = param(1.0, 'Model Dahl exponent n', low=0.1, high=5.0)
    integral_gain_n_per_m_s: float = param(
        2.5e8, 'Stiffness integrator on (nominal trajectory - measured position), scaled by the '
        "model's small-signal stiffness: rejects loads using the pre-rolling spring as the "
        'plant; suspended while the IMC is engaged; needs the friction spring (0 = off)',
        unit='N/(m s)',
        low=0.0, high=1e10)
    scale_velocity_m_s: float = param(
        1e-5, 'Stiffness integrator: model velocity above which its gain follows the stiffness '
        'in the direction of motion (1 - F/F_r, 0 once rolling) instead of the at-rest mean '
        '(1)', unit='m/s', low=1e-9, high=1.0)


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
    #: the signal ``~/excite`` adds (:mod:`friction_drive_axis.core.config.excitation`)
    excitation: ExcitationConfig = section(ExcitationConfig)
    stale_timeout_s: float = param(0.05, 'Wall time without joint_states before the '
                                   'controller stops commanding', unit='s', low=1e-3,
                                   high=10.0)
    setpoint_horizon_s: float = param(60.0, 'Farthest a set-point may take effect after the '
                                      'last sample computed (later ones are refused)',
                                      unit='s', low=1e-3, high=3600.0)
    following_error_max_m: float = param(20e-6, 'Following error (reference - position) '
                                         'beyond which the controller faults: output zero '
                                         'until ~/reset or the next enable; 0 = off',
                                         unit='m', low=0.0, high=1.0)
    pid: PidConfig = section(PidConfig)
    imc: ImcConfig = section(ImcConfig)
    friction: FrictionCompConfig = section(FrictionCompConfig)
    dac_noise_shaping: bool = param(True, 'First-order error feedback of the DAC quantisation '
                                    '(the command carries the last quantisation error): moves '
                                    "the DAC's error to high frequency, where the mass filters "
                                    'it; one LSB is 0.46 nm on the pre-rolling spring at rest')
    profile: ProfileConfig = section(ProfileConfig)


def check_controller(shared: SharedConfig, controller: ControllerConfig) -> None:
    """
    Cross-check the controller against the shared section.

    :raises ConfigurationError: an IMC cut-off at or above a quarter of the servo rate, a
        back-calculation tracking time shorter than the servo period, an excitation outside
        the servo rate's band or the force range (:func:`check_excitation`), or an inconsistent
        quiet mode (:func:`check_quiet_modes`).
    """
    if controller.imc.cutoff_hz >= shared.rate_hz / 4.0:
        raise ConfigurationError('imc.cutoff_hz', controller.imc.cutoff_hz,
                                 f'< rate_hz / 4 = {shared.rate_hz / 4.0!r} Hz')
    check_quiet_modes(shared, controller)
    pid = controller.pid
    if pid.anti_windup == 'back_calculation' and pid.tracking_time_s < shared.dt_s:
        # the integrator's tracking pole is 1 - dt / Tt: oscillating below dt, unstable < dt/2
        raise ConfigurationError('pid.tracking_time_s', pid.tracking_time_s,
                                 f'>= the servo period {shared.dt_s!r} s with back_calculation')
    check_excitation(shared, controller.excitation)


def check_quiet_modes(shared: SharedConfig, controller: ControllerConfig) -> None:
    """
    Cross-check the scheduled IMC and the friction model's feed-forward and integrator.

    The stiffness integrator beside an enabled IMC is not refused: the IMC cancels the
    pre-rolling spring the integrator needs as its plant, so the integrator is suspended while
    the IMC is engaged (``AxisController``).

    :raises ConfigurationError: a rest cut-off at or above a quarter of the servo rate, a move
        hold shorter than its blend, or an integrator gain whose pole on the spring
        ``1 - k2 dt / sigma0`` passes 0.5.
    """
    imc = controller.imc
    if imc.rest_cutoff_hz >= shared.rate_hz / 4.0:
        raise ConfigurationError('imc.rest_cutoff_hz', imc.rest_cutoff_hz,
                                 f'< rate_hz / 4 = {shared.rate_hz / 4.0!r} Hz')
    if imc.rest_cutoff_hz > 0.0 and imc.move_hold_s < imc.blend_up_s:
        raise ConfigurationError('imc.move_hold_s', imc.move_hold_s,
                                 f'>= blend_up_s = {imc.blend_up_s!r} s')
    fr = controller.friction
    if fr.integral_gain_n_per_m_s * shared.dt_s > 0.5 * fr.stiffness_n_per_m:
        raise ConfigurationError('friction.integral_gain_n_per_m_s', fr.integral_gain_n_per_m_s,
                                 f'<= 0.5 stiffness_n_per_m / dt = '
                                 f'{0.5 * fr.stiffness_n_per_m / shared.dt_s!r} N/(m s)')


def transport_delay_samples(shared: SharedConfig, imc: ImcConfig) -> int:
    """Resolve ``imc.transport_delay_samples = -1``: the loop's command delay (0 in lockstep)."""
    if imc.transport_delay_samples >= 0:
        return imc.transport_delay_samples
    return shared.command_delay


#: what each named controller mode sets on top of the configured controller (keys of the
#: controller section, flat). Every mode names the switches (IMC, friction feed-forward,
#: stiffness integrator, noise shaping), so switching between modes is one complete, validated
#: change; the IMC cut-offs are set only by the modes that change them (so 'pid+imc' keeps the
#: configured ones)
_QUIET_OFF = {'imc.enabled': False, 'friction.feedforward': False,
              'friction.integral_gain_n_per_m_s': 0.0, 'dac_noise_shaping': False}
CONTROLLER_MODES = {
    # PID alone
    'pid': dict(_QUIET_OFF),
    # the paper's IMC at 300 Hz
    'pid+imc': {**_QUIET_OFF, 'imc.enabled': True},
    # (1) IMC at 300 Hz for 150 ms after a target change, 40 Hz at rest, cross-faded
    'pid+sched': {**_QUIET_OFF, 'imc.enabled': True, 'imc.rest_cutoff_hz': 40.0},
    # (2) Dahl feed-forward on the nominal trajectory + IMC at 40 Hz on what it misses
    'ff+dob': {**_QUIET_OFF, 'imc.enabled': True, 'imc.cutoff_hz': 40.0,
               'friction.feedforward': True},
    # (3) Dahl feed-forward + stiffness integrator, no observer
    'ff+ki': {**_QUIET_OFF, 'friction.feedforward': True,
              'friction.integral_gain_n_per_m_s': 2.0e8},
    # (4) = (3) with a stronger integrator and DAC noise shaping: the shipped default
    'pid+friction': {**_QUIET_OFF, 'friction.feedforward': True,
                     'friction.integral_gain_n_per_m_s': 2.5e8, 'dac_noise_shaping': True},
}

#: the controller parameters that tell the modes apart (the sequencer follows them)
MODE_KEYS = ('imc.enabled', 'imc.cutoff_hz', 'imc.rest_cutoff_hz', 'friction.feedforward',
             'friction.integral_gain_n_per_m_s', 'dac_noise_shaping')
_MODE_DEFAULTS = {'imc.cutoff_hz': 300.0, 'imc.rest_cutoff_hz': 0.0}


def controller_mode_name(values: Mapping[str, object]) -> str:
    """
    Return the name of the mode whose settings ``values`` (MODE_KEYS) are; 'custom' if none.

    A key a mode does not set must have its default value (the IMC cut-offs 300 and 0 Hz).
    """
    for name, mode in CONTROLLER_MODES.items():
        if all(values.get(k) == mode.get(k, _MODE_DEFAULTS.get(k)) for k in MODE_KEYS):
            return name
    return 'custom'
