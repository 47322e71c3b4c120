"""
The frequency responses and the friction identification of a bag, as data, text, CSV and figure.

:func:`frf_data` and :func:`friction_data` are the JSON documents (SI units, degrees, dB);
:func:`format_frf` and :func:`format_friction` the terminal text; :func:`write_frf_csv` one row
per line of each excitation; :func:`bode_figure` the Bode plot of the measured plant (with the
model linearised with sigma0 and the rigid one drawn over it), the loop ``L`` and the coherence;
:func:`frf_html` the report's section, which states how the response depends on the amplitude;
:func:`identification_section` both parts of a bag for the HTML report and ``metrics.json``.
"""

import base64
import csv
import html
import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, TextIO

from friction_drive_axis.analysis.frf import COHERENCE_MIN, frf_of_run, FrfResult
from friction_drive_axis.analysis.identify import friction_of_run, FrictionEstimate
from friction_drive_axis.analysis.recorded import RecordedRun
from friction_drive_axis.analysis.report import png_bytes
from friction_drive_axis.errors import BagError
from friction_drive_axis.timebase import ns_to_s
from matplotlib.figure import Figure
import numpy as np


def frf_data(results: Sequence[FrfResult]) -> List[Dict[str, Any]]:
    """Return each excitation's responses, margins and model comparison (JSON-ready)."""
    out = []
    for r in results:
        item: Dict[str, Any] = {
            'injection': r.injection, 'signal': r.signal, 'start_s': ns_to_s(r.start_ns),
            'duration_s': r.duration_s, 'amplitude': r.amplitude, 'imc_engaged': r.imc_engaged,
            'motion_rms_m': r.motion_rms_m, 'motion_peak_to_peak_m': r.motion_peak_m,
            'freqs_hz': r.freqs_hz.tolist(), 'margins': r.margins.as_dict(),
            'model_margins': {k: m.as_dict() for k, m in r.model_margins.items()},
            'coherent_fraction': r.coherent_fraction()}
        for name, resp in r.responses.items():
            item[name] = {'magnitude_db': resp.magnitude_db.tolist(),
                          'phase_deg': resp.phase_deg.tolist(),
                          'coherence': resp.coherence.tolist()}
        for label in ('sigma0', 'rigid'):
            db, deg = r.model_error(f'plant_{label}')
            item[f'plant_vs_{label}'] = {'magnitude_db': db.tolist(), 'phase_deg': deg.tolist(),
                                         'median_abs_db': float(np.median(np.abs(db)))}
        out.append(item)
    return out


def _fmt(m: Dict[str, float]) -> str:
    def num(v: float, digits: int = 1) -> str:
        return f'{v:.{digits}f}' if isinstance(v, float) and math.isfinite(v) else '-'
    return (f'crossover {num(m["crossover_hz"])} Hz, phase margin {num(m["phase_margin_deg"])} '
            f'deg, gain margin {num(m["gain_margin_db"])} dB')


def format_frf(results: Sequence[FrfResult]) -> str:
    """Return one paragraph per excitation for the terminal."""
    lines = []
    for item, r in zip(frf_data(results), results):
        amp = (f'{r.amplitude:.3g} N' if r.injection == 'force' else f'{r.amplitude * 1e9:.3g} nm')
        lines.append(f'excitation at {item["start_s"]:.3f} s: {r.signal} on the {r.injection} '
                     f'({amp} peak, {r.freqs_hz[0]:g}-{r.freqs_hz[-1]:g} Hz, {len(r.freqs_hz)} '
                     f'lines, {r.duration_s:.2f} s analysed, IMC '
                     f'{"engaged" if r.imc_engaged else "off"}); motion '
                     f'{r.motion_rms_m * 1e9:.1f} nm RMS')
        lines.append(f'  coherence >= {COHERENCE_MIN:g} on {item["coherent_fraction"] * 100:.0f} '
                     '% of the lines')
        lines.append(f'  plant against the model: median |error| '
                     f'{item["plant_vs_sigma0"]["median_abs_db"]:.2f} dB linearised with sigma0, '
                     f'{item["plant_vs_rigid"]["median_abs_db"]:.2f} dB rigid')
        lines.append(f'  L measured: {_fmt(item["margins"])}')
        lines.append(f'  L model (sigma0): {_fmt(item["model_margins"]["sigma0"])}')
        lines.append(f'  L model (rigid):  {_fmt(item["model_margins"]["rigid"])}')
    return '\n'.join(lines)


