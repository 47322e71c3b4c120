"""
Is a controller setting stable on the axis? The check of live gain changes.

The loop is linearised the way the controller computes it (no clamps, no quantisation): the
discrete PID of :class:`~friction_drive_axis.core.control.pid.Pid`, the IMC of
:class:`~friction_drive_axis.core.control.imc.ImcCompensator` as configured (engaged or not,
its Butterworth filter, a model driven by the forces that acted), the transport delay of the
clock mode, on two plants behind the current loop and a zero-order hold:

* the rigid mass ``M_eq`` (gross sliding), and
* the rigid mass on the pre-rolling spring ``sigma0`` (``doc/plant_model.md``: the contact
  before sliding, where a nanometre stage spends its time).

The friction model's stiffness integrator (``friction.integral_gain_n_per_m_s``, the default
``pid+friction``) integrates ``x_m - y`` with its gain scaled by the model's small-signal
stiffness: 1 at rest, 0 once the contact rolls. From ``y`` it is a second integral term,
``k2 Ts z^-1 / (1 - z^-1)`` like the PID's own: it is in the loop on the spring (scale 1) and
out of it on the rigid mass (scale 0, gross sliding). It is suspended while the IMC is
engaged, so with both configured the spring is also checked with the IMC disengaged (its
warm-up). The friction feed-forward is driven by the reference only: outside the loop.

With the IMC the controller is ``u = -K(z) y``, ``K = (C + M Q B) / (1 - Q A z^-d)``:
``C`` the PID, ``Q`` the filter, ``B = (1 - z^-1)^2 / Ts^2`` the measured acceleration,
``A = (z^-1 + z^-2) / 2`` the model's force average. The setting is refused when a closed loop
has a pole on or outside the unit circle, or when the phase margin or the modulus margin
(the least distance of the loop ``K P z^-d`` from -1; 0.25 guarantees a gain margin of
2.5 dB and a phase margin of 14 deg, and bounds the peak of the sensitivity at 4) falls
below the floor (:data:`PHASE_MARGIN_MIN_DEG`, :data:`MODULUS_MARGIN_MIN`). Several gains
changed in one call are checked as one setting. (A gain margin read at the -180 deg
crossings is ill-defined next to the nearly undamped pre-rolling resonance; the modulus
margin is not.)
"""

from dataclasses import dataclass
from functools import lru_cache
import math
from typing import Optional, Tuple

from friction_drive_axis.core.config.controller import ControllerConfig, transport_delay_samples
from friction_drive_axis.core.config.shared import SharedConfig
import numpy as np
from scipy.signal import butter, cont2discrete, ss2tf

#: the least phase margin a live setting may have [deg]
PHASE_MARGIN_MIN_DEG = 20.0
#: the least modulus margin min |1 + L| a live setting may have
MODULUS_MARGIN_MIN = 0.25
#: pre-rolling stiffness sigma0 of the simulated contact (doc/plant_model.md) [N/m]
PRE_ROLLING_N_PER_M = 2.0e6
#: current-loop bandwidth (doc/plant_model.md) [Hz]
CURRENT_BANDWIDTH_HZ = 2000.0


@dataclass(frozen=True)
class LoopCheck:
    """The verdict on one plant: stable, margins, and the reason when refused."""

    plant: str
    stable: bool
    phase_margin_deg: float
    modulus_margin: float

    @property
    def reason(self) -> Optional[str]:
        """Say why the setting is refused on this plant (None: accepted)."""
        if not self.stable:
            return f'unstable on the {self.plant}'
        if not self.phase_margin_deg >= PHASE_MARGIN_MIN_DEG:
            return (f'phase margin {self.phase_margin_deg:.1f} deg on the {self.plant} '
                    f'(at least {PHASE_MARGIN_MIN_DEG:g} deg)')
        if not self.modulus_margin >= MODULUS_MARGIN_MIN:
            return (f'modulus margin {self.modulus_margin:.2f} on the {self.plant} '
                    f'(at least {MODULUS_MARGIN_MIN:g})')
        return None


def _plant(shared: SharedConfig, spring_n_per_m: float) -> Tuple[np.ndarray, np.ndarray]:
    """Return (num, den) of the ZOH plant force command -> position, in powers of z^-1."""
    ts = shared.dt_s
    m = shared.mass_eq_kg
    tau = 1.0 / (2.0 * math.pi * CURRENT_BANDWIDTH_HZ)
    a = np.array([[0.0, 1.0, 0.0], [-spring_n_per_m / m, 0.0, 1.0 / m], [0.0, 0.0, -1.0 / tau]])
    b = np.array([[0.0], [0.0], [1.0 / tau]])
    ad, bd, cd, dd, _ = cont2discrete((a, b, np.array([[1.0, 0.0, 0.0]]), np.zeros((1, 1))),
                                      ts, method='zoh')
    num, den = ss2tf(ad, bd, cd, dd)
    return np.atleast_1d(num[0]), np.atleast_1d(den)


