"""
Step reports: one finished step as data, as step_events key/values, and as a line for people.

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

from friction_drive_axis.core.steps.metrics import StepMetrics, StepWindow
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
    def settled(self) -> bool:
        """Return whether the step settled inside its window."""
        return math.isfinite(self.metrics.settling_time_s)

    @property
    def settle_stamp_ns(self) -> Optional[int]:
        """Return the time the position entered the settling band for good (None: never)."""
        if not self.settled:
            return None
        return self.command_stamp_ns + round(self.metrics.settling_time_s * NS_PER_S)

    @property
    def ok(self) -> bool:
        """Return whether the step settled, was resolved, and was neither cut nor timed out."""
        return (self.settled and self.metrics.resolved and not self.timed_out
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
    :class:`StepMetrics` field not already given. Floats are written with ``repr()`` (exact
    round trip, ``nan`` for missing values), booleans as ``True``/``False``;
    ``settle_stamp_ns`` is empty for a step that did not settle.
    """
    own = {'step_id': report.step_id, 'plan_id': report.plan_id, 'size_m': report.size_m,
           'direction': report.direction, 'target_m': report.target_m,
           'command_stamp_ns': report.command_stamp_ns,
           'settle_stamp_ns': report.settle_stamp_ns, 'controller': report.controller,
           'kind': report.kind, 'window_end_ns': report.window_end_ns,
           'samples': report.samples, 'missing_samples': report.missing_samples,
           'timed_out': report.timed_out, 'aborted': report.aborted}
    out = [(key, _text(own[key])) for key in STEP_EVENT_KEYS + STEP_EVENT_WINDOW_KEYS]
    for f in fields(StepMetrics):
        if f.name not in own:
            out.append((f.name, _text(getattr(report.metrics, f.name))))
    return out


def _parse(key: str, tp: type, text: str) -> object:
    if tp is bool:
        if text not in ('True', 'False'):
            raise ValueError(f'step event {key!r}: expected True or False, got {text!r}')
        return text == 'True'
    return tp(text)


def parse_step_event(values: Mapping[str, str]) -> StepReport:
    """
    Read a step event's key/values back (the inverse of :func:`step_event_values`).

    :raises ValueError: a key is missing or a value does not parse.
    """
    def get(key: str, tp: type) -> object:
        if key not in values:
            raise ValueError(f'step event without {key!r}')
        return _parse(key, tp, values[key])
    metrics = StepMetrics(**{f.name: get(f.name, _METRIC_TYPES[f.name])
                             for f in fields(StepMetrics)})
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
def format_length(x_m: float, signed: bool = False) -> str:
    """Return a length for people: nm below 10 um, um below 10 mm, else mm."""
    sign = '+' if signed else ''
    if not math.isfinite(x_m):
        return 'n/a'
    a = abs(x_m)
    if a < 1e-5:
        return f'{x_m * 1e9:{sign}.1f} nm'
    if a < 1e-2:
        return f'{x_m * 1e6:{sign}.3f} um'
    return f'{x_m * 1e3:{sign}.4f} mm'


def format_ms(t_s: float) -> str:
    """Return a duration in ms with one decimal, 'n/a' when undefined."""
    return f'{t_s * 1e3:.1f} ms' if math.isfinite(t_s) else 'n/a'


def format_step_reply(report: StepReport) -> str:
    """
    Return the one-line result of a step.

    E.g. ``+25.0 nm (target 25.0 nm): t90 31.2 ms, settled 38.5 ms, ss RMS 2.7 nm, resolved``.
    """
    m = report.metrics
    parts = [f't90 {format_ms(m.t90_s)}',
             f'settled {format_ms(m.settling_time_s)}' if report.settled else 'not settled',
             f'ss RMS {format_length(m.steady_state_error_rms_m)}',
             'resolved' if m.resolved else 'NOT resolved']
    if report.timed_out:
        window = (report.window_end_ns - report.command_stamp_ns) / NS_PER_S
        parts.append(f'timed out after {window:g} s')
    if report.aborted:
        parts.append('aborted')
    if report.missing_samples:
        parts.append(f'{report.missing_samples} samples missing')
    head = f'{format_length(report.size_m, True)} (target {format_length(report.target_m)})'
    return f'{head}: ' + ', '.join(parts)