def write_frf_csv(results: Sequence[FrfResult], path: Path) -> Path:
    """Write one row per line: excitation, frequency, each response (dB, deg, coherence)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        head = ['excitation', 'injection', 'freq_hz']
        for name in ('plant', 'S', 'T', 'L'):
            head += [f'{name}_db', f'{name}_deg', f'{name}_coherence']
        head += ['model_plant_sigma0_db', 'model_plant_sigma0_deg', 'model_plant_rigid_db',
                 'model_plant_rigid_deg']
        writer.writerow(head)
        for k, r in enumerate(results):
            ms = r.model['plant_sigma0']
            mr = r.model['plant_rigid']
            for i, f in enumerate(r.freqs_hz):
                row: List[Any] = [k, r.injection, repr(float(f))]
                for name in ('plant', 'S', 'T', 'L'):
                    resp = r.responses[name]
                    row += [repr(float(resp.magnitude_db[i])), repr(float(resp.phase_deg[i])),
                            repr(float(resp.coherence[i]))]
                row += [repr(float(20 * np.log10(abs(ms[i])))),
                        repr(float(np.degrees(np.angle(ms[i])))),
                        repr(float(20 * np.log10(abs(mr[i])))),
                        repr(float(np.degrees(np.angle(mr[i]))))]
                writer.writerow(row)
    return path


def bode_figure(results: Sequence[FrfResult], title: str = '') -> Figure:
    """Bode plot: measured plant against the models, the loop L, and the coherence."""
    fig = Figure(figsize=(11, 8.5), layout='constrained')
    grid = fig.add_gridspec(3, 2, height_ratios=(2.2, 1.6, 1.0))
    pm, pp, pc = (fig.add_subplot(grid[i, 0]) for i in range(3))
    lm, lp, lc = (fig.add_subplot(grid[i, 1]) for i in range(3))
    for r in results:
        label = (f'{r.injection} {r.signal} {r.motion_rms_m * 1e9:.0f} nm RMS '
                 f'({"IMC" if r.imc_engaged else "PID"})')
        f = r.freqs_hz
        for (mag_ax, ph_ax, co_ax), name in (((pm, pp, pc), 'plant'), ((lm, lp, lc), 'L')):
            resp = r.responses[name]
            mag_ax.semilogx(f, resp.magnitude_db, '.', ms=5, label=f'measured: {label}')
            ph_ax.semilogx(f, np.degrees(np.angle(resp.values)), '.', ms=5)
            co_ax.semilogx(f, resp.coherence, '.-', ms=3, lw=0.6)
    # the model at every measured line (the same configuration for all excitations of a run)
    same = [r for r in results if r.imc_engaged == results[0].imc_engaged
            and r.injection == results[0].injection]
    f = np.concatenate([r.freqs_hz for r in same])
    order = np.argsort(f)
    for key, style, text in (('sigma0', '-', 'model, linearised with sigma0'),
                             ('rigid', '--', 'model, rigid mass')):
        p = np.concatenate([r.model[f'plant_{key}'] for r in same])[order]
        lmod = np.concatenate([r.model[f'L_{key}'] for r in same])[order]
        pm.semilogx(f[order], 20 * np.log10(np.abs(p)), style, color='k', lw=1, label=text)
        pp.semilogx(f[order], np.degrees(np.angle(p)), style, color='k', lw=1)
        lm.semilogx(f[order], 20 * np.log10(np.abs(lmod)), style, color='k', lw=1, label=text)
        lp.semilogx(f[order], np.degrees(np.angle(lmod)), style, color='k', lw=1)
    pm.set_ylabel('|P| [dB re 1 m/N]')
    pm.set_title('plant P = position / force')
    lm.set_title('open loop L (broken where the excitation enters)')
    lm.set_ylabel('|L| [dB]')
    lm.axhline(0.0, color='0.6', lw=0.8)
    lp.axhline(-180.0, color='0.6', lw=0.8)
    for ax in (pp, lp):
        ax.set_ylabel('phase [deg]')
        ax.set_ylim(-200, 200)
    for ax in (pc, lc):
        ax.set_ylabel('coherence')
        ax.set_ylim(0, 1.05)
        ax.axhline(COHERENCE_MIN, color='0.6', lw=0.8)
        ax.set_xlabel('frequency [Hz]')
    for ax in (pm, pp, pc, lm, lp, lc):
        ax.grid(True, which='both', alpha=0.3)
    pm.legend(fontsize=7)
    lm.legend(fontsize=7)
    fig.suptitle(title or 'frequency responses')
    return fig


def frf_html(results: Sequence[FrfResult], image: Optional[bytes]) -> str:
    """Return the report's section: table per excitation, Bode plot, and the amplitude note."""
    parts = ['<h2>Frequency response</h2>']
    rows = []
    for item, r in zip(frf_data(results), results):
        rows.append([f'{item["start_s"]:.2f}', f'{r.injection} {r.signal}',
                     f'{r.motion_rms_m * 1e9:.1f}', f'{item["coherent_fraction"] * 100:.0f} %',
                     f'{item["plant_vs_sigma0"]["median_abs_db"]:.2f}',
                     f'{item["plant_vs_rigid"]["median_abs_db"]:.2f}',
                     _fmt(item['margins']), _fmt(item['model_margins']['sigma0'])])
    head = ['start [s]', 'excitation', 'motion RMS [nm]', 'coherent lines',
            'P vs sigma0 model [dB]', 'P vs rigid model [dB]', 'L measured', 'L model (sigma0)']
    parts.append('<table><tr>' + ''.join(f'<th>{html.escape(h)}</th>' for h in head) + '</tr>'
                 + ''.join('<tr>' + ''.join(f'<td>{html.escape(str(c))}</td>' for c in row)
                           + '</tr>' for row in rows) + '</table>')
    if len(results) > 1:
        small = min(results, key=lambda r: r.motion_rms_m)
        large = max(results, key=lambda r: r.motion_rms_m)
        s_err = float(np.median(np.abs(small.model_error('plant_rigid')[0])))
        l_err = float(np.median(np.abs(large.model_error('plant_rigid')[0])))
        parts.append(
            f'<p>How the response depends on the amplitude: at {small.motion_rms_m * 1e9:.1f} nm '
            f'RMS the plant follows the model linearised with the pre-rolling stiffness sigma0 '
            f'(the contact does not roll: a spring, with its resonance near '
            f'sqrt(sigma0 / M) / 2 pi), {s_err:.1f} dB from the rigid mass; at '
            f'{large.motion_rms_m * 1e9:.0f} nm RMS the contact rolls through much of each '
            f'cycle and the response approaches the rigid mass ({l_err:.1f} dB from it, median '
            'over the lines), the friction acting as a lossy, amplitude-dependent load.</p>')
    if image is not None:
        data64 = base64.b64encode(image).decode('ascii')
        parts.append(f'<img alt="frf" src="data:image/png;base64,{data64}">')
    return '\n'.join(parts)


