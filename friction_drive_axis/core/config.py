"""
Typed configuration of the axis: the sections shared by all nodes and one per node.

Defaults follow ``plant_model.md`` (the simulated axis) and the paper. Every value is SI and its
unit is in its name. Field declarations here generate the nodes' ROS parameters, so the
descriptions below are what ``ros2 param describe`` shows.

Cross-field rules that involve two sections live in :func:`check_driver` and
:func:`check_controller`, so the nodes validate live parameter changes with the same code that
validates a parameters file.
"""

from dataclasses import dataclass
import math
from typing import Tuple

from friction_drive_axis.core.can_config import CanConfig, check_can
from friction_drive_axis.core.errors import ConfigurationError
from friction_drive_axis.core.recorder_config import RecorderConfig
from friction_drive_axis.core.schema import param, Section, section
from friction_drive_axis.core.timebase import ns_to_s

ENCODER_PRESETS = {
    # name: (noise standard deviation [m], quantisation step [m])
    '16nm': (2.67e-9, 1.0e-9),   # the paper's 16 nm noise band read as 6 sigma peak to peak
    '1nm': (0.167e-9, 0.1e-9),
}


@dataclass(frozen=True)
class EncoderConfig(Section):
    """Linear encoder: Gaussian noise then quantisation to the resolution."""

    preset: str = param('16nm', 'Encoder preset; "custom" uses noise_std_m and resolution_m',
                        choices=('16nm', '1nm', 'custom'))
    noise_std_m: float = param(0.0, 'Noise standard deviation (preset "custom" only)', unit='m',
                               low=0.0, high=1e-6)
    resolution_m: float = param(0.0, 'Quantisation step (preset "custom" only)', unit='m',
                                low=0.0, high=1e-3)

    def check(self) -> None:
        """Allow explicit values only with the custom preset, which needs a resolution."""
        if self.preset != 'custom':
            for name in ('noise_std_m', 'resolution_m'):
                if getattr(self, name) != 0.0:
                    raise ConfigurationError(name, getattr(self, name),
                                             f'0.0 with preset {self.preset!r} '
                                             '(set encoder.preset to "custom")')
        elif self.resolution_m <= 0.0:
            raise ConfigurationError('resolution_m', self.resolution_m,
                                     '> 0.0 with preset "custom"')

    @property
    def effective(self) -> Tuple[float, float]:
        """Return (noise standard deviation [m], resolution [m]) after applying the preset."""
        if self.preset == 'custom':
            return self.noise_std_m, self.resolution_m
        return ENCODER_PRESETS[self.preset]


@dataclass(frozen=True)
class SharedConfig(Section):
    """Parameters every node shares (the ``/**`` section of a parameters file)."""

    rate_hz: float = param(2000.0, 'Servo rate', unit='Hz', low=100.0, high=20000.0)
    clock_mode: str = param('lockstep', 'lockstep: the driver waits for each command; realtime: '
                            'wall-clock timer, latest command held',
                            choices=('lockstep', 'realtime'))
    joint_name: str = param('axis', 'Name of the prismatic joint in joint_states')
    dac_bits: int = param(16, 'DAC resolution, bipolar over +-current_max_a', unit='bit',
                          low=8, high=24)
    current_max_a: float = param(3.0, 'DAC full scale current', unit='A', low=1e-3, high=100.0)
    force_constant_n_per_a: float = param(10.0, 'Nominal force constant at the contact '
                                          '(Km / r); force command to current', unit='N/A',
                                          low=1e-3, high=1e4)
    mass_eq_kg: float = param(10.2, 'Model mass M + J / r^2 used by the IMC and feed-forward',
                              unit='kg', low=1e-3, high=1e4)
    position_min_m: float = param(-0.1, 'Lower travel limit', unit='m', low=-10.0, high=10.0)
    position_max_m: float = param(0.1, 'Upper travel limit', unit='m', low=-10.0, high=10.0)
    encoder: EncoderConfig = section(EncoderConfig)

    def check(self) -> None:
        """Require ordered travel limits."""
        if self.position_min_m >= self.position_max_m:
            raise ConfigurationError('position_max_m', self.position_max_m,
                                     f'> position_min_m = {self.position_min_m!r} m')

    @property
    def period_ns(self) -> int:
        """Return the servo period in integer nanoseconds: the one time base of every node."""
        return round(1e9 / self.rate_hz)

    @property
    def dt_s(self) -> float:
        """Return the servo period in seconds, derived from :attr:`period_ns`."""
        return ns_to_s(self.period_ns)

    @property
    def force_max_n(self) -> float:
        """Return the largest force the DAC can command, ``kf * i_max``."""
        return self.force_constant_n_per_a * self.current_max_a


