"""
The simulated axis: the two-mass drive, its pre-rolling friction and an optional load.

The model and its defaults are described in ``doc/plant_model.md``.
"""

from dataclasses import dataclass
import math

from friction_drive_axis.core.config.schema import param, Section, section
from friction_drive_axis.errors import ConfigurationError


#: the share of the pre-rolling mode's physical damping the friction coupling may add
COUPLING_DAMPING_SHARE = 0.2
#: the numerical damping ratio allowed however small the physical damping
COUPLING_DAMPING_FLOOR = 1e-5


@dataclass(frozen=True)
class FrictionConfig(Section):
    """Pre-rolling friction at the contact (Dahl model, ``doc/plant_model.md`` section 2)."""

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
    """The simulated two-mass friction drive (``doc/plant_model.md`` sections 2-4)."""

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
                                 'friction enters trapezoidally, the load at mid-step); at most '
                                 'substep_bound_s (273 us with the defaults)', unit='s',
                                 low=1e-7, high=1e-2)
    initial_position_m: float = param(0.0, 'Carriage position at start', unit='m',
                                      low=-10.0, high=10.0)
    seed: int = param(1, 'Seed of the encoder-noise generator', low=0, high=2**31 - 1)
    friction: FrictionConfig = section(FrictionConfig)
    load: LoadConfig = section(LoadConfig)

    def check(self) -> None:
        """
        Require a sub-step the friction coupling integrates accurately, and a slow enough load.

        See :attr:`substep_bound_s`.
        """
        bound = self.substep_bound_s
        if self.substep_max_s > bound:
            raise ConfigurationError(
                'substep_max_s', self.substep_max_s,
                f'<= {bound:.3g} s (the trapezoidal friction coupling damps the pre-rolling '
                f'mode, w = sqrt(sigma0 / M_eq) = {self.pre_rolling_rad_s:.0f} rad/s, by '
                f'(w h)^3 / 16; allowed: {100 * COUPLING_DAMPING_SHARE:g} % of its viscous '
                f'damping ratio {self.pre_rolling_damping_ratio:.2g} (at least '
                f'{COUPLING_DAMPING_FLOOR:g}); see doc/plant_model.md section 4)')
        f_max = 0.1 / self.substep_max_s
        if self.load.amplitude_n > 0.0 and self.load.frequency_hz > f_max:
            raise ConfigurationError('load.frequency_hz', self.load.frequency_hz,
                                     f'<= 0.1 / substep_max_s = {f_max:g} Hz (the load is '
                                     'sampled once per sub-step; shorten substep_max_s)')

    @property
    def pre_rolling_rad_s(self) -> float:
        """Return the pre-rolling mode, ``sqrt(sigma0 / M_eq)``: carriage and rotor on sigma0."""
        return math.sqrt(self.friction.initial_stiffness_n_per_m
                         / (self.carriage_mass_kg + self.rotor_mass_kg))

    @property
    def pre_rolling_damping_ratio(self) -> float:
        """Return the pre-rolling mode's viscous damping ratio, ``c_v / (2 sqrt(s0 M_eq))``."""
        m_eq = self.carriage_mass_kg + self.rotor_mass_kg
        return self.viscous_damping_n_s_per_m / (
            2.0 * math.sqrt(self.friction.initial_stiffness_n_per_m * m_eq))

    @property
    def substep_bound_s(self) -> float:
        """
        Return the longest sub-step the friction coupling integrates accurately [s].

        The linear part is exact; the friction force enters as the mean of its values at the
        sub-step's start and predicted end. On the pre-rolling spring (the carriage and the
        rotor, M_eq, on sigma0: ``w = sqrt(sigma0 / M_eq)``, 443 rad/s or 70 Hz) this
        predictor-corrector adds a numerical damping ratio ``(w h)^3 / 16`` (the eigenvalues of
        its step map), while the mode's physical damping is small (the viscous drag's ratio
        ``c_v / (2 sqrt(sigma0 M_eq))`` = 5.5e-4): a free carriage would ring down too fast.
        The bound keeps the numerical damping at :data:`COUPLING_DAMPING_SHARE` of the
        physical one (at least :data:`COUPLING_DAMPING_FLOOR`): ``h <= (16 share zeta)^(1/3) /
        w``, 273 us with the defaults, next to the contact mode's 265 us period. Without
        friction: no bound (infinite).
        """
        if self.friction.model == 'none':
            return math.inf
        zeta = max(COUPLING_DAMPING_SHARE * self.pre_rolling_damping_ratio,
                   COUPLING_DAMPING_FLOOR)
        return (16.0 * zeta) ** (1.0 / 3.0) / self.pre_rolling_rad_s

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