def friction_data(est: FrictionEstimate) -> Dict[str, Any]:
    """Return the identification as a JSON-ready mapping."""
    return est.as_dict()


def format_friction(est: FrictionEstimate) -> str:
    """Return the identification table: identified, uncertainty, configured."""
    lines = [f'friction from {len(est.fits)} reverse step(s) '
             f'(median travel {np.median([f.travel_m for f in est.fits]) * 1e9:.0f} nm):',
             f'{"":>24} {"identified":>12} {"+-":>10} {"configured":>12}',
             f'{"sigma0 [N/um]":>24} {est.sigma0_n_per_m / 1e6:12.4f} '
             f'{est.sigma0_std_n_per_m / 1e6:10.4f} {est.configured_sigma0_n_per_m / 1e6:12.4f}',
             f'{"F_r [N]":>24} {est.rolling_resistance_n:12.4f} '
             f'{est.rolling_resistance_std_n:10.4f} {est.configured_rolling_resistance_n:12.4f}']
    if not est.rolling_resistance_identified:
        lines.append('note: the steps are too short to determine F_r (they see the initial '
                     'slope sigma0 only); use micrometre reverse steps')
    return '\n'.join(lines)


def identification_section(run: RecordedRun, image_dir: Optional[Path],
                           out: Optional[TextIO]) -> Dict[str, object]:
    """
    Return the report's FRF and friction parts (``html``, ``frf``, ``friction``) of a bag.

    Empty parts when the bag holds no excitation or no reverse steps.

    :param image_dir: where ``frf.png`` goes (None: embedded only).
    :param out: where the FRF and friction text goes (None: nowhere).
    """
    parts: Dict[str, object] = {}
    html = ''
    try:
        results = frf_of_run(run)
    except BagError:
        results = []
    if results:
        image = png_bytes(bode_figure(results, Path(run.path).name))
        if image_dir is not None:
            image_dir.mkdir(parents=True, exist_ok=True)
            (image_dir / 'frf.png').write_bytes(image)
        html += frf_html(results, image)
        parts['frf'] = frf_data(results)
        if out is not None:
            out.write(format_frf(results) + '\n')
    try:
        est = friction_of_run(run)
    except BagError:
        est = None
    if est is not None:
        text = format_friction(est)
        html += '<h2>Friction identification</h2><pre>' + text + '</pre>'
        parts['friction'] = friction_data(est)
        if out is not None:
            out.write(text + '\n')
    parts['html'] = html
    return parts
