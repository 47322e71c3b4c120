"""
The loop at rest, linearised on the pre-rolling spring, for every controller mode (issue 18).

The plant is the full linear two-mass model (:func:`~friction_drive_axis.core.plant.model.
plant_matrices`) with the pre-rolling friction linearised as a spring of stiffness ``sigma`` (its
local stiffness at rest: sigma0 for small motions, up to 2 sigma0 just after a reversal, 0 on the
frictionless plant), discretised with the zero-order hold over one servo period, force in, true
position out, with ``delay_samples`` whole periods between a command and its action (0 in
lockstep, 1 for a command one sample late). The controller is reduced to ``u = -K(z) y``:

* PID (+ the stiffness integrator ``k2 Ts / (z - 1)``, scaled by the model's small-signal factor,
  1 at rest),
* IMC observer: ``K = (C + Q M D) / (1 - Q H)``, ``H = (z^-1 + z^-2) / 2``,
  ``D = (1 - z^-1)^2 / Ts^2`` (``Q`` the blend ``lam Q_move + (1 - lam) Q_rest`` when
  scheduled).

The friction feed-forward is driven by the reference only, so it does not enter the loop.
Stability is decided on the closed-loop characteristic polynomial ``den_K den_P + num_K num_P``;
the margin is the modulus margin ``min |1 + L|`` (it guarantees a gain margin ``1 / (1 - s)``
and a phase margin ``2 asin(s / 2)``).
"""

import math
from typing import Dict, Tuple

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.plant.model import discretise, plant_matrices
import numpy as np
from scipy.signal import butter, ss2tf  # type: ignore[import-untyped]

Tf = Tuple[np.ndarray, np.ndarray]


def _add(a: Tf, b: Tf) -> Tf:
    return (np.polyadd(np.polymul(a[0], b[1]), np.polymul(b[0], a[1])),
            np.polymul(a[1], b[1]))


def _mul(a: Tf, b: Tf) -> Tf:
    return np.polymul(a[0], b[0]), np.polymul(a[1], b[1])


def _div(a: Tf, b: Tf) -> Tf:
    return np.polymul(a[0], b[1]), np.polymul(a[1], b[0])


def _const(c: float) -> Tf:
    return np.array([c]), np.array([1.0])


def plant_tf(config: AxisConfig, sigma_n_per_m: float, delay_samples: int = 0) -> Tf:
    """Return ``P(z)``: force command [N] to true position [m], with a spring ``sigma``."""
    pc = config.driver.plant
    a, b = plant_matrices(pc)
    a = a.copy()
    m = pc.carriage_mass_kg
    a[1, 0] -= sigma_n_per_m / m
    a[3, 0] += sigma_n_per_m / m
    phi, gam = discretise(a, b[:, :1] / config.shared.force_constant_n_per_a,
                          config.shared.dt_s)
    c = np.zeros((1, 5))
    c[0, 0] = 1.0
    num, den = ss2tf(phi, gam, c, np.zeros((1, 1)))
    num = np.trim_zeros(num[0], 'f') if np.any(num[0]) else num[0]
    return num, np.polymul(den, np.r_[1.0, np.zeros(delay_samples)])


def pid_tf(config: AxisConfig, k2: float = 0.0) -> Tf:
    """Return the PID's ``C(z)`` (the set-point weight does not enter the loop)."""
    p = config.controller.pid
    ts = config.shared.dt_s
    tf = p.derivative_filter_s
    integ = (np.array([(p.ki_n_per_m_s + k2) * ts]), np.array([1.0, -1.0]))
    deriv = (p.kd_n_s_per_m * np.array([1.0, -1.0]), np.array([tf + ts, -tf]))
    return _add(_add(_const(p.kp_n_per_m), integ), deriv)


def controller_tf(config: AxisConfig, lam: float = 1.0, k2_scale: float = 1.0) -> Tf:
    """Return ``K(z)`` with ``u = -K y`` for the configured mode (``lam``: move weight)."""
    c = config.controller
    ts = config.shared.dt_s
    rate = 1.0 / ts
    m = config.shared.mass_eq_kg
    pid = pid_tf(config, c.friction.integral_gain_n_per_m_s * k2_scale)
    imc = c.imc
    if not imc.enabled:
        return pid
    qb, qa = butter(imc.order, imc.cutoff_hz, fs=rate)
    q: Tf = (np.asarray(qb), np.asarray(qa))
    if imc.rest_cutoff_hz > 0.0:
        rb, ra = butter(imc.order, imc.rest_cutoff_hz, fs=rate)
        q = _add(_mul(_const(lam), q), _mul(_const(1.0 - lam), (np.asarray(rb), np.asarray(ra))))
    h = (np.array([0.5, 0.5]), np.array([1.0, 0.0, 0.0]))
    d = (np.array([1.0, -2.0, 1.0]) * m / ts ** 2, np.array([1.0, 0.0, 0.0]))
    one_minus_qh = _add(_const(1.0), (-_mul(q, h)[0], _mul(q, h)[1]))
    return _div(_add(pid, _mul(q, d)), one_minus_qh)


def analyse(config: AxisConfig, sigma_n_per_m: float, lam: float = 1.0,
            k2_scale: float = 1.0, delay_samples: int = 0,
            points: int = 8000) -> Dict[str, float]:
    """
    Return stability and margins of the loop at rest on a spring ``sigma``.

    Keys: ``stable`` (1/0), ``pole_radius`` (largest closed-loop pole modulus),
    ``modulus_margin`` (min |1 + L|), ``gm_db`` and ``pm_deg`` (the margins the modulus margin
    guarantees), ``noise_gain`` (RMS of x / n for white encoder noise).
    """
    pn, pd = plant_tf(config, sigma_n_per_m, delay_samples)
    kn, kd = controller_tf(config, lam, k2_scale)
    char = np.polyadd(np.polymul(kd, pd), np.polymul(kn, pn))
    radius = float(np.max(np.abs(np.roots(char))))
    ts = config.shared.dt_s
    f = np.linspace(1e-3, 0.4999 / ts, points)
    z = np.exp(2j * np.pi * f * ts)
    lval = np.polyval(kn, z) / np.polyval(kd, z) * np.polyval(pn, z) / np.polyval(pd, z)
    sm = float(np.min(np.abs(1.0 + lval)))
    tval = lval / (1.0 + lval)
    return {'stable': float(radius < 1.0), 'pole_radius': radius, 'modulus_margin': sm,
            'gm_db': 20 * math.log10(1.0 / max(1e-9, 1.0 - sm)) if sm < 1.0 else math.inf,
            'pm_deg': math.degrees(2.0 * math.asin(min(1.0, sm / 2.0))),
            'noise_gain': float(np.sqrt(np.mean(np.abs(tval) ** 2)))}


def min_stable_sigma(config: AxisConfig, sigma_max: float, lam: float = 1.0,
                     delay_samples: int = 0) -> float:
    """Return the smallest spring stiffness (bisection on [0, sigma_max]) the loop is stable on."""
    if analyse(config, 0.0, lam, delay_samples=delay_samples)['stable']:
        return 0.0
    lo, hi = 0.0, sigma_max
    if not analyse(config, hi, lam, delay_samples=delay_samples)['stable']:
        return math.nan
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if analyse(config, mid, lam, delay_samples=delay_samples, points=200)['stable']:
            hi = mid
        else:
            lo = mid
    return hi
