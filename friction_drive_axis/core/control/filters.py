"""
Low-pass filters run one sample at a time.

The Butterworth design is made once with ``scipy.signal.butter(..., output='sos')``; the
per-sample recursion is plain Python over the second-order sections (transposed direct form II),
because calling ``scipy.signal.sosfilt`` per sample costs ~30 us.
"""

from scipy.signal import butter  # type: ignore[import-untyped]


class SosFilter:
    """
    A cascade of second-order sections evaluated sample by sample.

    :param sos: array-like of shape (n, 6): ``[b0, b1, b2, 1, a1, a2]`` per section.
    """

    __slots__ = ('_sections', '_z')

    def __init__(self, sos) -> None:
        self._sections = [tuple(float(v) for v in row) for row in sos]
        for row in self._sections:
            if row[3] != 1.0:
                raise ValueError('second-order sections must be normalised (a0 = 1)')
        self._z = [0.0, 0.0] * len(self._sections)  # (z1, z2) per section, flat

    def reset(self, value: float = 0.0) -> None:
        """Set the state to the steady state of a constant input ``value``."""
        x = value
        for k, (b0, b1, b2, _, a1, a2) in enumerate(self._sections):
            y = x * (b0 + b1 + b2) / (1.0 + a1 + a2)
            z2 = b2 * x - a2 * y
            self._z[2 * k], self._z[2 * k + 1] = b1 * x - a1 * y + z2, z2
            x = y

    def __call__(self, x: float) -> float:
        """Filter one sample and return the output."""
        z = self._z
        k = 0
        for b0, b1, b2, _, a1, a2 in self._sections:
            y = b0 * x + z[k]
            z[k] = b1 * x - a1 * y + z[k + 1]
            z[k + 1] = b2 * x - a2 * y
            x = y
            k += 2
        return x

    @property
    def dc_gain(self) -> float:
        """Return the static gain of the cascade."""
        g = 1.0
        for b0, b1, b2, _, a1, a2 in self._sections:
            g *= (b0 + b1 + b2) / (1.0 + a1 + a2)
        return g


def butterworth_lowpass(order: int, cutoff_hz: float, rate_hz: float) -> SosFilter:
    """
    Design a digital Butterworth low-pass once and return its per-sample filter.

    :param order: filter order (1 or 2 in the IMC; any order works).
    :param cutoff_hz: -3 dB frequency.
    :param rate_hz: sample rate; the cut-off must lie below the Nyquist frequency.
    """
    if not 0.0 < cutoff_hz < rate_hz / 2.0:
        raise ValueError(f'cut-off {cutoff_hz!r} Hz must lie in (0, {rate_hz / 2.0!r}) Hz')
    return SosFilter(butter(order, cutoff_hz, btype='low', output='sos', fs=rate_hz))
