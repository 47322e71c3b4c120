"""
The bag report as data, text table, CSV and one self-contained HTML page.

:func:`report_data` is the JSON document (SI units, ``null`` for missing values):
the run's configuration (gains, IMC cut-off and mode, encoder, rate), the bag (topics, counts,
warnings, configuration source), the steps (recomputed metrics, live metrics and the fields
where they differ, whether each was cut short or ran while the output was off), the summaries
per controller (with the counts behind every median), the IMC's gain next to its price (Delta-t
removed and the true jitter at rest of both, flagged when few steps or a parameter change are
behind it), the loop timing. :func:`format_table` renders the steps in nm and ms (the table of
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
from friction_drive_axis.analysis.step_table import (fixed, LEGEND, metric_cells, metric_heads,
                                                     metrics_table)
from friction_drive_axis.analysis.steps import Analysis, AnalyzedStep
from friction_drive_axis.analysis.timing import RecordedTiming
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.steps.summary import format_comparison, metrics_floor
from friction_drive_axis.timebase import ns_to_s
from matplotlib.figure import Figure
import numpy as np

STEP_COLUMNS = ('plan_id', 'step_id', 'kind', 'controller', 'time_s', 'window_end_s', 'aborted',
                'faulted')


def run_configuration(config: Optional[AxisConfig]) -> Dict[str, Any]:
    """Return what a reader needs to know the run by: gains, IMC, encoder, rate, DAC."""
    if config is None:
        return {}
    noise, resolution = config.shared.encoder.effective
    pid, imc = config.controller.pid, config.controller.imc
    return {'rate_hz': config.shared.rate_hz, 'clock_mode': config.shared.clock_mode,
            'dac_bits': config.shared.dac_bits, 'encoder_preset': config.shared.encoder.preset,
            'encoder_noise_std_m': noise, 'encoder_resolution_m': resolution,
            'kp_n_per_m': pid.kp_n_per_m, 'ki_n_per_m_s': pid.ki_n_per_m_s,
            'kd_n_s_per_m': pid.kd_n_s_per_m, 'imc_enabled_at_start': imc.enabled,
            'imc_cutoff_hz': imc.cutoff_hz, 'imc_order': imc.order,
            'imc_model_input': imc.model_input, 'friction': config.driver.plant.friction.model,
            'backend': config.driver.backend}


def format_configuration(c: Dict[str, Any]) -> str:
    """Return the run's configuration as one line for people (empty without one)."""
    if not c:
        return ''
    return (f'configuration: {c["backend"]} backend, {c["rate_hz"]:g} Hz {c["clock_mode"]}, '
            f'Kp {c["kp_n_per_m"] * 1e-6:.3g} N/um, Ki {c["ki_n_per_m_s"] * 1e-6:.3g} '
            f'N/(um s), Kd {c["kd_n_s_per_m"] * 1e-3:.3g} kN s/m, IMC order {c["imc_order"]} at '
            f'{c["imc_cutoff_hz"]:g} Hz ({c["imc_model_input"]} model input), encoder '
            f'{c["encoder_preset"]} (sigma {c["encoder_noise_std_m"] * 1e9:.3g} nm, counts '
            f'{c["encoder_resolution_m"] * 1e9:g} nm), {c["dac_bits"]}-bit DAC, friction '
            f'{c["friction"]}')


def floor_data(analysis: Analysis) -> Optional[Dict[str, Any]]:
    """
    Return the resolution floor of the run's steps: configured, and measured per controller.

    For the median dwell of the analyzed steps: ``configured_m`` from the encoder noise alone,
    ``measured_m`` per controller from the median standard error of the shifts measured.
    """
    config = analysis.run.config
    if config is None or not analysis.steps:
        return None
    dwell = float(np.median([ns_to_s(s.window_end_ns - s.time_ns) for s in analysis.steps]))
    floor = metrics_floor(config.sequencer.metrics, config.shared, dwell)
    return {'dwell_s': dwell, 'window_samples': floor.window_samples, 'alpha': floor.alpha,
            'configured_m': floor.configured_m,
            'measured_m': {c: floor.measured_m(s['median_shift_se_m'])
                           for c, s in analysis.summaries().items()}}


