"""
Pre-rolling friction models behind one small interface.

The plant takes the friction force over a sub-step as the mean of its start value and the value
after the predicted displacement (:meth:`FrictionModel.force_after`, trapezoidal coupling), then
advances the model by the sub-step's displacement (:meth:`FrictionModel.advance`). A model is a
function of the displacement path only (no time), which is what rolling-contact pre-rolling is;
LuGre or Maxwell-slip models fit the same interface.
"""

from abc import ABC, abstractmethod
import math

from friction_drive_axis.core.config.plant import FrictionConfig


class FrictionModel(ABC):
    """Friction force opposing carriage motion, advanced by displacement increments."""

    @property
    @abstractmethod
    def force_n(self) -> float:
        """Return the friction force [N]; positive opposes positive motion."""

    @abstractmethod
    def advance(self, dx_m: float) -> float:
        """Advance by a displacement increment and return the new force [N]."""

    @abstractmethod
    def force_after(self, dx_m: float) -> float:
        """Return the force after a displacement increment, without advancing [N]."""

    @abstractmethod
    def reset(self) -> None:
        """Return to the virgin, force-free state."""


class NoFriction(FrictionModel):
    """The frictionless plant (the nominal run that Delta-t is measured against)."""

    @property
    def force_n(self) -> float:
        """Return zero."""
        return 0.0

    def advance(self, dx_m: float) -> float:
        """Advance nothing: the force stays zero."""
        return 0.0

    def force_after(self, dx_m: float) -> float:
        """Return zero."""
        return 0.0

    def reset(self) -> None:
        """Reset nothing."""


class DahlFriction(FrictionModel):
    """
    Dahl pre-rolling spring: ``dF/dx = sigma0 (1 - sgn(dx) F / F_r)^n``.

    A hysteretic nonlinear spring that saturates at the rolling resistance F_r; right after a
    reversal its local stiffness is up to twice sigma0. Advanced in closed form over each
    increment, with ``w = 1 - sgn(dx) F / F_r``:

    * n = 1: ``w <- w exp(-sigma0 |dx| / F_r)``,
    * n != 1: ``w <- (w^(1-n) + (n-1) sigma0 |dx| / F_r)^(1/(1-n))``,

    exact for a monotone increment and stable for any increment size (``doc/plant_model.md``,
    section 4).

    :param rolling_resistance_n: F_r.
    :param initial_stiffness_n_per_m: sigma0.
    :param exponent: n.
    """

    def __init__(self, rolling_resistance_n: float, initial_stiffness_n_per_m: float,
                 exponent: float = 1.0) -> None:
        if rolling_resistance_n <= 0.0 or initial_stiffness_n_per_m <= 0.0 or exponent <= 0.0:
            raise ValueError('Dahl parameters must be positive')
        self.rolling_resistance_n = rolling_resistance_n
        self.initial_stiffness_n_per_m = initial_stiffness_n_per_m
        self.exponent = exponent
        self._k = initial_stiffness_n_per_m / rolling_resistance_n
        self._f = 0.0

    @property
    def force_n(self) -> float:
        """Return the pre-rolling force [N]."""
        return self._f

    def advance(self, dx_m: float) -> float:
        """Advance in closed form by ``dx_m`` and return the new force."""
        self._f = self.force_after(dx_m)
        return self._f

    def force_after(self, dx_m: float) -> float:
        """Return the force after ``dx_m`` in closed form, without advancing."""
        if dx_m == 0.0:
            return self._f
        fr = self.rolling_resistance_n
        s = 1.0 if dx_m > 0.0 else -1.0
        w = 1.0 - s * self._f / fr
        if w < 0.0:  # |F| can only exceed F_r through round-off
            w = 0.0
        n = self.exponent
        if n == 1.0:
            w *= math.exp(-self._k * abs(dx_m))
        elif w > 0.0:
            base = w ** (1.0 - n) + (n - 1.0) * self._k * abs(dx_m)
            w = base ** (1.0 / (1.0 - n)) if base > 0.0 else 0.0  # n < 1 saturates exactly
        return s * fr * (1.0 - w)

    def reset(self) -> None:
        """Forget the displacement history."""
        self._f = 0.0

    def set_force(self, force_n: float) -> None:
        """Set the state to ``force_n``, limited to just inside ``(-F_r, F_r)``."""
        lim = 0.999 * self.rolling_resistance_n
        self._f = lim if force_n > lim else -lim if force_n < -lim else force_n

    def local_stiffness_n_per_m(self, direction: float) -> float:
        """Return dF/dx for motion in ``direction`` (sign) from the current state."""
        w = 1.0 - math.copysign(1.0, direction) * self._f / self.rolling_resistance_n
        return self.initial_stiffness_n_per_m * max(w, 0.0) ** self.exponent


def make_friction(config: FrictionConfig) -> FrictionModel:
    """Build the friction model a :class:`FrictionConfig` names."""
    if config.model == 'none':
        return NoFriction()
    return DahlFriction(config.rolling_resistance_n, config.initial_stiffness_n_per_m,
                        config.exponent)
