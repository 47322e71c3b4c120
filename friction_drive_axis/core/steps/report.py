"""
Step reports: one finished step as data, event key/values, numeric record and line for people.

A :class:`StepReport` is what the step sequencer publishes once per step on ``step_events``
(diagnostic_msgs/DiagnosticArray, one DiagnosticStatus): :func:`step_event_values` writes it,
:func:`parse_step_event` reads it back exactly (floats as ``repr()``), :func:`windows_of` gives
the metric windows of a plan's reports, so an analysis of a recording recomputes the same
metrics with ``core.steps.metrics.analyze_steps``, and :func:`format_step_reply` is the one-line
result a service reply and the status message carry.
"""

from dataclasses import dataclass, fields
import math
import typing
from typing import List, Mapping, Optional, Sequence, Tuple

from friction_drive_axis.core.config.sequencer import MetricsConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.steps.metrics import StepMetrics, StepWindow, timed, TRUE_FIELDS
from friction_drive_axis.core.steps.settling import BAND_TOO_WIDE
from friction_drive_axis.interface import STEP_EVENT_KEYS, STEP_EVENT_WINDOW_KEYS
from friction_drive_axis.timebase import NS_PER_S, ns_to_s


@dataclass(frozen=True)
class StepReport:
    """One finished step: what was commanded, its window, what arrived and its metrics."""

    step_id: int
    plan_id: int
    kind: str
    size_m: float
    target_m: float
    command_stamp_ns: int
    window_end_ns: int
    metrics: StepMetrics
    samples: int
    missing_samples: int
    timed_out: bool = False
    aborted: bool = False
    controller: str = 'unknown'

    @property
    def direction(self) -> int:
        """Return +1 for a forward step, -1 for a reverse one."""
        return 1 if self.size_m > 0 else -1

    @property
    def in_position(self) -> bool:
        """Return whether the step was in position inside its window."""
        return math.isfinite(self.metrics.in_position_s)

    @property
    def in_position_stamp_ns(self) -> Optional[int]:
        """Return the time from which the position stayed in position (None: never)."""
        if not self.in_position:
            return None
        return self.command_stamp_ns + round(self.metrics.in_position_s * NS_PER_S)

    @property
    def ok(self) -> bool:
        """Return whether the step was in position and resolved, neither cut nor timed out."""
        return (self.in_position and self.metrics.resolved and not self.timed_out
                and not self.aborted)


# -- step events --------------------------------------------------------------------------------
_METRIC_TYPES = typing.get_type_hints(StepMetrics)


def _text(value: object) -> str:
    if isinstance(value, float):
        return repr(value)
    if value is None:
        return ''
    return str(value)


def step_event_values(report: StepReport) -> List[Tuple[str, str]]:
    """
    Return the key/values of a step event.

    Keys: ``STEP_EVENT_KEYS``, then ``STEP_EVENT_WINDOW_KEYS``, then every
    :class:`StepMetrics` field not already given but the ``true_*`` ones (the sequencer does
    not know the true position). Floats are written with ``repr()`` (exact round trip, ``nan``
    for missing values), booleans as ``True``/``False``; ``in_position_stamp_ns`` is empty for
    a step that was never in position.
    """
    own = {'step_id': report.step_id, 'plan_id': report.plan_id, 'size_m': report.size_m,
           'direction': report.direction, 'target_m': report.target_m,
           'command_stamp_ns': report.command_stamp_ns,
           'in_position_stamp_ns': report.in_position_stamp_ns,
           'controller': report.controller,
           'kind': report.kind, 'window_end_ns': report.window_end_ns,
           'samples': report.samples, 'missing_samples': report.missing_samples,
           'timed_out': report.timed_out, 'aborted': report.aborted}
    out = [(key, _text(own[key])) for key in STEP_EVENT_KEYS + STEP_EVENT_WINDOW_KEYS]
    for f in fields(StepMetrics):
        if f.name not in own and f.name not in TRUE_FIELDS:
            out.append((f.name, _text(getattr(report.metrics, f.name))))
    return out


#: the numeric keys of a step event that are not stamps (the header carries the command stamp),
#: in event order: the names of a ``step_results`` record (see :func:`step_result_values`)
_OWN_NUMERIC = ('step_id', 'plan_id', 'size_m', 'direction', 'target_m', 'samples',
                'missing_samples', 'timed_out', 'aborted')
STEP_RESULT_FIELDS = _OWN_NUMERIC + tuple(
    f.name for f in fields(StepMetrics)
    if f.name not in _OWN_NUMERIC and f.name not in TRUE_FIELDS
    and _METRIC_TYPES[f.name] in (int, float, bool))


def step_result_values(report: StepReport) -> List[float]:
    """
    Return the values of a step's numeric record, in :data:`STEP_RESULT_FIELDS` order.

    The same numbers as :func:`step_event_values` (SI, as the metrics define them; booleans
    1.0/0.0; NaN where a metric is undefined), as floats a plotting tool reads by name; the text
    keys (controller, kind, notes) and the stamps stay in the event only.
    """
    return [float(getattr(report if name in _OWN_NUMERIC else report.metrics, name))
            for name in STEP_RESULT_FIELDS]


def _parse(key: str, tp: type, text: str) -> object:
    if tp is bool:
        if text not in ('True', 'False'):
            raise ValueError(f'step event {key!r}: expected True or False, got {text!r}')
        return text == 'True'
    return tp(text)