def format_floor(f: Optional[Dict[str, Any]]) -> str:
    """Return the resolution floor as one line for people (empty without one)."""
    if not f:
        return ''
    measured = ', '.join(f'{c} {fixed(v, 1e9, 0, 3).strip()} nm'
                         for c, v in f['measured_m'].items() if c != 'all')
    return (f'resolution floor (one-sided alpha {f["alpha"]:g}, steady states of '
            f'{f["window_samples"]} samples, dwell {f["dwell_s"]:g} s): '
            f'{fixed(f["configured_m"], 1e9, 0, 3).strip()} nm from the encoder noise alone; '
            f'with the noise measured: {measured}')


def step_data(step: AnalyzedStep) -> Dict[str, Any]:
    """Return one step as a flat mapping (metrics, then live metrics and mismatches)."""
    out: Dict[str, Any] = {'plan_id': step.plan_id, 'step_id': step.step_id, 'kind': step.kind,
                           'controller': step.controller, 'time_s': ns_to_s(step.time_ns),
                           'window_end_s': ns_to_s(step.window_end_ns),
                           'aborted': step.aborted, 'faulted': step.faulted}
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
        'configuration': run_configuration(analysis.run.config),
        'bag': bag_data(analysis),
        'steps': [step_data(s) for s in analysis.steps],
        'summary': analysis.summaries(),
        'comparison': analysis.comparison(),
        'resolution_floor': floor_data(analysis),
        'delay_removed_fraction': analysis.delay_removed_fraction(),
        'timing': timing.summary(),
    }
    live = [s for s in analysis.steps if s.live is not None]
    out['live_comparison'] = {'steps_with_live_metrics': len(live),
                              'steps_matching': sum(not s.mismatches() for s in live)}
    if compare is not None:
        both = combined(analysis, compare)
        out['compare'] = {'configuration': run_configuration(compare.run.config),
                          'bag': bag_data(compare),
                          'steps': [step_data(s) for s in compare.steps],
                          'summary': compare.summaries(),
                          'combined_summary': both.summaries(),
                          'comparison': both.comparison(),
                          'delay_removed_fraction': both.delay_removed_fraction()}
    return out


def combined(analysis: Analysis, other: Analysis) -> Analysis:
    """Return the steps of two bags as one analysis (for a comparison across bags)."""
    configs = {('first', k): v for k, v in analysis.plan_configs.items()}
    configs.update({('second', k): v for k, v in other.plan_configs.items()})
    return Analysis(analysis.run, 'combined', analysis.steps + other.steps, [], [], configs)


def _cut(step: AnalyzedStep) -> str:
    return 'faulted' if step.faulted else 'aborted' if step.aborted else ''


def format_table(steps: Sequence[AnalyzedStep]) -> str:
    """Render the analyzed steps in nm and ms, one line each, compared with the live metrics."""
    return metrics_table(
        [s.metrics for s in steps], f'{"plan":>4} {"step":>4} {"ctrl":>7} {"cut":>7}',
        [f'{s.plan_id:>4} {s.step_id:>4} {s.controller:>7} {_cut(s):>7}' for s in steps],
        ['-' if s.live is None else ('same' if not s.mismatches() else 'DIFFERS') for s in steps])


def format_controller_summary(controller: str, s: Dict[str, float]) -> str:
    """Return one controller's medians, each with the steps behind it, and what was left out."""
    n = int(s['steps'])

    def ms(key: str) -> str:
        return f'{fixed(s["median_" + key], 1e3, 0, 1).strip()} ms ({s["n_" + key]:.0f})'

    def nm(key: str) -> str:
        return f'{fixed(s["median_" + key], 1e9, 0, 2).strip()} nm ({s["n_" + key]:.0f})'
    left_out = [f'{s[k]:.0f} {k}' for k in ('aborted', 'faulted') if s[k]]
    return (f'{controller}: {n} steps' + (f' ({", ".join(left_out)}: left out)' if left_out
                                          else '')
            + f'; {s["significant"]:.0f} significant, {s["accurate"]:.0f} accurate, '
            f'{s["resolved"]:.0f} resolved; median (steps behind it) t50 {ms("t50_s")}, dt '
            f'{ms("delay_s")}, true dt {ms("true_delay_s")}, settling {ms("settling_time_s")} '
            f'[{s["unsettled"]:.0f} unsettled], true settling {ms("true_settling_time_s")} '
            f'[{s["true_unsettled"]:.0f} unsettled], in position {ms("in_position_s")}, ss RMS '
            f'{nm("steady_state_error_rms_m")}, true jitter at rest {nm("true_jitter_rms_m")}')


