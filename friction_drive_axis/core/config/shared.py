"""
The section every node shares: the ``/**`` section of a parameters file.

Servo rate, clock mode, DAC, force constant, model mass, travel limits and the encoder.
"""

from dataclasses import dataclass
from typing import Tuple

from friction_drive_axis.core.config.schema import param, Section, section
from friction_drive_axis.errors import ConfigurationError
from friction_drive_axis.timebase import NS_PER_S, ns_to_s


#: the longest command delay a realtime loop may be configured with [servo periods]
MAX_COMMAND_DELAY_SAMPLES = 4
#: ``command_delay_samples: -1`` in separate processes (the axis_container sets 1)
SEPARATE_COMMAND_DELAY_SAMPLES = 2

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
                            'a servo thread on absolute wall-clock deadlines, each command '
                            'applied command_delay_samples after its state',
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
    command_delay_samples: int = param(
        -1, 'realtime: servo periods from publishing a state to applying the command that '
        'answers it; the driver plays every command out with this fixed delay and pays a later '
        'one back when it arrives (-1: 1 in the axis_container, 2 in separate processes)',
        low=-1, high=MAX_COMMAND_DELAY_SAMPLES)
    encoder: EncoderConfig = section(EncoderConfig)

    def check(self) -> None:
        """Require ordered travel limits and a command delay of -1 or at least one period."""
        if self.position_min_m >= self.position_max_m:
            raise ConfigurationError('position_max_m', self.position_max_m,
                                     f'> position_min_m = {self.position_min_m!r} m')
        if self.command_delay_samples == 0:
            raise ConfigurationError('command_delay_samples', 0,
                                     f'-1 (auto) or 1 .. {MAX_COMMAND_DELAY_SAMPLES} (a command '
                                     'cannot act in the period of the state it answers)')

    @property
    def period_ns(self) -> int:
        """Return the servo period in integer nanoseconds: the one time base of every node."""
        return round(NS_PER_S / self.rate_hz)

    @property
    def dt_s(self) -> float:
        """Return the servo period in seconds, derived from :attr:`period_ns`."""
        return ns_to_s(self.period_ns)

    @property
    def command_delay(self) -> int:
        """
        Return the command delay in servo periods: 0 in lockstep, else the configured one.

        ``-1`` resolves to :data:`SEPARATE_COMMAND_DELAY_SAMPLES` (what the driver plays out in
        separate processes); the ``axis_container`` gives its nodes an explicit 1.
        """
        if self.clock_mode == 'lockstep':
            return 0
        if self.command_delay_samples > 0:
            return self.command_delay_samples
        return SEPARATE_COMMAND_DELAY_SAMPLES

    @property
    def force_max_n(self) -> float:
        """Return the largest force the DAC can command, ``kf * i_max``."""
        return self.force_constant_n_per_a * self.current_max_a
