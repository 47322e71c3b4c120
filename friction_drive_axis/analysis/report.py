"""
The bag report as data, text table, CSV and one self-contained HTML page.

:func:`report_data` is the JSON document (SI units, ``null`` for missing values):
the bag (topics, counts, warnings, configuration source), the steps (recomputed metrics, live
metrics and the fields where they differ), the summaries per controller, the Delta-t removed by
the IMC, the loop timing. :func:`format_table` renders the steps in nm and ms (the table of
:mod:`~friction_drive_axis.analysis.step_table`); :func:`write_csv` writes ``steps.csv`` and
``summary.csv``; :func:`write_html` writes the report with every figure embedded as a base64
PNG.
"""

import base64
import csv
import html
import io
import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

from friction_drive_axis import __version__
from friction_drive_axis.analysis.step_table import (fixed, metric_cells, metric_heads,
                                                     metrics_table)
from friction_drive_axis.analysis.steps import Analysis, AnalyzedStep
from friction_drive_axis.analysis.timing import RecordedTiming
from friction_drive_axis.timebase import ns_to_s
from matplotlib.figure import Figure

STEP_COLUMNS = ('plan_id', 'step_id', 'kind', 'controller', 'time_s', 'window_end_s')


def step_data(step: AnalyzedStep) -> Dict[str, Any]:
    """Return one step as a flat mapping (metrics, then live metrics and mismatches)."""
    out: Dict[str, Any] = {'plan_id': step.plan_id, 'step_id': step.step_id, 'kind': step.kind,
                           'controller': step.controller, 'time_s': ns_to_s(step.time_ns),
                           'window_end_s': ns_to_s(step.window_end_ns)}
    out.update(step.metrics.as_dict())
    out['live'] = step.live.as_dict() if step.live is not None else None
    out['matches_live'] = (not step.mismatches()) if step.live is not None else None
    out['mismatches'] = step.mismatches()
    return out


def bag_data(analysis: Analysis) -> Dict[str, Any]:
    """Return what the report says about the bag itself."""
    run = analysis.run
    meta = run.rosbag2_metadata
    js = run.joint_states
    duration = float(ns_to_s(js.stamp_ns.max() - js.stamp_ns.min())) if len(js) else 0.0
    return {
        'path': str(run.path), 'size_bytes': run.size_bytes, 'namespace': run.namespace,
        'topics': {name: {'type': t.type_name, 'count': t.count}
                   for name, t in run.topics.items()},
        'joint_states_samples': len(js), 'duration_s': duration,
        'truncated': run.truncated, 'closed': meta is not None, 'warnings': run.warnings,
        'config_source': run.config_source, 'step_source': analysis.source,
        'time_bases': len(analysis.segments), 'notes': analysis.notes,
    }


def report_data(analysis: Analysis, timing: RecordedTiming,
                compare: Optional[Analysis] = None) -> Dict[str, Any]:
    """Return the whole report as a JSON-ready mapping."""
    out: Dict[str, Any] = {
        'tool': f'analyze_bag (friction_drive_axis {__version__})',
        'bag': bag_data(analysis),
        'steps': [step_data(s) for s in analysis.steps],
        'summary': analysis.summaries(),
        'delay_removed_fraction': analysis.delay_removed_fraction(),
        'timing': timing.summary(),
    }
    live = [s for s in analysis.steps if s.live is not None]
    out['live_comparison'] = {'steps_with_live_metrics': len(live),
                              'steps_matching': sum(not s.mismatches() for s in live)}
    if compare is not None:
        both = Analysis(analysis.run, 'combined', analysis.steps + compare.steps, [])
        out['compare'] = {'bag': bag_data(compare),
                          'steps': [step_data(s) for s in compare.steps],
                          'summary': compare.summaries(),
                          'combined_summary': both.summaries(),
                          'delay_removed_fraction': both.delay_removed_fraction()}
    return out


def format_table(steps: Sequence[AnalyzedStep]) -> str:
    """Render the analyzed steps in nm and ms, one line each, compared with the live metrics."""
    return metrics_table(
        [s.metrics for s in steps], f'{"plan":>4} {"step":>4} {"ctrl":>7}',
        [f'{s.plan_id:>4} {s.step_id:>4} {s.controller:>7}' for s in steps],
        ['-' if s.live is None else ('same' if not s.mismatches() else 'DIFFERS') for s in steps])


