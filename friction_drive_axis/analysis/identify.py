"""
Friction identification from the reverse steps of a bag: the Dahl pre-rolling sigma0 and F_r.

The disturbance force is what the IMC observes, recomputed offline without its lag: from the
recorded ``joint_states`` (position ``y`` and the force that acted over each period, ``effort``)

``F_d[k] = (f[k] + f[k-1]) / 2 - M_eq (y[k] - 2 y[k-1] + y[k-2]) / T^2``

(the rigid-mass model under a zero-order hold is exact, so what remains is the friction, the
drag and the encoder's noise), then low-passed with a zero-phase Butterworth
(``scipy.signal.sosfiltfilt``), as is the position. Each step that reverses the direction is
fitted on its own, from the step to its farthest point: the package's Dahl model
(:class:`~friction_drive_axis.core.plant.friction.DahlFriction`) is driven along the monotone
envelope of the step's filtered displacement (the encoder's noise would otherwise make the model
reverse where the carriage does not) from the force measured at rest before it, and
``(sigma0, F_r)`` minimise the difference to ``F_d``
(``scipy.optimize.least_squares``). The estimate is the median over the steps, its uncertainty
the standard error of the mean over them (with one step: the fit's own, from its Jacobian).
The rolling resistance is identifiable only when the steps reach a good part of ``F_r /
sigma0`` (1 um by default): nanometre steps give sigma0 alone, with F_r's uncertainty saying so.
"""

from dataclasses import dataclass, field
import math
from typing import List, Optional, Sequence, Tuple

from friction_drive_axis.analysis.recorded import RecordedRun
from friction_drive_axis.analysis.steps import analyze_run
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.plant.friction import DahlFriction
from friction_drive_axis.errors import BagError
from friction_drive_axis.timebase import ns_to_s
import numpy as np
from scipy.optimize import least_squares  # type: ignore[import-untyped]
from scipy.signal import butter, sosfiltfilt  # type: ignore[import-untyped]

#: zero-phase low-pass of the force and position estimates [Hz]
SMOOTHING_HZ = 100.0
#: the force at rest before a step: mean over this span [s]
REST_S = 0.05
#: the fit covers this much of each step's window after the step [s] (at most the window)
FIT_S = 0.25
#: F_r counts as identified when the median travel is at least this fraction of the configured
#: F_r / sigma0 (a nanometre step sees the initial slope of the curve only)
IDENTIFIABLE_TRAVEL = 0.3


@dataclass(frozen=True)
class StepFit:
    """One reverse step's fit."""

    time_s: float
    direction: int
    travel_m: float
    sigma0_n_per_m: float
    rolling_resistance_n: float
    rms_residual_n: float


@dataclass
class FrictionEstimate:
    """The identified Dahl parameters with their uncertainty, and the configured ones."""

    sigma0_n_per_m: float
    sigma0_std_n_per_m: float
    rolling_resistance_n: float
    rolling_resistance_std_n: float
    configured_sigma0_n_per_m: float
    configured_rolling_resistance_n: float
    fits: List[StepFit] = field(default_factory=list)
    #: the steps reached far enough into the pre-rolling curve for F_r to be determined
    rolling_resistance_identified: bool = True

    def as_dict(self) -> dict:
        """Return the estimate as a JSON-ready mapping (SI)."""
        return {'sigma0_n_per_m': self.sigma0_n_per_m,
                'sigma0_std_n_per_m': self.sigma0_std_n_per_m,
                'rolling_resistance_n': self.rolling_resistance_n,
                'rolling_resistance_std_n': self.rolling_resistance_std_n,
                'configured_sigma0_n_per_m': self.configured_sigma0_n_per_m,
                'configured_rolling_resistance_n': self.configured_rolling_resistance_n,
                'rolling_resistance_identified': self.rolling_resistance_identified,
                'steps': [f.__dict__ for f in self.fits]}


def disturbance_force(y: np.ndarray, acted: np.ndarray, mass_kg: float, rate_hz: float
                      ) -> np.ndarray:
    """
    Return the disturbance force per sample (first two samples: nan), unfiltered.

    :param y: measured positions [m], one per tick.
    :param acted: the force that acted over the period ending at each tick [N].
    """
    f = np.full(len(y), math.nan)
    f[2:] = (0.5 * (acted[2:] + acted[1:-1])
             - mass_kg * (y[2:] - 2.0 * y[1:-1] + y[:-2]) * rate_hz * rate_hz)
    return f


def dahl_path(x: np.ndarray, f0: float, sigma0: float, f_r: float) -> np.ndarray:
    """Return the Dahl force along the positions ``x`` from the force ``f0`` at ``x[0]``."""
    model = DahlFriction(f_r, sigma0)
    model._f = max(-f_r, min(f_r, f0))  # the state at the start of the path
    out = np.empty(len(x))
    out[0] = model.force_n
    for k in range(1, len(x)):
        out[k] = model.advance(x[k] - x[k - 1])
    return out


def fit_step(x: np.ndarray, force: np.ndarray, f0: float, guess: Tuple[float, float]
             ) -> Tuple[float, float, float, np.ndarray]:
    """
    Fit (sigma0, F_r) of one step's path; return them, the RMS residual and their covariance.

    Parameters are fitted in log space (both positive); ``F_r`` is kept above ``|f0|``.
    """
    def residual(p: np.ndarray) -> np.ndarray:
        sigma0, f_r = math.exp(p[0]), math.exp(p[1])
        return dahl_path(x, f0, sigma0, max(f_r, abs(f0) * 1.0001)) - force
    p0 = np.log([guess[0], max(guess[1], abs(f0) * 1.05)])
    sol = least_squares(residual, p0, x_scale=1.0, diff_step=1e-4)
    r = sol.fun
    dof = max(1, len(r) - 2)
    s2 = float(r @ r) / dof
    try:
        cov_log = np.linalg.inv(sol.jac.T @ sol.jac) * s2
    except np.linalg.LinAlgError:
        cov_log = np.full((2, 2), math.inf)
    values = np.exp(sol.x)
    cov = cov_log * np.outer(values, values)
    return float(values[0]), float(values[1]), math.sqrt(s2), cov