@dataclass(frozen=True)
class FrictionConfig(Section):
    """Pre-rolling friction at the contact (Dahl model, plant_model.md section 2)."""

    model: str = param('dahl', 'Pre-rolling friction model', choices=('dahl', 'none'))
    rolling_resistance_n: float = param(2.0, 'Rolling resistance F_r (Dahl saturation force)',
                                        unit='N', low=1e-6, high=1e4)
    initial_stiffness_n_per_m: float = param(2.0e6, 'Initial pre-rolling stiffness sigma0',
                                             unit='N/m', low=1.0, high=1e10)
    exponent: float = param(1.0, 'Dahl shape exponent n', low=0.1, high=5.0)


@dataclass(frozen=True)
class LoadConfig(Section):
    """Optional periodic load F_d(t) = A sin(2 pi f t), e.g. machining."""

    amplitude_n: float = param(0.0, 'Load amplitude (0 = off)', unit='N', low=0.0, high=1e3)
    frequency_hz: float = param(10.0, 'Load frequency', unit='Hz', low=0.0, high=1e4)


@dataclass(frozen=True)
class PlantConfig(Section):
    """The simulated two-mass friction drive (plant_model.md sections 2-4)."""

    carriage_mass_kg: float = param(10.0, 'Carriage + traction bar mass M', unit='kg',
                                    low=1e-3, high=1e4)
    rotor_inertia_kg_m2: float = param(2.0e-5, 'Rotor + roller inertia J', unit='kg m^2',
                                       low=1e-9, high=1.0)
    roller_radius_m: float = param(0.01, 'Drive roller radius r', unit='m', low=1e-4, high=1.0)
    torque_constant_n_m_per_a: float = param(0.1, 'Motor torque constant Km', unit='N m/A',
                                             low=1e-5, high=100.0)
    contact_stiffness_n_per_m: float = param(110e6, 'Tangential contact stiffness K_T '
                                             '(Mindlin, eq. 2)', unit='N/m', low=1e3, high=1e10)
    contact_damping_n_s_per_m: float = param(279.0, 'Contact damping c_T', unit='N s/m',
                                             low=0.0, high=1e6)
    viscous_damping_n_s_per_m: float = param(5.0, 'Residual viscous drag c_v', unit='N s/m',
                                             low=0.0, high=1e6)
    current_bandwidth_hz: float = param(2000.0, 'Current-loop bandwidth', unit='Hz',
                                        low=10.0, high=1e5)
    substep_max_s: float = param(250e-6, 'Longest plant sub-step (the linear part is exact; '
                                 'friction enters trapezoidally, the load at mid-step)', unit='s',
                                 low=1e-7, high=1e-2)
    initial_position_m: float = param(0.0, 'Carriage position at start', unit='m',
                                      low=-10.0, high=10.0)
    seed: int = param(1, 'Seed of the encoder-noise generator', low=0, high=2**31 - 1)
    friction: FrictionConfig = section(FrictionConfig)
    load: LoadConfig = section(LoadConfig)

    def check(self) -> None:
        """Require a periodic load slow enough for the sub-step that samples it."""
        f_max = 0.1 / self.substep_max_s
        if self.load.amplitude_n > 0.0 and self.load.frequency_hz > f_max:
            raise ConfigurationError('load.frequency_hz', self.load.frequency_hz,
                                     f'<= 0.1 / substep_max_s = {f_max:g} Hz (the load is '
                                     'sampled once per sub-step; shorten substep_max_s)')

    @property
    def rotor_mass_kg(self) -> float:
        """Return the rotor inertia referred to the roller surface, m1 = J / r^2."""
        return self.rotor_inertia_kg_m2 / self.roller_radius_m ** 2

    @property
    def force_constant_n_per_a(self) -> float:
        """Return the true force constant at the contact, kf = Km / r."""
        return self.torque_constant_n_m_per_a / self.roller_radius_m

    @property
    def tau_sys_s(self) -> float:
        """Return the system time constant of the paper's eq. (7), 2 pi sqrt(M / K_T)."""
        return 2.0 * math.pi * math.sqrt(self.carriage_mass_kg / self.contact_stiffness_n_per_m)


