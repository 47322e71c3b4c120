"""
Frequency responses from a recorded excitation (``~/excite``), with scipy's spectral estimators.

The controller records the excitation it added in ``controller_state`` (``excitation_n`` on the
force output, ``excitation_m`` on the reference), next to the force it applied (``applied_n``,
excitation included) and the position. Every estimate is a ratio of cross-spectra with the
excitation ``x`` (``scipy.signal.csd``, ``welch``, ``coherence``), which the loop's noise does not
correlate with, so the closed loop does not bias it:

* force input (``u`` applied force, ``v = u - x`` the controller's own part, ``y`` position):
  plant ``P = S_xy / S_xu``, sensitivity ``S = S_xu / S_xx``, complementary sensitivity
  ``T = -S_xv / S_xx``, open loop ``L = -S_xv / S_xu`` (broken at the force input);
* reference input (``e = x - y`` the change of the loop error): ``T = S_xy / S_xx``,
  ``S = S_xe / S_xx``, ``L = S_xy / S_xe`` (broken at the loop error), ``P = S_xy / S_xu``.

Multisines and stepped sines are analysed over whole periods with a rectangular window (their
lines fall on the estimator's bins: no leakage), a chirp with Hann windows overlapping by half.
The excited frequencies are read from the recorded excitation's own spectrum. The fades
(``excitation.ramp_s``) and the first period (the loop's transient) are left out. Each
response carries a coherence: the excitation's with the response's numerator, times the one with
its denominator for a ratio of two measured signals.
"""

from dataclasses import dataclass, field
import math
from typing import Dict, List, Optional, Tuple

from friction_drive_axis.analysis.parameter_changes import config_at, relevant_changes
from friction_drive_axis.analysis.recorded import RecordedRun
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.excitation import ExcitationConfig
from friction_drive_axis.core.control.excitation import excitation_lines_hz
from friction_drive_axis.core.control.loop_model import (error_loop, force_input_loop,
                                                         LoopMargins, margins)
from friction_drive_axis.core.plant.linear import plant_frf
from friction_drive_axis.errors import BagError
from friction_drive_axis.timebase import ns_to_s
import numpy as np
from scipy.signal import coherence, csd, welch  # type: ignore[import-untyped]

#: the responses estimated, in report order
RESPONSES = ('plant', 'S', 'T', 'L')
#: coherence that a usable line needs
COHERENCE_MIN = 0.9
#: a multisine's line: power above this fraction of the strongest (between lines: round-off)
LINE_POWER = 1e-12
#: a chirp's band: power above this fraction of the strongest bin
BAND_POWER = 1e-6


@dataclass(frozen=True)
class Response:
    """One frequency response at the analysed lines, with its coherence."""

    values: np.ndarray
    coherence: np.ndarray

    @property
    def magnitude_db(self) -> np.ndarray:
        """Return ``20 log10 |H|``."""
        return 20.0 * np.log10(np.abs(self.values))

    @property
    def phase_deg(self) -> np.ndarray:
        """Return the phase in degrees, unwrapped along frequency."""
        return np.degrees(np.unwrap(np.angle(self.values)))


@dataclass
class FrfResult:
    """The responses estimated from one excitation, and the model's next to them."""

    injection: str
    signal: str
    start_ns: int
    end_ns: int
    amplitude: float
    imc_engaged: bool
    freqs_hz: np.ndarray
    responses: Dict[str, Response]
    margins: LoopMargins
    motion_rms_m: float
    motion_peak_m: float
    model: Dict[str, np.ndarray] = field(default_factory=dict)
    model_margins: Dict[str, LoopMargins] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """Return the analysed span [s]."""
        return ns_to_s(self.end_ns - self.start_ns)

    def coherent_fraction(self, name: str = 'plant', low_hz: float = 0.0,
                          high_hz: float = math.inf) -> float:
        """Return the fraction of lines in ``[low_hz, high_hz]`` with coherence >= 0.9."""
        inside = (self.freqs_hz >= low_hz) & (self.freqs_hz <= high_hz)
        if not inside.any():
            return math.nan
        return float(np.mean(self.responses[name].coherence[inside] >= COHERENCE_MIN))

    def model_error(self, model: str = 'plant_sigma0') -> Tuple[np.ndarray, np.ndarray]:
        """Return (magnitude [dB], phase [deg]) of the measured plant against a model's."""
        ratio = self.responses['plant'].values / self.model[model]
        return 20.0 * np.log10(np.abs(ratio)), np.degrees(np.angle(ratio))


