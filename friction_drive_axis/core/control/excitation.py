"""
Excitation signals for frequency responses, played one sample at a time by the controller.

:func:`excitation_waveform` builds the whole signal once, when ``~/excite`` starts it (numpy,
outside the servo tick): unit peak, times the amplitude, faded in and out with a raised cosine
of ``ramp_s`` so that switching it on and off is bumpless.

* ``multisine``: ``lines`` log-spaced frequencies on multiples of ``1 / period_s`` in
  ``[f_min_hz, f_max_hz]`` (every multiple with ``lines = 0``), amplitudes tilted by
  ``slope`` (``f^slope``: the excitation a plant falling with frequency needs), Schroeder
  phases (a low crest factor), periodic with ``period_s``: an analysis over whole periods has
  no leakage;
* ``chirp``: a logarithmic sweep from ``f_min_hz`` to ``f_max_hz`` over the duration between the
  fades (constant amplitude);
* ``stepped_sine``: the same lines as the multisine, one at a time, each for a whole number of
  periods (the duration shared equally).

:class:`ExcitationPlayer` is the part in the tick: :meth:`~ExcitationPlayer.sample` returns the
next sample, :meth:`~ExcitationPlayer.stop` fades out from wherever the signal is (bumpless),
:meth:`~ExcitationPlayer.cancel` ends it at once (the output went off).
"""

import math
from typing import List

from friction_drive_axis.core.config.excitation import ExcitationConfig
import numpy as np


def excitation_lines_hz(config: ExcitationConfig) -> np.ndarray:
    """
    Return the line frequencies of a multisine or stepped sine [Hz].

    Multiples of ``1 / period_s`` inside the band; with ``lines > 0`` the multiples closest to
    ``lines`` log-spaced frequencies (fewer where the grid is coarser than the spacing).
    """
    df = 1.0 / config.period_s
    grid = np.arange(math.ceil(config.f_min_hz / df - 1e-9),
                     math.floor(config.f_max_hz / df + 1e-9) + 1) * df
    if config.lines == 0 or len(grid) <= config.lines:
        return grid
    wanted = np.geomspace(grid[0], grid[-1], config.lines)
    return np.unique(np.round(wanted / df)) * df


def _fades(n: int, ramp: int) -> np.ndarray:
    env = np.ones(n)
    if ramp > 0:
        rise = 0.5 - 0.5 * np.cos(np.pi * np.arange(ramp) / ramp)
        env[:ramp] = rise
        env[n - ramp:] = rise[::-1]
    return env


def excitation_waveform(config: ExcitationConfig, rate_hz: float, amplitude: float) -> List[float]:
    """
    Return every sample of the excitation, fades included.

    :param config: signal, band, duration, period, lines and fade.
    :param rate_hz: the servo rate (one value per sample).
    :param amplitude: the peak [N for the force input, m for the reference].
    """
    n = max(1, round(config.duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    ramp = min(round(config.ramp_s * rate_hz), n // 2)
    if config.signal == 'chirp':
        f0, f1 = config.f_min_hz, config.f_max_hz
        t_sweep = max((n - 2 * ramp) / rate_hz, 1.0 / rate_hz)
        tau = np.clip(t - ramp / rate_hz, 0.0, t_sweep)
        k = math.log(f1 / f0) / t_sweep
        freq = f0 * np.exp(k * tau)  # the instantaneous frequency
        wave = (freq / f1) ** config.slope * np.sin(
            2.0 * np.pi * f0 * (np.expm1(k * tau) / k + (t - ramp / rate_hz - tau)))
    else:
        lines = excitation_lines_hz(config)
        if config.signal == 'multisine':
            count = len(lines)
            phases = -np.pi * np.arange(1, count + 1) * np.arange(count) / count  # Schroeder
            period = round(config.period_s * rate_hz)
            tp = np.arange(period) / rate_hz
            weights = (lines / lines[-1]) ** config.slope
            one = (weights[:, None] * np.sin(2.0 * np.pi * lines[:, None] * tp[None, :]
                                             + phases[:, None])).sum(axis=0)
            wave = np.resize(one / np.max(np.abs(one)), n)
        else:
            periods = max(1, int(n / round(config.period_s * rate_hz) / len(lines)))
            dwell = periods * round(config.period_s * rate_hz)
            index = np.minimum(np.arange(n) // dwell, len(lines) - 1)
            wave = (lines[index] / lines[-1]) ** config.slope * np.sin(
                2.0 * np.pi * lines[index] * t)
    return [float(v) for v in amplitude * wave * _fades(n, ramp)]


class ExcitationPlayer:
    """
    Plays an excitation sample by sample; fades out on :meth:`stop`.

    Idle until :meth:`start`; the controller adds :attr:`value` to its force output or to its
    reference (:attr:`on_reference`).
    """

    __slots__ = ('_samples', '_k', '_n', '_fade_left', '_fade_len', 'active', 'on_reference',
                 'value', 'reason')

    def __init__(self) -> None:
        self._samples: List[float] = []
        self._k = 0
        self._n = 0
        self._fade_left = -1
        self._fade_len = 0
        self.active = False
        #: the excitation is added to the reference (else to the force output)
        self.on_reference = False
        #: the sample returned last (0 when idle)
        self.value = 0.0
        #: why the last excitation ended ('' while one plays or none has)
        self.reason = ''

    def start(self, samples: List[float], on_reference: bool, fade_samples: int) -> None:
        """Play ``samples`` from the next update on; a stop fades out over ``fade_samples``."""
        self._samples = samples
        self._k = 0
        self._n = len(samples)
        self._fade_left = -1
        self._fade_len = max(1, fade_samples)
        self.on_reference = on_reference
        self.active = self._n > 0
        self.reason = ''

    def stop(self, reason: str = 'stopped') -> None:
        """Fade out from the current sample (bumpless); nothing happens when idle."""
        if self.active and self._fade_left < 0:
            self._fade_left = self._fade_len
            self.reason = reason

    def cancel(self, reason: str = 'cancelled') -> None:
        """End at once (the output is off or the loop was re-initialised)."""
        if self.active:
            self.reason = reason
        self.active = False
        self.value = 0.0

    def sample(self) -> float:
        """Return this sample's value and advance; 0 and inactive once the signal is over."""
        k = self._k
        if not self.active or k >= self._n:
            if self.active and not self.reason:
                self.reason = 'completed'
            self.active = False
            self.value = 0.0
            return 0.0
        v = self._samples[k]
        left = self._fade_left
        if left >= 0:
            v *= 0.5 - 0.5 * math.cos(math.pi * left / self._fade_len)
            if left == 0:
                self._n = k + 1  # this sample (zero) is the last
            self._fade_left = left - 1
        self._k = k + 1
        self.value = v
        return v
