"""
Force command -> current -> N-bit DAC code, and back: one quantiser for every user.

The plant, the controller's internal model (the IMC needs the force that was *applied*) and the
CAN codec all quantise with this class, so the three agree to the bit.
"""

from dataclasses import dataclass, field


@dataclass(frozen=True)
class ForceDac:
    """
    Bipolar N-bit DAC over +-``current_max_a`` behind a force constant.

    Codes are signed integers in ``[-2**(N-1), 2**(N-1) - 1]``; one code is
    ``lsb_a = 2 * current_max_a / 2**N`` of current, ``lsb_n = kf * lsb_a`` of force.

    :param bits: DAC resolution N.
    :param current_max_a: full-scale current.
    :param force_constant_n_per_a: nominal force constant kf converting force to current.
    """

    bits: int
    current_max_a: float
    force_constant_n_per_a: float
    # derived in __post_init__ (declared, so a compiled build knows them)
    lsb_a: float = field(init=False, repr=False, compare=False)
    lsb_n: float = field(init=False, repr=False, compare=False)
    _inv_lsb_n: float = field(init=False, repr=False, compare=False)
    code_min: int = field(init=False, repr=False, compare=False)
    code_max: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        """Precompute the step sizes and the code range."""
        lsb = 2.0 * self.current_max_a / 2 ** self.bits
        object.__setattr__(self, 'lsb_a', lsb)
        object.__setattr__(self, 'lsb_n', lsb * self.force_constant_n_per_a)
        object.__setattr__(self, '_inv_lsb_n', 1.0 / self.lsb_n)
        object.__setattr__(self, 'code_min', -(2 ** (self.bits - 1)))
        object.__setattr__(self, 'code_max', 2 ** (self.bits - 1) - 1)

    @property
    def force_max_n(self) -> float:
        """Full-scale force, ``kf * current_max_a``."""
        return self.force_constant_n_per_a * self.current_max_a

    def code(self, force_n: float) -> int:
        """Return the DAC code for a force command (saturated, rounded half away from zero)."""
        scaled = force_n * self._inv_lsb_n
        try:
            c = int(scaled + 0.5) if scaled >= 0.0 else -int(0.5 - scaled)
        except (ValueError, OverflowError):
            raise ValueError(f'force command must be finite, got {force_n!r}') from None
        return self.code_min if c < self.code_min else self.code_max if c > self.code_max else c

    def current_a(self, code: int) -> float:
        """Return the current a code commands."""
        return code * self.lsb_a

    def force_n(self, code: int) -> float:
        """Return the nominal force a code commands, ``kf * current``."""
        return code * self.lsb_n

    def applied_force_n(self, force_n: float) -> float:
        """Return the force actually commanded for ``force_n`` after saturation and rounding."""
        return self.code(force_n) * self.lsb_n