def format_summary(analysis: Analysis) -> str:
    """Return one line per controller with the medians, and the Delta-t the IMC removed."""
    lines = []
    for controller, s in analysis.summaries().items():
        if controller == 'all' and len(analysis.by_controller()) < 2:
            continue
        lines.append(f'{controller}: {int(s["steps"])} steps, median t50 '
                     f'{fixed(s["median_t50_s"], 1e3, 0, 1).strip()} ms, median dt '
                     f'{fixed(s["median_delay_s"], 1e3, 0, 1).strip()} ms, median ss RMS '
                     f'{fixed(s["median_steady_state_error_rms_m"], 1e9, 0, 2).strip()} nm, '
                     f'resolved {s["resolved_fraction"] * 100:.0f} %')
    removed = analysis.delay_removed_fraction()
    if math.isfinite(removed):
        lines.append(f'PID + IMC removes {removed * 100:.1f} % of the median delta-t of PID')
    return '\n'.join(lines)


def write_csv(analysis: Analysis, directory: Path) -> List[Path]:
    """Write ``steps.csv`` (one row per step, SI) and ``summary.csv``; return the paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    rows = [step_data(s) for s in analysis.steps]
    steps_path = directory / 'steps.csv'
    fields = [k for k in (rows[0] if rows else {}) if k not in ('live', 'mismatches')]
    with open(steps_path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.DictWriter(stream, fieldnames=fields or list(STEP_COLUMNS),
                                extrasaction='ignore')
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _csv(v) for k, v in row.items()})
    summary_path = directory / 'summary.csv'
    summaries = analysis.summaries()
    keys = sorted({k for s in summaries.values() for k in s})
    with open(summary_path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(['controller', *keys])
        for controller, s in summaries.items():
            writer.writerow([controller, *[_csv(s.get(k)) for k in keys]])
    return [steps_path, summary_path]


def _csv(value: Any) -> Any:
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ''
    return value


def png_bytes(fig: Figure, dpi: int = 110) -> bytes:
    """Render a figure as PNG."""
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=dpi)
    return buf.getvalue()


_CSS = """body{font-family:sans-serif;margin:2em;max-width:1200px;color:#222}
table{border-collapse:collapse;font-size:12px;margin:1em 0}
td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}th{background:#eee}
td.l,th.l{text-align:left}.warn{color:#b00}img{max-width:100%;border:1px solid #ddd}
pre{background:#f6f6f6;padding:1em;font-size:12px;overflow-x:auto}"""


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]], left: int = 1) -> str:
    def cell(tag: str, k: int, v: Any) -> str:
        cls = ' class="l"' if k < left else ''
        return f'<{tag}{cls}>{html.escape(str(v))}</{tag}>'
    out = ['<table><tr>' + ''.join(cell('th', k, h) for k, h in enumerate(header)) + '</tr>']
    for row in rows:
        out.append('<tr>' + ''.join(cell('td', k, v) for k, v in enumerate(row)) + '</tr>')
    return '\n'.join(out) + '</table>'


def _num(x: Any, scale: float, digits: int) -> str:
    if not isinstance(x, float) or not math.isfinite(x):
        return '-'
    return f'{x * scale:.{digits}f}'


