"""
The servo loop as linear frequency responses: the PID, the IMC and the loop at the force input.

Exactly the discretisation the controller runs (:class:`~friction_drive_axis.core.control.pid.Pid`:
forward-Euler integrator, backward-Euler filtered derivative; the IMC's Butterworth designed by
``scipy.signal.butter`` as :func:`~friction_drive_axis.core.control.filters.butterworth_lowpass`
designs it), so a measured response can be compared with it line by line. The loop is broken at
the force input, where ``~/excite`` adds its force: with ``u`` the applied force and ``v`` the
controller's own part of it (PID + IMC),

``L = -v/u = (C + M Q (1 - z^-1)^2 / T^2) P z^-d - Q z^-d (z^-1 + z^-2) / 2``

(the second term and the ``M Q`` one only while the IMC is engaged: its model takes the applied
force, its measurement the position). On the rigid plant the IMC terms cancel (the model is
exact) and ``L = C P``; on the pre-rolling spring they do not. Broken at the loop error instead
(the reference excitation: ``y = L_e (r - y)``), the IMC is an inner loop of the plant the PID
sees: ``L_e = C P z^-d / (1 - Q z^-d ((z^-1 + z^-2) / 2 - M (1 - z^-1)^2 P / T^2))``.
"""

from dataclasses import dataclass
import math
from typing import Optional, Tuple

from friction_drive_axis.core.config.controller import (ControllerConfig, ImcConfig, PidConfig,
                                                        transport_delay_samples)
from friction_drive_axis.core.config.shared import SharedConfig
import numpy as np
from scipy.signal import butter, sosfreqz  # type: ignore[import-untyped]


@dataclass(frozen=True)
class LoopMargins:
    """Crossover and stability margins of an open-loop response (``nan``: none found)."""

    crossover_hz: float
    phase_margin_deg: float
    gain_margin_db: float
    phase_crossover_hz: float

    def as_dict(self) -> dict:
        """Return the margins as a plain dict."""
        return {'crossover_hz': self.crossover_hz, 'phase_margin_deg': self.phase_margin_deg,
                'gain_margin_db': self.gain_margin_db,
                'phase_crossover_hz': self.phase_crossover_hz}


def unit_delay(rate_hz: float, freqs_hz: np.ndarray) -> np.ndarray:
    """Return ``z^-1`` on the unit circle at ``freqs_hz``."""
    return np.exp(-2j * np.pi * np.asarray(freqs_hz, dtype=float) / rate_hz)


def pid_frf(pid: PidConfig, rate_hz: float, freqs_hz: np.ndarray) -> np.ndarray:
    """Return the PID's ``C(z)`` from the position error to the force (feedback part)."""
    ts = 1.0 / rate_hz
    zi = unit_delay(rate_hz, freqs_hz)
    tf = pid.derivative_filter_s
    return (pid.kp_n_per_m + pid.ki_n_per_m_s * ts * zi / (1.0 - zi)
            + pid.kd_n_s_per_m * (1.0 - zi) / ((tf + ts) - tf * zi))


def imc_filter_frf(imc: ImcConfig, rate_hz: float, freqs_hz: np.ndarray) -> np.ndarray:
    """Return the IMC's Butterworth low-pass ``Q(z)``."""
    sos = butter(imc.order, imc.cutoff_hz, btype='low', output='sos', fs=rate_hz)
    return sosfreqz(sos, worN=np.asarray(freqs_hz, dtype=float), fs=rate_hz)[1]


def _parts(controller: ControllerConfig, shared: SharedConfig, freqs_hz: np.ndarray,
           imc_engaged: bool) -> Tuple[np.ndarray, np.ndarray, np.ndarray, Optional[np.ndarray]]:
    """Return ``z^-1``, the transport delay ``z^-d``, ``C`` and ``Q`` (None: IMC not engaged)."""
    rate = shared.rate_hz
    zi = unit_delay(rate, freqs_hz)
    delay = zi ** transport_delay_samples(shared, controller.imc)
    q = imc_filter_frf(controller.imc, rate, freqs_hz) if imc_engaged else None
    return zi, delay, pid_frf(controller.pid, rate, freqs_hz), q


def force_input_loop(controller: ControllerConfig, shared: SharedConfig, plant: np.ndarray,
                     freqs_hz: np.ndarray, imc_engaged: bool) -> np.ndarray:
    """
    Return the open loop ``L`` broken at the force input.

    :param controller: the PID and IMC settings.
    :param shared: servo rate, clock mode (transport delay) and the IMC's model mass.
    :param plant: ``P`` at ``freqs_hz`` (e.g.
        :func:`~friction_drive_axis.core.plant.linear.plant_frf`, or a measured response).
    :param imc_engaged: the IMC adds its compensation.
    """
    zi, delay, c, q = _parts(controller, shared, freqs_hz, imc_engaged)
    if q is None:
        return c * plant * delay
    rate = shared.rate_hz
    inverse = shared.mass_eq_kg * q * (1.0 - zi) ** 2 * rate * rate
    return (c + inverse) * plant * delay - q * delay * (zi + zi * zi) / 2.0


def error_loop(controller: ControllerConfig, shared: SharedConfig, plant: np.ndarray,
               freqs_hz: np.ndarray, imc_engaged: bool) -> np.ndarray:
    """Return the open loop ``L_e`` broken at the loop error (see the module docstring)."""
    zi, delay, c, q = _parts(controller, shared, freqs_hz, imc_engaged)
    if q is None:
        return c * plant * delay
    rate = shared.rate_hz
    model = (zi + zi * zi) / 2.0 - shared.mass_eq_kg * (1.0 - zi) ** 2 * rate * rate * plant
    return c * plant * delay / (1.0 - q * delay * model)


def margins(freqs_hz: np.ndarray, loop: np.ndarray) -> LoopMargins:
    """
    Return crossover, phase and gain margins of ``loop`` sampled at increasing ``freqs_hz``.

    The crossover is the first frequency where ``|L|`` falls through 1 and the phase crossover
    the first where the unwrapped phase falls through -180 deg above it; both are interpolated
    between the bracketing samples (log-magnitude and phase linear in log frequency).
    """
    f = np.asarray(freqs_hz, dtype=float)
    mag = np.abs(loop)
    phase = np.unwrap(np.angle(loop))
    nan = math.nan
    down = np.flatnonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))
    fc = pm = nan
    if down.size:
        i = int(down[0])
        w = math.log(mag[i]) / (math.log(mag[i]) - math.log(mag[i + 1]))
        fc = float(f[i] * (f[i + 1] / f[i]) ** w)
        pm = math.degrees(phase[i] + w * (phase[i + 1] - phase[i])) + 180.0
        pm = (pm + 180.0) % 360.0 - 180.0
    # the phase relative to -180 deg, wrapped near the crossover's branch
    rel = np.degrees(phase) + 180.0
    if down.size:
        rel -= 360.0 * round((rel[int(down[0])] - pm) / 360.0)
    gm = fp = nan
    start = int(down[0]) if down.size else 0
    cross = np.flatnonzero((rel[start:-1] >= 0.0) & (rel[start + 1:] < 0.0)) + start
    if cross.size:
        i = int(cross[0])
        w = rel[i] / (rel[i] - rel[i + 1])
        fp = float(f[i] * (f[i + 1] / f[i]) ** w)
        lm = math.log(mag[i]) + w * (math.log(mag[i + 1]) - math.log(mag[i]))
        gm = -20.0 * lm / math.log(10.0)
    return LoopMargins(fc, pm, gm, fp)