def identify_friction(t_s: np.ndarray, y: np.ndarray, acted: np.ndarray, config: AxisConfig,
                      steps: Sequence[Tuple[float, float, int]]) -> FrictionEstimate:
    """
    Identify sigma0 and F_r from reverse steps.

    :param t_s: sample times [s] (uniform ticks).
    :param y: measured positions [m].
    :param acted: the force that acted over the period ending at each sample [N].
    :param config: servo rate, model mass, and the configured friction (reported beside).
    :param steps: ``(time_s, end_s, direction)`` of each step that reversed the direction.
    :raises BagError: no step to fit.
    """
    if not steps:
        raise BagError("no reverse steps to identify the friction from (run the sequencer's "
                       'reverse pattern; micrometre steps give F_r as well as sigma0).')
    rate = config.shared.rate_hz
    sos = butter(2, SMOOTHING_HZ, output='sos', fs=rate)
    force = disturbance_force(y, acted, config.shared.mass_eq_kg, rate)
    valid = np.isfinite(force)
    force[~valid] = force[valid][0] if valid.any() else 0.0
    force_f = sosfiltfilt(sos, force)
    y_f = sosfiltfilt(sos, y)
    friction = config.driver.plant.friction
    guess = (friction.initial_stiffness_n_per_m, friction.rolling_resistance_n)
    fits: List[StepFit] = []
    covs = []
    for time_s, end_s, direction in steps:
        rest = (t_s >= time_s - REST_S) & (t_s < time_s)
        seg = np.flatnonzero((t_s >= time_s) & (t_s < min(end_s, time_s + FIT_S)))
        if not rest.any() or len(seg) < 20:
            continue
        f0 = float(np.mean(force_f[rest]))
        travel = direction * (y_f[seg] - float(np.mean(y_f[rest])))
        # up to the farthest point, along the monotone envelope: the encoder's noise would make
        # the model reverse (and relax) where the carriage does not
        peak = int(np.argmax(travel))
        seg = seg[:peak + 1]
        x = direction * np.concatenate(([0.0], np.maximum.accumulate(travel[:peak + 1])))
        fseg = np.concatenate(([f0], force_f[seg]))
        sigma0, f_r, rms, cov = fit_step(x, fseg, f0, guess)
        fits.append(StepFit(time_s, direction, float(np.ptp(x)), sigma0, f_r, rms))
        covs.append(cov)
    if not fits:
        raise BagError('the reverse steps hold too few samples to fit (each needs 50 ms at '
                       'rest before it).')
    s = np.array([f.sigma0_n_per_m for f in fits])
    r = np.array([f.rolling_resistance_n for f in fits])
    # the larger of the spread over the steps and the fits' own (Jacobian) uncertainty
    n = len(fits)
    own = np.sqrt(np.array([[c[0, 0], c[1, 1]] for c in covs])) / math.sqrt(n)
    spread = (np.std(s, ddof=1), np.std(r, ddof=1)) if n > 1 else (0.0, 0.0)
    s_err = float(max(spread[0] / math.sqrt(n), np.median(own[:, 0])))
    r_err = float(max(spread[1] / math.sqrt(n), np.median(own[:, 1])))
    sigma0, f_r = float(np.median(s)), float(np.median(r))
    travel = float(np.median([f.travel_m for f in fits]))
    return FrictionEstimate(sigma0, s_err, f_r, r_err, friction.initial_stiffness_n_per_m,
                            friction.rolling_resistance_n, fits,
                            travel >= IDENTIFIABLE_TRAVEL * guess[1] / guess[0])


def friction_of_run(run: RecordedRun, config: Optional[AxisConfig] = None) -> FrictionEstimate:
    """
    Identify the friction from the reverse steps recorded in a bag.

    :raises BagError: no configuration, no steps, or no step that reverses the direction.
    """
    analysis = analyze_run(run, nominal=False)
    config = config or run.config
    reverse = [s for s in analysis.steps if s.metrics.first_after_reversal]
    friction = config.driver.plant.friction if config is not None else None
    if friction is not None and reverse:
        # steps long enough to see the curve, when there are such: nanometre ones only add
        # noise to F_r
        reach = IDENTIFIABLE_TRAVEL * friction.rolling_resistance_n / \
            friction.initial_stiffness_n_per_m
        long = [s for s in reverse if abs(s.size_m) >= reach]
        reverse = long or reverse
    if not reverse:
        raise BagError(f'{run.path} holds no reverse steps ({len(analysis.steps)} step(s), none '
                       "reversing the direction): run the sequencer's reverse pattern to "
                       'identify the friction.')
    js = run.joint_states
    order = np.argsort(js.stamp_ns, kind='stable')
    stamp = js.stamp_ns[order]
    keep = np.concatenate(([True], np.diff(stamp) > 0))
    rows = order[keep]
    t = ns_to_s(js.stamp_ns[rows])
    y = js.values[rows, 0]
    acted = js.values[rows, 2]
    steps = [(ns_to_s(s.time_ns), ns_to_s(s.window_end_ns), s.metrics.direction)
             for s in reverse]
    return identify_friction(t, y, acted, config, steps)
