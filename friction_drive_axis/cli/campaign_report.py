"""
The campaign's report: what each plan of it was, and the analysis of its bag.

:class:`CampaignRun` names one plan (mode, pattern, size); :func:`write_report` analyzes the
campaign's bag (``analyze_bag``'s code: figures, HTML, metrics.json) and adds the per-case table
of :func:`case_table` — each mode's Delta-t next to its true jitter at rest, against PID in the
same case — for the terminal (:func:`format_cases`) and the report (:func:`cases_html`).
"""

from dataclasses import dataclass
import html
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence, TextIO, Tuple

from friction_drive_axis.analysis.figures import figures
from friction_drive_axis.analysis.frf_report import identification_section
from friction_drive_axis.analysis.recorded import load_run
from friction_drive_axis.analysis.report import png_bytes, report_data, write_html
from friction_drive_axis.analysis.step_table import fixed
from friction_drive_axis.analysis.steps import Analysis, analyze_run
from friction_drive_axis.analysis.timing import loop_timing
from friction_drive_axis.cli.common import dump_json
from friction_drive_axis.core.config.controller import CONTROLLER_MODES
from friction_drive_axis.core.steps.summary import (compare_controllers, format_comparison,
                                                    summarize)


@dataclass(frozen=True)
class CampaignRun:
    """One plan of the campaign."""

    controller: str
    pattern: str
    size_m: float
    steps: int
    dwell_s: float

    @property
    def step_count(self) -> int:
        """Return the number of steps the sequencer runs (updown: up, then as many down)."""
        return 2 * self.steps if self.pattern == 'updown' else self.steps

    @property
    def label(self) -> str:
        """Return a short name, e.g. ``pid 25 nm updown``."""
        return f'{self.controller} {self.size_m * 1e9:g} nm {self.pattern}'


def case_table(analysis: Analysis, plan_runs: Dict[int, CampaignRun]) -> List[Dict[str, object]]:
    """
    Return per case (size, pattern) each mode's gain and price: Delta-t and true jitter.

    :param analysis: the analyzed campaign bag.
    :param plan_runs: plan id -> the campaign run it was.
    :returns: per case ``compare_controllers`` of the PID and PID + IMC steps (flagged when
        fewer than three timed steps per controller are behind it), with ``size_m``,
        ``pattern`` and the PID + IMC resolved fraction; under ``modes``, per mode besides PID,
        its median Delta-t, the fraction of PID's it removed, its median true jitter at rest,
        that over PID's, its resolved fraction and flags.
    """
    by_case: Dict[Tuple[float, str], Dict[str, List]] = {}
    for step in analysis.steps:
        run = plan_runs.get(step.plan_id)
        if run is None:
            continue
        by_case.setdefault((run.size_m, run.pattern), {}).setdefault(
            run.controller, []).append(step)
    rows = []
    for (size, pattern), per in sorted(by_case.items()):
        summaries = {c: summarize([s.metrics for s in steps], [s.aborted for s in steps],
                                  [s.faulted for s in steps]) for c, steps in per.items()}
        empty = summarize([])
        pid, imc = summaries.get('pid', empty), summaries.get('pid+imc', empty)
        row: Dict[str, object] = {'size_m': size, 'pattern': pattern}
        row.update(compare_controllers(pid, imc))
        row['imc_resolved_fraction'] = imc['resolved_fraction']
        row['imc_steps_total'] = int(imc['steps'])
        modes = {}
        for c in CONTROLLER_MODES:
            if c == 'pid' or c not in summaries:
                continue
            cmp = compare_controllers(pid, summaries[c])
            jit = cmp['imc_true_jitter_rms_m']
            ref = cmp['pid_true_jitter_rms_m']
            modes[c] = {'median_delay_s': cmp['imc_median_delay_s'],
                        'delay_removed_fraction': cmp['delay_removed_fraction'],
                        'true_jitter_rms_m': jit,
                        'jitter_over_pid': jit / ref if isinstance(jit, float) and isinstance(
                            ref, float) and ref > 0.0 else math.nan,
                        'resolved_fraction': summaries[c]['resolved_fraction'],
                        'flags': cmp['flags']}
        row['modes'] = modes
        rows.append(row)
    return rows


