"""
Summaries of step metrics that say what they left out, and the IMC's gain next to its price.

:func:`summarize` gives medians with the number of steps behind each (``n_<metric>``) and the
counts of what was left out: steps cut short (aborted, faulted: left out of every median and
never resolved), unsettled steps (settling time nan: not in the settling median), and steps
that are not :func:`~friction_drive_axis.core.steps.metrics.timed` (a move that is not
significant, or smaller than twice the noise band: their crossings, Delta-t and overshoot are
noise, so the medians of :data:`TIMED_KEYS` take timed steps only; the true ones likewise with
:func:`~friction_drive_axis.core.steps.metrics.true_timed`).

:func:`compare_controllers` is the headline with its price: the fraction of PID's median
Delta-t that PID + IMC removes, and the true jitter at rest of both; the figure is flagged
when either controller has fewer than :data:`MIN_REMOVAL_STEPS` steps behind its median (a
caller adds its own flags, e.g. a parameter change between the runs compared).
"""

import math
from typing import Dict, List, Optional, Sequence

from friction_drive_axis.core.config.sequencer import MetricsConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.steps.metrics import (in_position_measurable, StepMetrics, timed,
                                                    true_timed)
from friction_drive_axis.core.steps.resolution import Floor, resolution_floor
from friction_drive_axis.core.steps.settling import BAND_TOO_WIDE, NOT_SETTLED
import numpy as np

#: medians over every complete step with a finite value
MEDIAN_KEYS = ('settling_time_s', 'steady_state_error_mean_m',
               'steady_state_error_rms_m', 'steady_state_std_m', 'shift_se_m',
               'true_settling_time_s', 'true_steady_state_error_mean_m', 'true_jitter_rms_m')
#: medians over the timed steps only (``metrics.timed``): the crossings, delay and overshoot of
#: a step that did not measurably move, or that is smaller than the noise band, are noise
TIMED_KEYS = ('t50_s', 't90_s', 'rise_time_s', 'delay_s', 'overshoot_m', 'overshoot_pct')
#: the same on the true position, over the steps ``metrics.true_timed``
TRUE_TIMED_KEYS = ('true_t50_s', 'true_delay_s', 'true_overshoot_m', 'true_overshoot_pct')
#: fewest steps per controller behind a Delta-t removal figure that is not flagged
MIN_REMOVAL_STEPS = 3


def _median(values: List[float]) -> float:
    return float(np.median(values)) if values else math.nan


def summarize(metrics: Sequence[StepMetrics], aborted: Optional[Sequence[bool]] = None,
              faulted: Optional[Sequence[bool]] = None) -> Dict[str, float]:
    """
    Return the medians of the main metrics, each with its count, and what was left out.

    :param metrics: the steps.
    :param aborted: per step, True when it was cut short (``~/abort``, the output switched off,
        a stalled input): counted in ``aborted``, left out of every median and count.
    :param faulted: per step, True when the driver's output was off or faulted during its
        window: counted in ``faulted``, left out like an aborted step.
    :returns: ``steps``, ``aborted``, ``faulted``, ``complete``; of the complete steps
        ``significant``, ``accurate``, ``resolved``, ``in_position``, ``in_position_trivial``
        (the window not narrower than half the step), ``unsettled`` (not settled inside the
        window), ``settling_not_measurable`` (the band not narrower than half the step),
        ``true_unsettled`` and ``true_settling_not_measurable`` (the same on the true position),
        ``timed`` and
        ``true_timed``; ``resolved_fraction`` (of all steps); ``median_<key>`` and
        ``n_<key>`` for :data:`MEDIAN_KEYS` (complete steps), ``in_position_s`` (steps whose
        window is narrower than half the step), :data:`TIMED_KEYS` (complete timed steps) and
        :data:`TRUE_TIMED_KEYS`.
    """
    n = len(metrics)
    cut_a = list(aborted) if aborted is not None else [False] * n
    cut_f = list(faulted) if faulted is not None else [False] * n
    faulted_n = sum(bool(f) for f in cut_f)
    aborted_n = sum(bool(a) and not f for a, f in zip(cut_a, cut_f))
    complete = [m for m, a, f in zip(metrics, cut_a, cut_f) if not (a or f)]
    significant = [m for m in complete if m.significant]
    with_time = [m for m in complete if timed(m)]
    with_true_time = [m for m in complete if true_timed(m)]
    out: Dict[str, float] = {
        'steps': float(n), 'aborted': float(aborted_n), 'faulted': float(faulted_n),
        'complete': float(len(complete)), 'significant': float(len(significant)),
        'timed': float(len(with_time)), 'true_timed': float(len(with_true_time)),
        'accurate': float(sum(m.accurate for m in complete)),
        'resolved': float(sum(m.resolved for m in complete)),
        'in_position': float(sum(math.isfinite(m.in_position_s) for m in complete)),
        'in_position_trivial': float(sum(not in_position_measurable(m) for m in complete)),
        'unsettled': float(sum(m.settling_note == NOT_SETTLED for m in complete)),
        'settling_not_measurable': float(sum(m.settling_note == BAND_TOO_WIDE
                                             for m in complete)),
        'true_unsettled': float(sum(m.true_settling_note == NOT_SETTLED for m in complete)),
        'true_settling_not_measurable': float(sum(m.true_settling_note == BAND_TOO_WIDE
                                                  for m in complete)),
    }
    out['resolved_fraction'] = out['resolved'] / n if n else math.nan
    measurable = [m for m in complete if in_position_measurable(m)]
    for keys, steps in ((MEDIAN_KEYS, complete), (('in_position_s',), measurable),
                        (TIMED_KEYS, with_time), (TRUE_TIMED_KEYS, with_true_time)):
        for key in keys:
            values = [getattr(m, key) for m in steps if math.isfinite(getattr(m, key))]
            out[f'median_{key}'] = _median(values)
            out[f'n_{key}'] = float(len(values))
    return out


