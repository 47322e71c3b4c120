"""
The controller's excitation for frequency responses (``excitation.*`` of ``axis_controller``).

A known signal added to the force output (the plant's FRF, and S, T and L of the loop broken at
the force input) or to the loop's reference (closed-loop responses), started and stopped with
the controller's ``~/excite`` service. The waveform is built by
:mod:`friction_drive_axis.core.control.excitation`.
"""

from dataclasses import dataclass

from friction_drive_axis.core.config.schema import param, Section
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.errors import ConfigurationError

SIGNALS = ('multisine', 'chirp', 'stepped_sine')
INPUTS = ('force', 'reference')


@dataclass(frozen=True)
class ExcitationConfig(Section):
    """A chirp, multisine or stepped sine, its amplitude, band and duration."""

    signal: str = param('multisine', 'Waveform: multisine (log-spaced lines, Schroeder phases, '
                        'periodic), chirp (logarithmic sweep) or stepped_sine (one line at a '
                        'time)', choices=SIGNALS)
    injection: str = param('force', 'Where it enters: force = added to the force output; '
                           'reference = added to the reference the loop error is formed from',
                           choices=INPUTS)
    force_amplitude_n: float = param(0.2, 'Peak of the force excitation (injection force)',
                                     unit='N', low=0.0, high=1e4)
    reference_amplitude_m: float = param(10e-9, 'Peak of the reference excitation (injection '
                                         'reference)', unit='m', low=0.0, high=1e-3)
    f_min_hz: float = param(10.0, 'Lowest excited frequency', unit='Hz', low=0.01, high=1e5)
    f_max_hz: float = param(500.0, 'Highest excited frequency (below rate_hz / 2)', unit='Hz',
                            low=0.01, high=1e5)
    duration_s: float = param(4.0, 'Length of the excitation, fades included', unit='s',
                              low=0.01, high=3600.0)
    period_s: float = param(0.5, 'multisine and stepped_sine: lines on multiples of 1 / '
                            'period_s; the analysis averages over periods of this length',
                            unit='s', low=1e-3, high=100.0)
    lines: int = param(60, 'multisine and stepped_sine: number of log-spaced lines in the band '
                       '(0: every multiple of 1 / period_s)', low=0, high=100000)
    slope: float = param(1.0, 'Spectral tilt: line (or sweep) amplitude proportional to '
                         'f^slope (1: +20 dB/decade, about 1 / |P| of a mass on a spring)',
                         low=-3.0, high=3.0)
    ramp_s: float = param(0.05, 'Raised-cosine fade in and out (bumpless on and off)',
                          unit='s', low=0.0, high=100.0)
    quiet_s: float = param(0.2, '~/excite is refused until the target has been still this '
                           'long (a step is running)', unit='s', low=0.0, high=100.0)


def check_excitation(shared: SharedConfig, config: ExcitationConfig) -> None:
    """
    Cross-check the excitation against the servo rate and the force range.

    :raises ConfigurationError: a band outside (0, rate_hz / 2) or empty, a force peak above
        the DAC's full scale, fades longer than half the duration, or a period that holds no
        line of the band.
    """
    nyquist = shared.rate_hz / 2.0
    if not config.f_max_hz < nyquist:
        raise ConfigurationError('excitation.f_max_hz', config.f_max_hz,
                                 f'< rate_hz / 2 = {nyquist!r} Hz')
    if not config.f_min_hz < config.f_max_hz:
        raise ConfigurationError('excitation.f_min_hz', config.f_min_hz,
                                 f'< excitation.f_max_hz = {config.f_max_hz!r} Hz')
    if config.force_amplitude_n > shared.force_max_n:
        raise ConfigurationError('excitation.force_amplitude_n', config.force_amplitude_n,
                                 f'<= the force limit (DAC full scale) {shared.force_max_n!r} N')
    if 2.0 * config.ramp_s > config.duration_s:
        raise ConfigurationError('excitation.ramp_s', config.ramp_s,
                                 f'<= excitation.duration_s / 2 = {config.duration_s / 2.0!r} s')
    if config.signal != 'chirp' and config.f_max_hz * config.period_s < 1.0:
        raise ConfigurationError('excitation.period_s', config.period_s,
                                 f'>= 1 / excitation.f_max_hz = {1.0 / config.f_max_hz!r} s '
                                 '(lines lie on multiples of 1 / period_s)')