def _controller(shared: SharedConfig, config: ControllerConfig, stiffness_integrator: bool,
                imc_engaged: bool = True) -> Tuple[np.ndarray, np.ndarray, int]:
    """
    Return (num, den) of K(z) in powers of z^-1, and the transport delay d.

    :param stiffness_integrator: the friction model's stiffness integrator is in the loop (at
        its rest scale 1) unless the IMC is engaged.
    :param imc_engaged: the IMC, when enabled, is engaged (False: its warm-up).
    """
    ts = shared.dt_s
    pid = config.pid
    imc_on = config.imc.enabled and imc_engaged
    ki = pid.ki_n_per_m_s + (config.friction.integral_gain_n_per_m_s
                             if stiffness_integrator and not imc_on else 0.0)
    tf = pid.derivative_filter_s
    # C = kp + ki ts z^-1 / (1 - z^-1) + kd (1 - z^-1) / ((tf + ts) - tf z^-1)
    d1 = np.array([1.0, -1.0])
    d2 = np.array([tf + ts, -tf])
    c_num = (np.convolve(pid.kp_n_per_m * d1, d2) + np.convolve([0.0, ki * ts], d2)
             + pid.kd_n_s_per_m * np.convolve(d1, d1))
    c_den = np.convolve(d1, d2)
    delay = transport_delay_samples(shared, config.imc)
    imc = config.imc
    if not imc_on:
        return c_num, c_den, delay
    q_num, q_den = butter(imc.order, imc.cutoff_hz, btype='low', fs=shared.rate_hz)
    m = shared.mass_eq_kg
    b_acc = np.array([1.0, -2.0, 1.0]) / ts ** 2
    a_avg = np.concatenate([np.zeros(1 + delay), [0.5, 0.5]])
    # (model_input command: this controller's own commands delayed by d - the same average)
    # K = (C + M Q B) / (1 - Q A) = (Cn Qd + M Qn B Cd) / (Cd (Qd - Qn A))
    num = _add(np.convolve(c_num, q_den), m * np.convolve(np.convolve(q_num, b_acc), c_den))
    den = np.convolve(c_den, _add(q_den, -np.convolve(q_num, a_avg)))
    return num, den, delay


def _add(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Add two polynomials in z^-1 (coefficients from z^0 up)."""
    n = max(len(p), len(q))
    return np.pad(p, (0, n - len(p))) + np.pad(q, (0, n - len(q)))


def _check(shared: SharedConfig, controller: Tuple[np.ndarray, np.ndarray, int], plant: str,
           spring_n_per_m: float) -> LoopCheck:
    p_num, p_den = _plant(shared, spring_n_per_m)
    k_num, k_den, delay = controller
    l_num = np.concatenate([np.zeros(delay), np.convolve(k_num, p_num)])
    l_den = np.convolve(k_den, p_den)
    # closed loop 1 + L = 0: den + num, polynomials in z^-1 -> roots in z of the reversed
    char = _add(l_den, l_num)
    char = np.trim_zeros(char, 'b')
    poles = np.roots(char)  # coefficients of z^0, z^-1, ... = z^n, z^(n-1), ... after * z^n
    stable = bool(np.all(np.abs(poles) < 1.0 - 1e-9))
    freqs = np.geomspace(0.1, 0.499 * shared.rate_hz, 3000)
    zi = np.exp(-1j * 2.0 * np.pi * freqs * shared.dt_s)  # z^-1
    resp = (np.polyval(l_num[::-1], zi) / np.polyval(l_den[::-1], zi))
    mag = np.abs(resp)
    phase = np.unwrap(np.angle(resp))
    pm = math.inf
    for i in np.flatnonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0)):
        pm = min(pm, (math.degrees(phase[i]) + 180.0 + 180.0) % 360.0 - 180.0)
    return LoopCheck(plant, stable, pm, float(np.min(np.abs(1.0 + resp))))


@lru_cache(maxsize=16)
def check_loop(shared: SharedConfig, config: ControllerConfig,
               spring_n_per_m: float = PRE_ROLLING_N_PER_M) -> Tuple[LoopCheck, ...]:
    """
    Check a controller setting on the rigid mass and on the pre-rolling spring (cached).

    Two verdicts, and a third (the spring with the IMC disengaged) when the IMC and the
    stiffness integrator are both configured.
    """
    spring = 'rigid mass on the pre-rolling spring'
    out = (_check(shared, _controller(shared, config, False), 'rigid mass', 0.0),
           _check(shared, _controller(shared, config, True), spring, spring_n_per_m))
    if config.imc.enabled and config.friction.integral_gain_n_per_m_s > 0.0:
        out += (_check(shared, _controller(shared, config, True, imc_engaged=False),
                       f'{spring} (IMC disengaged)', spring_n_per_m),)
    return out


def margin_shortfall(shared: SharedConfig, config: ControllerConfig) -> Optional[str]:
    """Return the first verdict below the floor, one phrase (None: every margin holds)."""
    for verdict in check_loop(shared, config):
        if verdict.reason is not None:
            return verdict.reason
    return None


#: a phase margin lower than the setting in effect's by more than this counts as worse [deg]
WORSE_BY = 0.5
#: a modulus margin lower than the setting in effect's by more than this counts as worse
WORSE_BY_MODULUS = 0.01


def change_refusal(shared: SharedConfig, old: ControllerConfig, new: ControllerConfig
                   ) -> Optional[str]:
    """
    Return why a live change from ``old`` to ``new`` is refused (None: accepted).

    Refused: a loop that is unstable on either plant, or a margin below its floor that is also
    lower than the one of the setting in effect (a setting already below the floor, e.g. the
    realtime defaults on this host, may still be changed for the better or sideways).
    """
    before = {v.plant: v for v in check_loop(shared, old)}
    for now in check_loop(shared, new):
        was = before.get(now.plant)  # (a state the old setting did not have: the floor alone)
        if not now.stable:
            return f'unstable on the {now.plant}'
        if (now.phase_margin_deg < PHASE_MARGIN_MIN_DEG
                and (was is None or now.phase_margin_deg < was.phase_margin_deg - WORSE_BY)):
            return now.reason
        if (now.modulus_margin < MODULUS_MARGIN_MIN
                and (was is None or now.modulus_margin < was.modulus_margin - WORSE_BY_MODULUS)):
            return now.reason
    return None