def _spectra(x: np.ndarray, signals: Dict[str, np.ndarray], rate_hz: float, nperseg: int,
             periodic: bool) -> Tuple[np.ndarray, np.ndarray, Dict[str, np.ndarray],
                                      Dict[str, np.ndarray]]:
    """Return bins, S_xx, S_x<name> and the coherence of x with each signal."""
    kw = ({'window': 'boxcar', 'noverlap': 0} if periodic
          else {'window': 'hann', 'noverlap': nperseg // 2})
    kw.update(fs=rate_hz, nperseg=nperseg, detrend='constant')
    f, sxx = welch(x, **kw)
    cross = {name: csd(x, s, **kw)[1] for name, s in signals.items()}
    coh = {name: coherence(x, s, **kw)[1] for name, s in signals.items()}
    return f, sxx, cross, coh


def estimate_responses(x: np.ndarray, u: np.ndarray, y: np.ndarray, rate_hz: float,
                       excitation: ExcitationConfig, on_reference: bool
                       ) -> Tuple[np.ndarray, Dict[str, Response]]:
    """
    Estimate P, S, T and L from one excitation's samples (fades and first period removed).

    :param x: the excitation [N on the force input, m on the reference].
    :param u: the applied force [N] (excitation included on the force input).
    :param y: the measured position [m].
    :param rate_hz: the servo rate.
    :param excitation: the settings it ran with (signal, band, period, lines).
    :param on_reference: the excitation was added to the reference.
    :returns: the analysed frequencies and the responses.
    :raises BagError: too short for one period of the analysis.
    """
    period = max(2, round(excitation.period_s * rate_hz))
    signals = {'y': y, 'u': u, 'e': x - y} if on_reference else {'y': y, 'u': u, 'v': u - x}
    if excitation.signal == 'stepped_sine':
        return _stepped(x, signals, rate_hz, excitation, period, on_reference)
    periodic = excitation.signal == 'multisine'
    usable = (len(x) // period) * period if periodic else len(x)
    if usable < period:
        raise BagError(f'the excitation lasted {len(x) / rate_hz:.3g} s after its fades, less '
                       f'than one analysis period of {excitation.period_s:g} s.')
    sl = slice(len(x) - usable, None)
    f, sxx, cross, coh = _spectra(x[sl], {k: v[sl] for k, v in signals.items()}, rate_hz,
                                  period, periodic)
    # the excited bins from the recorded excitation itself (the bag alone is enough, whatever
    # parameter changes its receive times put in which order); whole periods leave nothing
    # but round-off between a multisine's lines
    bins = np.flatnonzero(sxx > (LINE_POWER if periodic else BAND_POWER) * np.max(sxx))
    bins = bins[f[bins] > 0.0]
    freqs = f[bins]
    return freqs, _ratios(sxx[bins], {k: v[bins] for k, v in cross.items()},
                          {k: v[bins] for k, v in coh.items()}, on_reference)


def _stepped(x: np.ndarray, signals: Dict[str, np.ndarray], rate_hz: float,
             excitation: ExcitationConfig, period: int, on_reference: bool
             ) -> Tuple[np.ndarray, Dict[str, Response]]:
    """Each line of a stepped sine from its own dwell, its first period left out if it can."""
    lines = excitation_lines_hz(excitation)
    n_total = round(excitation.duration_s * rate_hz)
    periods = max(1, int(n_total / period / len(lines)))
    dwell = periods * period
    skip = round(excitation.ramp_s * rate_hz)  # the samples handed in start after the fade
    freqs, rows = [], []
    for k, line in enumerate(lines):
        begin, end = k * dwell - skip, (k + 1) * dwell - skip
        if begin < 0 and periods > 1:
            begin = max(begin, 0)
        begin = max(begin, 0) + (period if periods > 1 else 0)
        end = min(end, len(x))
        if end - begin < period:
            continue
        end = begin + ((end - begin) // period) * period
        sl = slice(begin, end)
        f, sxx, cross, coh = _spectra(x[sl], {n: s[sl] for n, s in signals.items()}, rate_hz,
                                      period, True)
        b = int(round(line * period / rate_hz))
        freqs.append(f[b])
        rows.append((sxx[b], {n: v[b] for n, v in cross.items()},
                     {n: v[b] for n, v in coh.items()}))
    if not rows:
        raise BagError('the stepped sine held no line for a whole analysis period.')
    sxx = np.array([r[0] for r in rows])
    cross = {n: np.array([r[1][n] for r in rows]) for n in signals}
    coh = {n: np.array([r[2][n] for r in rows]) for n in signals}
    return np.array(freqs), _ratios(sxx, cross, coh, on_reference)


def _ratios(sxx: np.ndarray, cross: Dict[str, np.ndarray], coh: Dict[str, np.ndarray],
            on_reference: bool) -> Dict[str, Response]:
    if on_reference:
        return {'plant': Response(cross['y'] / cross['u'], coh['y'] * coh['u']),
                'S': Response(cross['e'] / sxx, coh['e']),
                'T': Response(cross['y'] / sxx, coh['y']),
                'L': Response(cross['y'] / cross['e'], coh['y'] * coh['e'])}
    return {'plant': Response(cross['y'] / cross['u'], coh['y'] * coh['u']),
            'S': Response(cross['u'] / sxx, coh['u']),
            'T': Response(-cross['v'] / sxx, coh['v']),
            'L': Response(-cross['v'] / cross['u'], coh['v'] * coh['u'])}


# -- from a bag ----------------------------------------------------------------------------------
def excitation_spans(stamp_ns: np.ndarray, x: np.ndarray, period_ns: int
                     ) -> List[Tuple[int, int]]:
    """Return the ``[begin, end)`` spans where the excitation is non-zero on consecutive ticks."""
    active = np.flatnonzero(x != 0.0)
    if not active.size:
        return []
    gaps = np.flatnonzero((np.diff(active) > 1) | (np.diff(stamp_ns[active]) != period_ns))
    starts = np.concatenate(([active[0]], active[gaps + 1]))
    ends = np.concatenate((active[gaps] + 1, [active[-1] + 1]))
    return list(zip(starts.tolist(), ends.tolist()))


def _records(run: RecordedRun) -> Tuple[np.ndarray, Dict[str, np.ndarray]]:
    cs = run.controller_state
    needed = ('excitation_n', 'excitation_m', 'applied_n', 'position_m')
    missing = [n for n in needed if n not in cs.names]
    if len(cs) == 0 or missing:
        raise BagError(f'{run.path} holds no excitation: controller_state has '
                       + ('no samples' if len(cs) == 0 else f'no {", ".join(missing)}')
                       + " (record a run with the controller's ~/excite).")
    order = np.argsort(cs.stamp_ns, kind='stable')
    stamp = cs.stamp_ns[order]
    keep = np.concatenate(([True], np.diff(stamp) > 0))
    rows = order[keep]
    cols = {n: cs.column(n)[rows] for n in needed + ('imc_compensation_n',) if n in cs.names}
    cols['log_ns'] = cs.log_ns[rows]
    return cs.stamp_ns[rows], cols


def frf_of_run(run: RecordedRun, config: Optional[AxisConfig] = None) -> List[FrfResult]:
    """
    Estimate the frequency responses of every excitation recorded in a bag.

    :param run: the loaded bag.
    :param config: the configuration to use (default: the one stored in the bag).
    :raises BagError: no configuration, or no excitation in the bag.
    """
    config = config or run.config
    if config is None:
        raise BagError(f'{run.path} holds no usable configuration ({run.config_source}).')
    stamp, cols = _records(run)
    period_ns = config.shared.period_ns
    changes = relevant_changes(run.namespace, run.parameter_changes)
    out = []
    for name, on_reference in (('excitation_n', False), ('excitation_m', True)):
        for begin, end in excitation_spans(stamp, cols[name], period_ns):
            # the excitation.* and controller parameters in effect when it started
            at = config_at(config, changes, int(cols['log_ns'][begin]), []) if changes else config
            out.append(_one(at, stamp, cols, name, on_reference, begin, end))
    if not out:
        raise BagError(f'{run.path} holds no excitation: excitation_n and excitation_m are zero '
                       "throughout (start one with the controller's ~/excite).")
    return sorted(out, key=lambda r: r.start_ns)


def _one(config: AxisConfig, stamp: np.ndarray, cols: Dict[str, np.ndarray], name: str,
         on_reference: bool, begin: int, end: int) -> FrfResult:
    exc = config.controller.excitation.replace(injection='reference' if on_reference else 'force')
    rate = config.shared.rate_hz
    ramp = round(exc.ramp_s * rate)
    a, b = begin + ramp, end - ramp
    if exc.signal != 'stepped_sine':
        a += round(exc.period_s * rate)  # the loop's transient after the fade-in
    if b - a < 2:
        raise BagError(f'the excitation at {ns_to_s(int(stamp[begin])):.3f} s is too short to '
                       'analyse.')
    sl = slice(a, b)
    x = cols[name][sl]
    freqs, responses = estimate_responses(x, cols['applied_n'][sl], cols['position_m'][sl],
                                          rate, exc, on_reference)
    comp = cols.get('imc_compensation_n')
    imc = bool(comp is not None and np.any(comp[begin:end] != 0.0))
    y = cols['position_m'][sl]
    result = FrfResult(exc.injection, exc.signal, int(stamp[a]), int(stamp[b - 1]),
                       float(np.max(np.abs(x))), imc, freqs, responses,
                       margins(freqs, responses['L'].values), float(np.std(y)),
                       float(np.ptp(y)))
    add_model(result, config)
    return result


def add_model(result: FrfResult, config: AxisConfig) -> None:
    """
    Put the model's P and L beside the measured ones: linearised with sigma0, and rigid.

    The spring is the configured Dahl ``initial_stiffness_n_per_m`` (none without friction).
    """
    plant = config.driver.plant
    sigma0 = (plant.friction.initial_stiffness_n_per_m
              if plant.friction.model != 'none' else 0.0)
    loop = error_loop if result.injection == 'reference' else force_input_loop
    for label, k in (('sigma0', sigma0), ('rigid', 0.0)):
        p = plant_frf(plant, config.shared, result.freqs_hz, k)
        lm = loop(config.controller, config.shared, p, result.freqs_hz, result.imc_engaged)
        result.model[f'plant_{label}'] = p
        result.model[f'L_{label}'] = lm
        result.model_margins[label] = margins(result.freqs_hz, lm)
