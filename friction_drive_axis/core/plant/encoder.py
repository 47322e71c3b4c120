"""
Linear encoder: seeded Gaussian noise on the true position, then quantisation to counts.

``y[k] = q * round((x(k Ts) + n_k) / q)``, ``n_k ~ N(0, sigma)`` (``doc/plant_model.md``,
section 2). One draw per tick from one generator that is never reseeded; draws are taken from
the generator in blocks, which yields exactly the same sequence as drawing one at a time.
"""

from typing import Iterator, Optional

import numpy as np

_BLOCK = 4096


class Encoder:
    """
    Noisy quantising linear encoder.

    :param noise_std_m: standard deviation of the additive noise.
    :param resolution_m: quantisation step (one count).
    :param seed: seed of the generator that owns the noise stream.
    """

    def __init__(self, noise_std_m: float, resolution_m: float, seed: int) -> None:
        if resolution_m <= 0.0:
            raise ValueError(f'encoder resolution must be > 0, got {resolution_m!r}')
        self.noise_std_m = noise_std_m
        self.resolution_m = resolution_m
        self._rng = np.random.default_rng(seed)
        self._draws: Iterator[float] = iter(())

    def _refill(self) -> float:
        block = (self._rng.standard_normal(_BLOCK) * self.noise_std_m).tolist()
        self._draws = iter(block)
        return next(self._draws)

    def counts(self, position_m: float) -> int:
        """Sample the encoder once (consumes one noise draw) and return integer counts."""
        n: Optional[float] = next(self._draws, None)
        if n is None:
            n = self._refill()
        v = (position_m + n) / self.resolution_m
        return int(v + 0.5) if v >= 0.0 else -int(0.5 - v)

    def position_m(self, counts: int) -> float:
        """Convert counts to metres."""
        return counts * self.resolution_m