def write_html(path: Path, analysis: Analysis, timing: RecordedTiming, images: Dict[str, bytes],
               compare: Optional[Analysis] = None, extra: str = '') -> Path:
    """
    Write the self-contained HTML report; return its path.

    :param images: PNG images by figure stem (``run``, ``steps``, ``compare``, ``imc``,
        ``timing``), embedded as base64.
    :param extra: further HTML sections (the frequency response and friction identification),
        placed after the figures.
    """
    data = report_data(analysis, timing, compare)
    bag = data['bag']
    parts = [f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>Step report: '
             f'{html.escape(Path(bag["path"]).name)}</title><style>{_CSS}</style></head><body>',
             f'<h1>Step report: {html.escape(str(bag["path"]))}</h1>',
             f'<p>{html.escape(data["tool"])}; axis <b>{html.escape(bag["namespace"])}</b>, '
             f'{bag["joint_states_samples"]} joint_states samples over '
             f'{bag["duration_s"]:.2f} s, {bag["size_bytes"] / 1e6:.1f} MB; steps from '
             f'<b>{html.escape(bag["step_source"])}</b>; configuration from '
             f'{html.escape(bag["config_source"])}.</p>']
    for text in bag['warnings'] + bag['notes']:
        parts.append(f'<p class="warn">{html.escape(text)}</p>')
    parts.append('<h2>Summary</h2>')
    rows = []
    for controller, s in data['summary'].items():
        rows.append([controller, int(s['steps']), _num(s['median_t50_s'], 1e3, 1),
                     _num(s['median_t90_s'], 1e3, 1), _num(s['median_settling_time_s'], 1e3, 1),
                     _num(s['median_delay_s'], 1e3, 1),
                     _num(s['median_steady_state_error_rms_m'], 1e9, 2),
                     f'{s["resolved_fraction"] * 100:.0f} %'
                     if math.isfinite(s['resolved_fraction']) else '-'])
    parts.append(_table(['controller', 'steps', 'median t50 [ms]', 'median t90 [ms]',
                         'median settling [ms]', 'median delta-t [ms]', 'median ss RMS [nm]',
                         'resolved'], rows))
    removed = data['delay_removed_fraction']
    if isinstance(removed, float) and math.isfinite(removed):
        parts.append(f'<p>PID + IMC removes <b>{removed * 100:.1f} %</b> of the median '
                     'delta-t of PID alone.</p>')
    if compare is not None:
        c = data['compare']
        parts.append(f'<p>Compared with {html.escape(c["bag"]["path"])}: combined, PID + IMC '
                     f'removes {_num(c["delay_removed_fraction"], 100.0, 1)} % of the median '
                     'delta-t of PID.</p>')
    for stem, title in (('run', 'Position and set-point'), ('steps', 'Steps aligned'),
                        ('compare', 'PID against PID + IMC'), ('imc', 'IMC internals'),
                        ('timing', 'Loop timing')):
        if stem in images:
            data64 = base64.b64encode(images[stem]).decode('ascii')
            parts.append(f'<h2>{title}</h2><img alt="{stem}" '
                         f'src="data:image/png;base64,{data64}">')
    if extra:
        parts.append(extra)
    parts.append('<h2>Steps</h2>')
    rows = []
    for s in analysis.steps:
        rows.append([s.plan_id, s.step_id, s.kind, s.controller, *metric_cells(s.metrics, False),
                     '-' if s.live is None else ('same' if not s.mismatches() else
                                                 'differs: ' + ', '.join(s.mismatches()))])
    parts.append(_table(['plan', 'step', 'kind', 'controller', *metric_heads(True),
                         'live metrics'], rows, left=4))
    parts.append('<h2>Loop timing</h2>')
    rows = [[name, s['count'], _num(s['p50_s'], 1e3, 4), _num(s['p99_s'], 1e3, 4),
             _num(s['p999_s'], 1e3, 4), _num(s['max_s'], 1e3, 4)]
            for name, s in data['timing'].items()]
    parts.append(_table(['series', 'samples', 'p50 [ms]', 'p99 [ms]', 'p99.9 [ms]',
                         'max [ms]'], rows))
    parts.append('<h2>Topics</h2>')
    parts.append(_table(['topic', 'type', 'messages'],
                        [[n, t['type'], t['count']] for n, t in sorted(bag['topics'].items())],
                        left=2))
    last: Dict[str, Any] = {}
    for status in analysis.run.diagnostics:
        last[status.name] = status
    if last:
        parts.append('<h2>Last diagnostics of each node</h2>')
        for name, status in sorted(last.items()):
            parts.append(f'<h3>{html.escape(name)}: {html.escape(status.message)}</h3>')
            parts.append(_table(['key', 'value'], sorted(status.values.items()), left=2))
    parts.append('</body></html>')
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(parts), encoding='utf-8')
    return path
