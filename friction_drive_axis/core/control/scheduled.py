"""
The scheduled IMC observer filter (issue 18): a high cut-off in a move, a low one at rest.

Two Butterworth filters run on the same modelling error, always, so either output is current
when it takes over; the output is cross-faded between them, so the hand-over has no step: it
moves by at most ``|move - rest| / blend samples`` per sample on top of the filters' own motion.
"""

from friction_drive_axis.core.config.controller import ImcConfig
from friction_drive_axis.core.control.filters import butterworth_lowpass


class ScheduledFilter:
    """
    Cross-fade two filters on the same input between a move and a rest cut-off.

    The move cut-off (``cutoff_hz``) holds for ``move_hold_s`` after a target change, reached
    within ``blend_up_s``; the rest cut-off (``rest_cutoff_hz``) otherwise, faded to within
    ``blend_down_s``.

    :param config: the IMC section (cut-offs, order, hold and blend times).
    :param rate_hz: servo rate.
    """

    __slots__ = ('_move', '_rest', '_lam', '_up', '_down', '_hold', '_left')

    def __init__(self, config: ImcConfig, rate_hz: float) -> None:
        self._move = butterworth_lowpass(config.order, config.cutoff_hz, rate_hz)
        self._rest = butterworth_lowpass(config.order, config.rest_cutoff_hz, rate_hz)
        self._up = 1.0 / max(1.0, config.blend_up_s * rate_hz)
        self._down = 1.0 / max(1.0, config.blend_down_s * rate_hz)
        self._hold = round(config.move_hold_s * rate_hz)
        self._lam = 0.0
        self._left = 0

    def reset(self, value: float = 0.0) -> None:
        """Both filters to the steady state of ``value``; at rest."""
        self._move.reset(value)
        self._rest.reset(value)
        self._lam = 0.0
        self._left = 0

    def begin_move(self) -> None:
        """Start a move (the target changed): hold the move cut-off for ``move_hold_s``."""
        self._left = self._hold

    @property
    def weight(self) -> float:
        """Return the weight of the move filter (0 at rest, 1 during a move)."""
        return self._lam

    def __call__(self, x: float) -> float:
        """Filter one sample with both and return the cross-faded output."""
        hi = self._move(x)
        lo = self._rest(x)
        if self._left > 0:
            self._left -= 1
            lam = self._lam + self._up
            self._lam = lam if lam < 1.0 else 1.0
        else:
            lam = self._lam - self._down
            self._lam = lam if lam > 0.0 else 0.0
        return lo + self._lam * (hi - lo)
