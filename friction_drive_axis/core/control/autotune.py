"""
Auto-tuning: PID gains for a loop goal, an IMC cut-off from the friction and the noise.

The PID family is the shipped design scaled in frequency (``doc/plant_model.md``, section 5):
for a scale ``s`` the lead, the integrator and the derivative filter keep their place relative to
the crossover (``Kp s^2``, ``Ki s^3``, ``Kd s``, ``Tf / s``) and the anti-windup tracking time is
``sqrt(Ti Td)`` (Astrom's rule, which the shipped ``Tt`` follows). The goal is met on the *design
loop*: the PID on the rigid plant (the plant the IMC presents to it, and what gross motion sees),
discretised exactly as the controller runs (:mod:`~friction_drive_axis.core.control.loop_model`):
a crossover frequency, a phase margin, or the fastest crossover whose phase margin is at least X
with a gain margin of at least 6 dB. Next to it the *small-signal loop* is predicted: broken at the
force input, with the pre-rolling spring of stiffness sigma0 (identified from a bag, or
configured) and the IMC as configured; that is the loop a nanometre ``~/excite`` measures.

The IMC cut-off starts where the README puts the end of the delay, ``sqrt(2) sigma0 / (2 pi
Kd)``, and is bounded by the noise it feeds back (``M_eq sigma_enc (2 pi f)^2``) and by a quarter
of the servo rate; :func:`cutoff_candidates` lists the candidates a study then compares.
"""

from dataclasses import dataclass
import math
from typing import List, Optional, Tuple

from friction_drive_axis.core.config.controller import ControllerConfig, PidConfig
from friction_drive_axis.core.config.plant import PlantConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.control.loop_model import force_input_loop, LoopMargins, margins
from friction_drive_axis.core.plant.linear import plant_frf
from friction_drive_axis.errors import ConfigurationError
import numpy as np
from scipy.optimize import brentq  # type: ignore[import-untyped]

#: gain margin the "fastest" goal keeps [dB]
MIN_GAIN_MARGIN_DB = 6.0
#: the scales searched [-]
SCALE_RANGE = (0.1, 5.0)
GOALS = ('crossover', 'phase_margin', 'fastest')


@dataclass(frozen=True)
class Goal:
    """What the tuner aims at: ``kind`` in :data:`GOALS`, with its value (Hz or deg)."""

    kind: str
    value: float

    def describe(self) -> str:
        """Return the goal for people."""
        return {'crossover': f'crossover {self.value:g} Hz',
                'phase_margin': f'phase margin {self.value:g} deg',
                'fastest': f'fastest crossover with phase margin >= {self.value:g} deg and gain '
                           f'margin >= {MIN_GAIN_MARGIN_DB:g} dB'}[self.kind]


def scaled_pid(base: PidConfig, scale: float) -> PidConfig:
    """Return the PID family member of frequency scale ``scale`` (1: ``base``)."""
    kp = base.kp_n_per_m * scale ** 2
    ki = base.ki_n_per_m_s * scale ** 3
    kd = base.kd_n_s_per_m * scale
    tt = math.sqrt((kp / ki) * (kd / kp)) if ki > 0.0 and kp > 0.0 else base.tracking_time_s
    return base.replace(kp_n_per_m=kp, ki_n_per_m_s=ki, kd_n_s_per_m=kd,
                        derivative_filter_s=base.derivative_filter_s / scale, tracking_time_s=tt)


def loop_frequencies(rate_hz: float) -> np.ndarray:
    """Return the frequency grid the margins are computed on."""
    return np.geomspace(0.5, 0.49 * rate_hz, 6000)


def design_margins(pid: PidConfig, controller: ControllerConfig, shared: SharedConfig,
                   plant: PlantConfig) -> LoopMargins:
    """Return the margins of the design loop: the PID on the rigid plant."""
    f = loop_frequencies(shared.rate_hz)
    p = plant_frf(plant, shared, f, 0.0)
    return margins(f, force_input_loop(controller.replace(pid=pid), shared, p, f, False))


def small_signal_margins(controller: ControllerConfig, shared: SharedConfig, plant: PlantConfig,
                         sigma0_n_per_m: float, imc_engaged: bool) -> LoopMargins:
    """Return the margins of the loop at the force input with the pre-rolling spring."""
    f = loop_frequencies(shared.rate_hz)
    p = plant_frf(plant, shared, f, sigma0_n_per_m)
    return margins(f, force_input_loop(controller, shared, p, f, imc_engaged))