@dataclass(frozen=True)
class DriverConfig(Section):
    """The hardware driver node (``axis_driver``)."""

    backend: str = param('sim', 'Hardware backend', choices=('sim', 'can'), read_only=True)
    watchdog_timeout_s: float = param(0.1, 'Wall time without a command before the output is '
                                      'zeroed and a fault latched', unit='s', low=1e-3,
                                      high=10.0)
    force_limit_n: float = param(30.0, 'Force clamp applied by the driver', unit='N',
                                 low=0.0, high=1e4)
    start_enabled: bool = param(False, 'Enable the output at start-up (sim tests and demos)')
    start_subscribers: int = param(1, 'Lockstep: joint_states subscribers (the controller, a '
                                   'recorder, a test) matched before tick 0', low=1, high=64)
    diagnostics_period_s: float = param(1.0, 'Period of /diagnostics', unit='s', low=0.05,
                                        high=60.0)
    plant: PlantConfig = section(PlantConfig)
    can: CanConfig = section(CanConfig)


@dataclass(frozen=True)
class PidConfig(Section):
    """PID on position with force output (plant_model.md section 5, 2 kHz design)."""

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
                                         'and its action; -1: 0 in lockstep, 1 in realtime',
                                         low=-1, high=8)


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

    stale_timeout_s: float = param(0.05, 'Wall time without joint_states before the '
                                   'controller stops commanding', unit='s', low=1e-3,
                                   high=10.0)
    pid: PidConfig = section(PidConfig)
    imc: ImcConfig = section(ImcConfig)
    profile: ProfileConfig = section(ProfileConfig)


@dataclass(frozen=True)
class MetricsConfig(Section):
    """How step metrics are computed (shared by simulate, the sequencer and analyze_bag)."""

    baseline_s: float = param(0.02, 'Pre-step window whose mean is the step origin (>= 10 ms)',
                              unit='s', low=0.01, high=10.0)
    transient_smoothing_s: float = param(0.005, 'Centred moving average applied before the '
                                         'crossing, settling and overshoot metrics (0 = raw)',
                                         unit='s', low=0.0, high=1.0)
    settle_window_m: float = param(0.0, 'Settling half-window floor; 0 = 3 sigma of the encoder '
                                   'noise', unit='m', low=0.0, high=1e-2)
    settle_dwell_s: float = param(0.01, 'Time the position must stay inside the window',
                                  unit='s', low=0.0, high=10.0)
    steady_state_fraction: float = param(0.2, 'Final fraction of the dwell used for the '
                                         'steady state', low=0.01, high=1.0)
    resolved_sigma: float = param(3.0, 'Consecutive means must differ by this many pooled '
                                  'noise sigmas', low=0.0, high=100.0)


@dataclass(frozen=True)
class SequencerConfig(Section):
    """The step sequencer node (``step_sequencer``) and offline step plans."""

    pattern: str = param('staircase', 'Plan pattern',
                         choices=('staircase', 'reverse', 'updown', 'custom'))
    step_size_m: float = param(25e-9, 'Step size', unit='m', low=1e-12, high=1e-2)
    steps: int = param(6, 'Steps in the plan (updown: steps up, then as many down)',
                       low=1, high=10000)
    dwell_s: float = param(1.0, 'Time from one step to the next', unit='s', low=0.01,
                           high=1000.0)
    custom_steps_m: Tuple[float, ...] = param((), 'Signed step sizes for pattern "custom"',
                                              unit='m', low=-1e-2, high=1e-2)
    target_m: float = param(0.0, 'Absolute target of ~/move_to', unit='m', low=-10.0,
                            high=10.0)
    lead_s: float = param(0.05, 'How far ahead of its effective time a set-point is '
                          'published', unit='s', low=0.0, high=10.0)
    settle_timeout_s: float = param(2.0, 'Longest wait for a single step to settle', unit='s',
                                    low=0.01, high=100.0)
    metrics: MetricsConfig = section(MetricsConfig)

    def check(self) -> None:
        """Require steps for a custom plan, each non-zero, and a baseline inside the dwell."""
        if self.pattern == 'custom' and not self.custom_steps_m:
            raise ConfigurationError('custom_steps_m', self.custom_steps_m,
                                     'at least one step with pattern "custom"')
        if any(s == 0.0 for s in self.custom_steps_m):
            raise ConfigurationError('custom_steps_m', self.custom_steps_m, 'non-zero steps')
        if self.metrics.baseline_s >= self.dwell_s:
            # the step origin is the mean of the last baseline_s before the step: it must lie
            # inside the previous dwell, or it averages over the previous step's transient
            raise ConfigurationError('metrics.baseline_s', self.metrics.baseline_s,
                                     f'< dwell_s = {self.dwell_s!r} s')


