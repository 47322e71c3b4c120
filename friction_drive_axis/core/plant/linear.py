"""
The simulated axis linearised, as the servo loop sees it: force in, sampled position out.

The two-mass drive of :mod:`~friction_drive_axis.core.plant.model` with the pre-rolling friction
replaced by a spring of stiffness ``k`` on the carriage (``k = sigma0``: the Dahl element at
nanometre amplitudes, where the contact has not started rolling; ``k = 0``: gross rolling, the
rigid-mass limit that large motions approach), discretised exactly over one servo period behind
a zero-order hold (``doc/plant_model.md``, sections 2 and 4). The input is the force command the
DAC applies (``kf_nominal * i_dac``), so the ratio of the true to the nominal force constant is
in the gain; the output is the position at the next samples: ``P(z)`` has the one-sample delay
of a sampled loop.
"""

from friction_drive_axis.core.config.plant import PlantConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.model import discretise, plant_matrices
import numpy as np


def plant_frf(plant: PlantConfig, shared: SharedConfig, freqs_hz: np.ndarray,
              stiffness_n_per_m: float) -> np.ndarray:
    """
    Return ``P(e^{j w T})`` [m/N] from the applied force to the encoder's position.

    :param plant: the physical parameters (masses, contact, drag, current loop, force constant).
    :param shared: servo period and the nominal force constant the DAC divides by.
    :param freqs_hz: frequencies below the Nyquist frequency.
    :param stiffness_n_per_m: the spring that stands for the friction (sigma0, or 0).
    """
    a, b = plant_matrices(plant)
    m = plant.carriage_mass_kg
    a = a.copy()
    # F_ext = k x opposes the motion: x'' gets -k x / M, the deflection rate +k x / M
    a[1, 0] -= stiffness_n_per_m / m
    a[3, 0] += stiffness_n_per_m / m
    phi, gam = discretise(a, b, shared.dt_s)
    bd = gam[:, 0] / shared.force_constant_n_per_a
    z = np.exp(2j * np.pi * np.asarray(freqs_hz, dtype=float) * shared.dt_s)
    resolvent = z[:, None, None] * np.eye(5) - phi
    x = np.linalg.solve(resolvent, np.broadcast_to(bd[:, None], (len(z), 5, 1)))
    return x[:, 0, 0]