def metrics_floor(config: MetricsConfig, shared: SharedConfig, dwell_s: float) -> Floor:
    """Return the resolution floor of steps of ``dwell_s`` with these metric settings."""
    return resolution_floor(shared.encoder.effective[0], dwell_s, shared.dt_s,
                            config.steady_state_fraction, config.significance_alpha,
                            config.significance_batches, config.min_batch_samples(shared.dt_s))


def compare_controllers(pid: Dict[str, float], imc: Dict[str, float],
                        flags: Sequence[str] = ()) -> Dict[str, object]:
    """
    Return the IMC's gain and its price from the summaries of PID and PID + IMC steps.

    :param pid: :func:`summarize` of the PID steps.
    :param imc: :func:`summarize` of the PID + IMC steps.
    :param flags: the caller's reasons to distrust the comparison (kept, in order).
    :returns: ``delay_removed_fraction`` (of PID's median Delta-t, timed steps; nan when
        either is missing), the medians and step counts behind it, the same on the true
        position (``true_delay_removed_fraction``), the true jitter at rest of both and
        ``flags`` (a list of sentences; empty when nothing is wrong; a comparison without any
        Delta-t, e.g. without a nominal run, is not flagged: it has no figure).
    """
    def removed(key: str) -> float:
        p, i = pid[f'median_{key}'], imc[f'median_{key}']
        return 1.0 - i / p if math.isfinite(p) and math.isfinite(i) and p != 0.0 else math.nan
    out_flags = list(flags)
    n_pid, n_imc = int(pid['n_delay_s']), int(imc['n_delay_s'])
    if 0 < max(n_pid, n_imc) and min(n_pid, n_imc) < MIN_REMOVAL_STEPS:
        out_flags.append(f'from {n_pid} PID and {n_imc} PID + IMC timed steps with a delta-t '
                         f'(fewer than {MIN_REMOVAL_STEPS} per controller)')
    return {
        'delay_removed_fraction': removed('delay_s'),
        'pid_median_delay_s': pid['median_delay_s'], 'imc_median_delay_s': imc['median_delay_s'],
        'pid_steps': n_pid, 'imc_steps': n_imc,
        'true_delay_removed_fraction': removed('true_delay_s'),
        'pid_true_jitter_rms_m': pid['median_true_jitter_rms_m'],
        'imc_true_jitter_rms_m': imc['median_true_jitter_rms_m'],
        'flags': out_flags,
    }


def format_comparison(c: Dict[str, object]) -> str:
    """
    Return the comparison as one sentence (and its flags), e.g.

    ``PID + IMC removes 97.3 % of PID's median delta-t (6 and 6 timed steps) for a true
    jitter at rest of 1.93 nm against PID's 0.82 nm (x2.4)``.
    """
    removed = c['delay_removed_fraction']
    if math.isfinite(removed):
        gain = (f"PID + IMC removes {removed * 100:.1f} % of PID's median delta-t "
                f'({c["pid_steps"]} and {c["imc_steps"]} timed steps)')
    elif c['pid_steps'] or c['imc_steps']:
        gain = (f'the delta-t removed by PID + IMC is unknown ({c["pid_steps"]} and '
                f'{c["imc_steps"]} timed steps)')
    else:
        gain = 'the delta-t removed by PID + IMC is unknown (no step has a delta-t)'
    jp, ji = c['pid_true_jitter_rms_m'], c['imc_true_jitter_rms_m']
    if math.isfinite(jp) and math.isfinite(ji):
        ratio = f' (x{ji / jp:.1f})' if jp > 0.0 else ''
        price = (f" for a true jitter at rest of {ji * 1e9:.2f} nm against PID's "
                 f'{jp * 1e9:.2f} nm{ratio}')
    else:
        price = '; its price, the true jitter at rest, is unknown (no true position)'
    text = gain + price
    for flag in c['flags']:
        text += f'\n  FLAGGED: {flag}'
    return text