def solve_scale(goal: Goal, base: PidConfig, controller: ControllerConfig, shared: SharedConfig,
                plant: PlantConfig) -> float:
    """
    Return the scale of the PID family that meets ``goal`` on the design loop.

    :raises ConfigurationError: the goal is outside what the family reaches below Nyquist.
    """
    def m(s: float) -> LoopMargins:
        return design_margins(scaled_pid(base, s), controller, shared, plant)
    lo, hi = SCALE_RANGE
    if goal.kind == 'crossover':
        def fn(s: float) -> float:
            return m(s).crossover_hz - goal.value
    elif goal.kind == 'phase_margin':
        def fn(s: float) -> float:
            return m(s).phase_margin_deg - goal.value
    elif goal.kind == 'fastest':
        grid = np.geomspace(lo, hi, 60)
        ok = [s for s in grid if _meets(m(s), goal.value)]
        if not ok:
            raise ConfigurationError('--fastest', goal.value, 'a phase margin the PID family '
                                     'reaches (try a smaller one)')
        s0 = max(ok)
        nxt = grid[grid > s0]
        if not nxt.size:
            return float(s0)
        return float(brentq(lambda s: 1.0 if _meets(m(s), goal.value) else -1.0, s0,
                            float(nxt[0]), xtol=1e-4))
    else:
        raise ConfigurationError('goal', goal.kind, f'one of {GOALS}')
    try:
        a, b = fn(lo), fn(hi)
    except (ValueError, IndexError):
        a = b = math.nan
    if not (math.isfinite(a) and math.isfinite(b)) or a * b > 0.0:
        reach = (m(lo), m(hi))
        raise ConfigurationError(goal.kind, goal.value,
                                 f'between {reach[0].crossover_hz:.3g} and '
                                 f'{reach[1].crossover_hz:.3g} Hz (phase margin '
                                 f'{reach[1].phase_margin_deg:.3g} to '
                                 f'{reach[0].phase_margin_deg:.3g} deg) at {shared.rate_hz:g} Hz')
    return float(brentq(fn, lo, hi, xtol=1e-6))


def _meets(m: LoopMargins, pm_min: float) -> bool:
    return (math.isfinite(m.phase_margin_deg) and m.phase_margin_deg >= pm_min
            and (not math.isfinite(m.gain_margin_db) or m.gain_margin_db >= MIN_GAIN_MARGIN_DB))


def cutoff_candidates(pid: PidConfig, shared: SharedConfig, sigma0_n_per_m: float,
                      noise_std_m: float, max_noise_force_n: float = 0.2,
                      factors: Tuple[float, ...] = (1.25, 1.75, 2.5)) -> List[float]:
    """
    Return IMC cut-offs to compare [Hz], lowest first.

    :param sigma0_n_per_m: the pre-rolling stiffness (identified, or configured).
    :param noise_std_m: the encoder's noise sigma (measured at rest, or configured).
    :param max_noise_force_n: the largest noise force ``M_eq sigma (2 pi f)^2`` allowed.
    :param factors: multiples of ``sqrt(2) sigma0 / (2 pi Kd)`` to try.
    """
    f_delay = math.sqrt(2.0) * sigma0_n_per_m / (2.0 * math.pi * pid.kd_n_s_per_m)
    f_noise = (math.sqrt(max_noise_force_n / (shared.mass_eq_kg * noise_std_m)) / (2.0 * math.pi)
               if noise_std_m > 0.0 else math.inf)
    f_max = min(0.24 * shared.rate_hz, f_noise)
    out = sorted({round(min(k * f_delay, f_max), 1) for k in factors})
    return [f for f in out if f > 0.0]


def noise_force_n(shared: SharedConfig, noise_std_m: float, cutoff_hz: float) -> float:
    """Return the noise force the IMC feeds back at ``cutoff_hz``: ``M_eq sigma (2 pi f)^2``."""
    return shared.mass_eq_kg * noise_std_m * (2.0 * math.pi * cutoff_hz) ** 2


def tuned_controller(controller: ControllerConfig, pid: PidConfig,
                     cutoff_hz: Optional[float]) -> ControllerConfig:
    """Return the controller section with the new PID and (if given) IMC cut-off."""
    imc = controller.imc if cutoff_hz is None else controller.imc.replace(cutoff_hz=cutoff_hz)
    return controller.replace(pid=pid, imc=imc)