def parse_step_event(values: Mapping[str, str]) -> StepReport:
    """
    Read a step event's key/values back (the inverse of :func:`step_event_values`).

    The ``true_*`` metrics are not in an event: they keep their defaults.

    :raises ValueError: a key is missing or a value does not parse.
    """
    def get(key: str, tp: type) -> object:
        if key not in values:
            raise ValueError(f'step event without {key!r}')
        return _parse(key, tp, values[key])
    metrics = StepMetrics(**{f.name: get(f.name, _METRIC_TYPES[f.name])
                             for f in fields(StepMetrics) if f.name not in TRUE_FIELDS})
    return StepReport(get('step_id', int), get('plan_id', int), get('kind', str),
                      get('size_m', float), get('target_m', float),
                      get('command_stamp_ns', int), get('window_end_ns', int), metrics,
                      get('samples', int), get('missing_samples', int),
                      get('timed_out', bool), get('aborted', bool), get('controller', str))


def windows_of(reports: Sequence[StepReport]) -> List[StepWindow]:
    """
    Return the metric windows of the reports of one plan, in step order.

    ``analyze_steps(t, y, windows_of(reports), ...)`` on a recording of every sample gives the
    reports' metrics (``index`` aside, which counts from 0 in the plan).
    """
    return [StepWindow(ns_to_s(r.command_stamp_ns), r.size_m, r.target_m, ns_to_s(r.window_end_ns))
            for r in sorted(reports, key=lambda r: r.step_id)]


# -- text for people -------------------------------------------------------------------------
def in_position_text(config: MetricsConfig, shared: SharedConfig) -> str:
    """
    Return how a single step is judged in position, for the log at start.

    E.g. ``in position: within 2.42 nm of the target for 10 ms (3 sigma_enc / sqrt(11), the
    default of in_position_window_m = 0) and within the settling band max(10 % of the step,
    2.42 nm)``.
    """
    noise = shared.encoder.effective[0]
    window = config.in_position_m(noise, shared.dt_s)
    floor = config.noise_floor_m(noise, shared.dt_s)
    n = config.smoothing_samples(shared.dt_s)
    how = ('set by in_position_window_m' if config.in_position_window_m else
           f'3 sigma_enc / sqrt({n}) with sigma_enc = {format_length(noise)}, the default of '
           'in_position_window_m = 0')
    return (f'in position: within {format_length(window)} of the target for '
            f'{config.in_position_dwell_s * 1e3:g} ms ({how}) and within the settling band '
            f'max(10 % of the step, {format_length(floor)})')


def format_length(x_m: float, signed: bool = False) -> str:
    """Return a length for people: nm (2 decimals below 10 nm) below 10 um, um, else mm."""
    sign = '+' if signed else ''
    if not math.isfinite(x_m):
        return 'n/a'
    a = abs(x_m)
    if a < 1e-8:
        return f'{x_m * 1e9:{sign}.2f} nm'
    if a < 1e-5:
        return f'{x_m * 1e9:{sign}.1f} nm'
    if a < 1e-2:
        return f'{x_m * 1e6:{sign}.3f} um'
    return f'{x_m * 1e3:{sign}.4f} mm'


def format_ms(t_s: float) -> str:
    """Return a duration in ms with one decimal, 'n/a' when undefined."""
    return f'{t_s * 1e3:.1f} ms' if math.isfinite(t_s) else 'n/a'


def _settled_text(m: StepMetrics) -> str:
    if math.isfinite(m.settling_time_s):
        return f'settled {format_ms(m.settling_time_s)} (last exit from +-' \
            f'{format_length(m.settling_band_m)})'
    if m.settling_note == BAND_TOO_WIDE:
        return (f'settling not measurable (band +-{format_length(m.settling_band_m)} not '
                'narrower than half the step)')
    return f'not settled inside the window (band +-{format_length(m.settling_band_m)})'


def _resolved_text(m: StepMetrics) -> str:
    move = f'moved {format_length(m.shift_m, True)} +- {format_length(m.shift_se_m)}'
    if m.resolved:
        return f'resolved ({move})'
    why = [w for w, bad in (('not significant', not m.significant),
                            ('not accurate', not m.accurate)) if bad]
    return f'NOT resolved: {" and ".join(why)} ({move})'


def format_step_reply(report: StepReport) -> str:
    """
    Return the one-line result of a step.

    E.g. ``+25.0 nm (target 25.0 nm): in position 49.5 ms, t90 44.5 ms, settled 130.0 ms
    (last exit from +-2.5 nm), ss error -0.04 nm, ss RMS 3.3 nm, resolved (moved +25.0 nm +-
    0.5 nm)``; a step never in position says ``not in position after 2 s (error +4.10 nm,
    window +-2.42 nm)``; the t90 of a step that is not timed (``metrics.timed``) is ``n.s.``
    (not significant) or ``n/m`` (inside its noise band).
    """
    m = report.metrics
    window = (report.window_end_ns - report.command_stamp_ns) / NS_PER_S
    if report.in_position:
        place = f'in position {format_ms(m.in_position_s)}'
        if not m.in_position_window_m < 0.5 * abs(report.size_m):
            place += (f' (window +-{format_length(m.in_position_window_m)} not narrower than '
                      'half the step)')
    else:
        place = (f'not in position after {window:g} s (error '
                 f'{format_length(m.steady_state_error_mean_m, True)}, window '
                 f'+-{format_length(m.in_position_window_m)})')
    t90 = format_ms(m.t90_s) if timed(m) else 'n.s.' if not m.significant else 'n/m'
    parts = [place, f't90 {t90}', _settled_text(m),
             f'ss error {format_length(m.steady_state_error_mean_m, True)}',
             f'ss RMS {format_length(m.steady_state_error_rms_m)}', _resolved_text(m)]
    if report.timed_out:
        parts.append(f'timed out after {window:g} s')
    if report.aborted:
        parts.append('aborted')
    if report.missing_samples:
        parts.append(f'{report.missing_samples} samples missing')
    head = f'{format_length(report.size_m, True)} (target {format_length(report.target_m)})'
    return f'{head}: ' + ', '.join(parts)