@dataclass(frozen=True)
class DesignConfig(Section):
    """Contact geometry and design targets of the paper's design procedure (eqs. 1-9)."""

    young_modulus_pa: float = param(210e9, 'Young modulus of roller and bar', unit='Pa',
                                    low=1e6, high=1e13)
    poisson_ratio: float = param(0.3, 'Poisson ratio', low=0.0, high=0.5)
    friction_coefficient: float = param(0.15, 'Contact friction coefficient mu_g', low=1e-3,
                                        high=2.0)
    effective_radius_m: float = param(0.01, 'Effective radius of curvature of a contact',
                                      unit='m', low=1e-5, high=10.0)
    preload_n: float = param(370.0, 'Normal preload P_z per contact', unit='N', low=1e-3,
                             high=1e6)
    contacts: int = param(2, 'Number of contact points sharing the drive force', low=1,
                          high=16)
    geometry_factor: float = param(2.0, 'Mindlin geometry factor Phi', low=0.1, high=10.0)
    hertz_pressure_max_pa: float = param(4.0e9, 'Admissible Hertz pressure (60-70 HRC steel)',
                                         unit='Pa', low=1e6, high=1e11)
    disturbance_force_n: float = param(1.0, 'Disturbance force F_delta of eq. (1)', unit='N',
                                       low=0.0, high=1e5)
    required_resolution_m: float = param(25e-9, 'Required resolution Delta_P', unit='m',
                                         low=1e-12, high=1e-3)
    rotary_encoder_bits: int = param(12, 'Rotary encoder resolution (paper: 12 bit)',
                                     unit='bit', low=1, high=32)
    twist_angle_deg: float = param(0.0, 'Angle of an angular (twist) drive; 0 = conventional',
                                   unit='deg', low=0.0, high=89.0)
    error_budget_m: float = param(1e-9, 'Allowed deformation delta_k of eq. (9)', unit='m',
                                  low=1e-12, high=1e-3)
    servo_factor: float = param(1.0, 'f(tau_sys, tau_servo) of eqs. (8)-(9)', low=1e-3,
                                high=1e3)


def check_driver(shared: SharedConfig, driver: DriverConfig) -> None:
    """
    Cross-check the driver against the shared section.

    :raises ConfigurationError: servo period not shorter than tau_sys (paper eq. 7), a force
        limit above what the DAC can command, a start outside the travel limits, or CAN
        settings that do not fit the clock mode.
    """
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
    """Resolve ``imc.transport_delay_samples = -1`` from the clock mode."""
    if imc.transport_delay_samples >= 0:
        return imc.transport_delay_samples
    return 0 if shared.clock_mode == 'lockstep' else 1


@dataclass(frozen=True)
class AxisConfig(Section):
    """A whole parameters file: the shared section and one section per node."""

    shared: SharedConfig = section(SharedConfig)
    driver: DriverConfig = section(DriverConfig)
    controller: ControllerConfig = section(ControllerConfig)
    sequencer: SequencerConfig = section(SequencerConfig)
    recorder: RecorderConfig = section(RecorderConfig)
    design: DesignConfig = section(DesignConfig)

    def check(self) -> None:
        """Run the cross-section checks."""
        check_driver(self.shared, self.driver)
        check_controller(self.shared, self.controller)
