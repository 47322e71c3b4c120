"""
PID gain sets per servo rate and the loop margins they give on the rigid plant.

The gains (``doc/plant_model.md``, section 5) place a ~45 Hz crossover with ~53.6 deg phase
margin on ``1 / (M_eq s^2)`` behind the current loop and a zero-order hold, for the PID exactly as
:class:`~friction_drive_axis.core.control.pid.Pid` discretises it (forward-Euler integrator,
backward-Euler filtered derivative). One extra sample of transport delay (the realtime clock
mode) costs 8 deg at 2 kHz, 3 deg at 5 kHz and 2 deg at 10 kHz; :func:`loop_margins` computes it.
"""

import math
from typing import Dict, Tuple

from friction_drive_axis.core.config.controller import PidConfig
from friction_drive_axis.core.control.loop_model import margins, pid_frf
import numpy as np
from scipy.signal import cont2discrete

#: servo rate [Hz] -> PID tuned for it (kp N/m, ki N/(m s), kd N s/m, D filter s, Tt s)
TUNED_PID: Dict[float, PidConfig] = {
    2000.0: PidConfig(kp_n_per_m=0.236e6, ki_n_per_m_s=4.45e6, kd_n_s_per_m=2720.0,
                      derivative_filter_s=0.68e-3, tracking_time_s=24.7e-3),
    5000.0: PidConfig(kp_n_per_m=0.269e6, ki_n_per_m_s=5.43e6, kd_n_s_per_m=2660.0,
                      derivative_filter_s=0.83e-3, tracking_time_s=22.1e-3),
    10000.0: PidConfig(kp_n_per_m=0.280e6, ki_n_per_m_s=5.76e6, kd_n_s_per_m=2640.0,
                       derivative_filter_s=0.88e-3, tracking_time_s=21.4e-3),
}


def tuned_pid(rate_hz: float) -> PidConfig:
    """Return the gain set tuned for ``rate_hz`` (2, 5 or 10 kHz)."""
    try:
        return TUNED_PID[float(rate_hz)]
    except KeyError:
        raise ValueError(f'no tuned gains for {rate_hz!r} Hz; tuned rates: '
                         f'{sorted(TUNED_PID)}') from None


def loop_response(pid: PidConfig, rate_hz: float, mass_kg: float, current_bandwidth_hz: float,
                  delay_samples: int, freqs_hz: np.ndarray) -> np.ndarray:
    """
    Open-loop frequency response ``C(z) P(z) z^-d`` on the rigid plant.

    :param pid: gains (the set-point weight does not enter the loop).
    :param rate_hz: servo rate.
    :param mass_kg: rigid mass M_eq.
    :param current_bandwidth_hz: first-order current loop ahead of the mass.
    :param delay_samples: transport delay d in samples.
    :param freqs_hz: frequencies to evaluate, below Nyquist.
    """
    ts = 1.0 / rate_hz
    tau = 1.0 / (2.0 * math.pi * current_bandwidth_hz)
    # x = [position, velocity, force]: force' = (u - force) / tau, M x'' = force
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / mass_kg], [0.0, 0.0, -1.0 / tau]])
    b = np.array([[0.0], [0.0], [1.0 / tau]])
    ad, bd, cd, dd, _ = cont2discrete((a, b, np.array([[1.0, 0.0, 0.0]]), np.zeros((1, 1))),
                                      ts, method='zoh')
    z = np.exp(1j * 2.0 * np.pi * np.asarray(freqs_hz) * ts)
    resolvent = z[:, None, None] * np.eye(3) - ad
    plant = (cd @ np.linalg.solve(resolvent, np.broadcast_to(bd, (len(z), 3, 1))))[:, 0, 0] \
        + dd[0, 0]
    return pid_frf(pid, rate_hz, freqs_hz) * plant * z ** (-delay_samples)


def loop_margins(pid: PidConfig, rate_hz: float, mass_kg: float = 10.2,
                 current_bandwidth_hz: float = 2000.0, delay_samples: int = 0
                 ) -> Tuple[float, float]:
    """
    Return ``(phase margin [deg], crossover [Hz])`` of the PID on the rigid plant.

    The crossover is the first frequency where the open-loop gain falls through 1.
    """
    freqs = np.geomspace(0.5, 0.49 * rate_hz, 20000)
    m = margins(freqs, loop_response(pid, rate_hz, mass_kg, current_bandwidth_hz,
                                     delay_samples, freqs))
    return m.phase_margin_deg, m.crossover_hz