def format_cases(rows: Sequence[Dict[str, object]], comparison: Optional[Dict[str, object]]
                 ) -> str:
    """Render the per-case table in nm and ms: each mode's gain next to its price."""
    lines = [f'{"case":>16} | {"PID dt ms":>9} | {"PID+IMC dt ms":>13} | {"removed":>7} | '
             f'{"PID jit nm":>10} | {"IMC jit nm":>10} | IMC resolved']

    def num(x: object, scale: float, width: int, digits: int) -> str:
        return fixed(x, scale, width, digits) if isinstance(x, float) else f'{"-":>{width}}'
    for r in rows:
        flag = ' FLAGGED' if r['flags'] else ''
        lines.append(f'{r["size_m"] * 1e9:>5.0f} nm {r["pattern"]:>7} | '
                     f'{num(r["pid_median_delay_s"], 1e3, 9, 1)} | '
                     f'{num(r["imc_median_delay_s"], 1e3, 13, 1)} | '
                     f'{num(r["delay_removed_fraction"], 100.0, 6, 1)}% | '
                     f'{num(r["pid_true_jitter_rms_m"], 1e9, 10, 2)} | '
                     f'{num(r["imc_true_jitter_rms_m"], 1e9, 10, 2)} | '
                     f'{r["imc_resolved_fraction"] * 100:>5.0f} %{flag}')
    lines.append('(dt: median delta-t of the timed steps; jit: median true jitter at rest of '
                 'the carriage; FLAGGED: fewer than 3 timed steps per controller)')
    if any(r.get('modes') for r in rows):
        lines.append('')
        lines.append(f'{"case":>16} | {"mode":>12} | {"dt ms":>7} | {"removed":>7} | '
                     f'{"jit nm":>6} | {"x PID":>5} | resolved')
        for r in rows:
            for mode, m in r.get('modes', {}).items():
                flag = ' FLAGGED' if m['flags'] else ''
                lines.append(f'{r["size_m"] * 1e9:>5.0f} nm {r["pattern"]:>7} | {mode:>12} | '
                             f'{num(m["median_delay_s"], 1e3, 7, 1)} | '
                             f'{num(m["delay_removed_fraction"], 100.0, 6, 1)}% | '
                             f'{num(m["true_jitter_rms_m"], 1e9, 6, 2)} | '
                             f'{num(m["jitter_over_pid"], 1.0, 5, 2)} | '
                             f'{m["resolved_fraction"] * 100:>5.0f} %{flag}')
        lines.append("(removed: of PID's median delta-t in the same case; x PID: the true "
                     "jitter at rest over PID's)")
    if comparison is not None:
        lines.append('all steps: ' + format_comparison(comparison))
    return '\n'.join(lines)


def cases_html(rows: Sequence[Dict[str, object]]) -> str:
    """Return the per-case table of every mode (delta-t next to the jitter) as HTML."""
    def num(x: object, scale: float, digits: int) -> str:
        return f'{x * scale:.{digits}f}' if isinstance(x, float) and math.isfinite(x) else '-'
    cells = []
    for r in rows:
        pid = (f'<tr><td>{r["size_m"] * 1e9:.0f} nm {html.escape(str(r["pattern"]))}</td>'
               f'<td>pid</td><td>{num(r["pid_median_delay_s"], 1e3, 1)}</td><td>0</td>'
               f'<td>{num(r["pid_true_jitter_rms_m"], 1e9, 2)}</td><td>1.00</td></tr>')
        cells.append(pid)
        for mode, m in r.get('modes', {}).items():
            cells.append(f'<tr><td></td><td>{html.escape(mode)}</td>'
                         f'<td>{num(m["median_delay_s"], 1e3, 1)}</td>'
                         f'<td>{num(m["delay_removed_fraction"], 100.0, 1)} %</td>'
                         f'<td>{num(m["true_jitter_rms_m"], 1e9, 2)}</td>'
                         f'<td>{num(m["jitter_over_pid"], 1.0, 2)}</td></tr>')
    return ('<h2>Campaign: delta-t and jitter at rest per mode</h2><table><tr><th>case</th>'
            '<th>controller</th><th>median delta-t [ms]</th><th>removed (of PID)</th>'
            '<th>median true jitter at rest [nm]</th><th>jitter / PID</th></tr>'
            + ''.join(cells) + '</table>')


def write_report(run_dir: Path, plan_runs: Dict[int, CampaignRun],
                 out: Optional[TextIO] = None, identification: Sequence[int] = ()
                 ) -> Dict[str, object]:
    """
    Analyze ``run_dir``'s bag; write report.html, the figures and metrics.json into it.

    :param identification: plan ids of the identification phase: left out of the step
        summaries; with them (or an excitation in the bag) the report gains its
        frequency-response section and identification table.
    :returns: the metrics written to metrics.json.
    """
    run = load_run(run_dir)
    full = analyze_run(run)
    analysis = Analysis(full.run, full.source,
                        [s for s in full.steps if s.plan_id not in identification],
                        full.segments, full.notes)
    timing = loop_timing(analysis.run)
    images = {stem: png_bytes(fig)
              for stem, fig in figures(analysis, timing, run_dir.name, None).items()}
    for stem, data in images.items():
        (run_dir / f'{stem}.png').write_bytes(data)
    extra = identification_section(run, run_dir, out)
    rows = case_table(analysis, plan_runs)
    write_html(run_dir / 'report.html', analysis, timing, images,
               extra=cases_html(rows) + extra.get('html', ''))
    data = report_data(analysis, timing)
    data.update({k: v for k, v in extra.items() if k != 'html'})
    plans = {str(k): v.label for k, v in plan_runs.items()}
    data['campaign'] = {'cases': rows, 'plans': plans}
    (run_dir / 'metrics.json').write_text(dump_json(data) + '\n', encoding='utf-8')
    if out is not None:
        out.write(format_cases(rows, analysis.comparison()) + '\n')
    return data