def format_summary(analysis: Analysis) -> str:
    """Return one line per controller with the medians, and the IMC's gain and price."""
    lines = []
    for controller, s in analysis.summaries().items():
        if controller == 'all' and len(analysis.by_controller()) < 2:
            continue
        lines.append(format_controller_summary(controller, s))
    comparison = analysis.comparison()
    if comparison is not None:
        lines.append(format_comparison(comparison))
    floor = format_floor(floor_data(analysis))
    if floor:
        lines.append(floor)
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


def _summary_table(summaries: Dict[str, Dict[str, float]]) -> str:
    """Return the HTML table of per-controller summaries (the medians with their counts)."""
    def med(s: Dict[str, float], key: str, scale: float, digits: int) -> str:
        return f'{_num(s["median_" + key], scale, digits)} ({s["n_" + key]:.0f})'
    rows = []
    for controller, s in summaries.items():
        rows.append([controller, int(s['steps']), int(s['aborted']), int(s['faulted']),
                     f'{s["significant"]:.0f} / {s["accurate"]:.0f} / {s["resolved"]:.0f}',
                     med(s, 't50_s', 1e3, 1), med(s, 'delay_s', 1e3, 1),
                     med(s, 'true_delay_s', 1e3, 1), med(s, 'settling_time_s', 1e3, 1),
                     int(s['unsettled']), med(s, 'true_settling_time_s', 1e3, 1),
                     int(s['true_unsettled']), med(s, 'in_position_s', 1e3, 1),
                     med(s, 'steady_state_error_rms_m', 1e9, 2),
                     med(s, 'true_jitter_rms_m', 1e9, 2)])
    return _table(['controller', 'steps', 'aborted', 'faulted',
                   'significant / accurate / resolved', 'median t50 [ms] (n)',
                   'median delta-t [ms] (n)', 'median true delta-t [ms] (n)',
                   'median settling [ms] (n)', 'unsettled', 'median true settling [ms] (n)',
                   'true unsettled', 'median in position [ms] (n)', 'median ss RMS [nm] (n)',
                   'median true jitter at rest [nm] (n)'], rows)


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
    config_line = format_configuration(data['configuration'])
    if config_line:
        parts.append(f'<p><b>{html.escape(config_line)}</b></p>')
    for text in bag['warnings'] + bag['notes']:
        parts.append(f'<p class="warn">{html.escape(text)}</p>')
    parts.append('<h2>Summary</h2>')
    parts.append(_summary_table(data['summary']))
    parts.append('<p>Medians take the complete steps (aborted and faulted ones are left out); '
                 'delta-t, t50 and overshoot only steps whose move is significant and wider '
                 'than twice its noise band; (n) is the number of steps behind each median.</p>')
    floor = format_floor(data['resolution_floor'])
    if floor:
        parts.append(f'<p>{html.escape(floor)}</p>')
    comparison = data['comparison']
    if comparison is not None:
        text = html.escape(format_comparison(comparison)).replace('\n', '<br>')
        parts.append(f'<p class="{"warn" if comparison["flags"] else ""}"><b>{text}</b></p>')
    if compare is not None:
        c = data['compare']
        both = c['comparison']
        text = html.escape(format_comparison(both)).replace('\n', '<br>') if both else \
            'no PID and PID + IMC steps to compare'
        parts.append(f'<h2>Compared with {html.escape(c["bag"]["path"])}</h2>')
        parts.append(_summary_table(c['summary']))
        parts.append(f'<p>Both bags together: {text}</p>')
        parts.append(_summary_table(c['combined_summary']))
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
        rows.append([s.plan_id, s.step_id, s.kind, s.controller, _cut(s) or '-',
                     *metric_cells(s.metrics, False),
                     '-' if s.live is None else ('same' if not s.mismatches() else
                                                 'differs: ' + ', '.join(s.mismatches()))])
    parts.append(_table(['plan', 'step', 'kind', 'controller', 'cut', *metric_heads(True),
                         'live metrics'], rows, left=5))
    parts.append(f'<p>{html.escape(LEGEND)}</p>')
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
    if last:  # reference material: folded, one node per fold
        parts.append(f'<h2>Last diagnostics of each node ({len(last)})</h2>')
        for name, status in sorted(last.items()):
            parts.append(f'<details><summary>{html.escape(name)}: '
                         f'{html.escape(status.message)}</summary>')
            parts.append(_table(['key', 'value'], sorted(status.values.items()), left=2))
            parts.append('</details>')
    parts.append('</body></html>')
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(parts), encoding='utf-8')
    return path
