"""
``analyze_bag``: the step report of a recorded run, from the bag alone (no ROS needed).

Usage::

    analyze_bag BAG [--json] [--csv DIR] [--plots DIR] [--html FILE] [--compare OTHER]
                [--ignore-events] [--namespace NS] [--no-nominal] [--frf] [--identify]

BAG is a ``.mcap`` file or a rosbag2 bag folder (``metadata.yaml`` + ``.mcap`` files). The steps
come from ``step_events`` (or, with ``--ignore-events`` or without events, from the set-point
changes); their metrics are recomputed from the recorded ``joint_states`` with the core's
``analyze_steps`` (the function ``simulate`` and the sequencer use) and the configuration stored
in the bag; Delta-t against a frictionless re-simulation of each plan. Prints a table in nm and
ms (or JSON with ``--json``). A truncated bag (killed recorder) is read up to its last complete
chunk with a warning. ``--frf``: the frequency responses of every excitation the controller
recorded (``~/excite``): plant, S, T, L with coherence, margins, the model over them (a Bode
figure with ``--plots``/``--html``, ``frf.csv`` with ``--csv``). ``--identify``: the Dahl sigma0
and F_r from the reverse steps, with their uncertainty, next to the configured values. Exit
codes: 0 done, 2 unusable input (one sentence on stderr).
"""

import argparse
from pathlib import Path
import sys
import time
from typing import List, Optional
import warnings

from friction_drive_axis.analysis.recorded import load_run
from friction_drive_axis.analysis.report import (combined, format_configuration, format_summary,
                                                 format_table, png_bytes, report_data,
                                                 run_configuration, write_csv, write_html)
from friction_drive_axis.analysis.steps import Analysis, analyze_run
from friction_drive_axis.analysis.timing import loop_timing
from friction_drive_axis.bag.reader import BagWarning
from friction_drive_axis.cli.common import closed_pipe_is_quiet, dump_json, EXIT_OK, fail
from friction_drive_axis.core.steps.summary import format_comparison
from friction_drive_axis.errors import AxisError

PROG = 'analyze_bag'
#: bags larger than this show reading progress on stderr [bytes]
PROGRESS_MIN_BYTES = 8_000_000


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.strip().splitlines()[0])
    p.add_argument('bag', help='a .mcap file or a rosbag2 bag folder')
    p.add_argument('--json', action='store_true', help='print the report as JSON (SI units)')
    p.add_argument('--csv', metavar='DIR', help='write steps.csv and summary.csv into DIR')
    p.add_argument('--plots', metavar='DIR', help='write the PNG figures into DIR')
    p.add_argument('--html', metavar='FILE', help='write one self-contained HTML report')
    p.add_argument('--compare', metavar='OTHER', help='a second bag (e.g. PID against PID+IMC)')
    p.add_argument('--ignore-events', action='store_true',
                   help='find the steps from the set-points even when step_events exist')
    p.add_argument('--namespace', help='axis namespace when the bag holds several axes')
    p.add_argument('--no-nominal', action='store_true',
                   help='skip the frictionless re-simulation (no delta-t)')
    p.add_argument('--frf', action='store_true',
                   help='frequency responses of the recorded excitations (~/excite)')
    p.add_argument('--identify', action='store_true',
                   help='identify the Dahl friction (sigma0, F_r) from the reverse steps')
    return p


class _Progress:
    """Prints reading progress on stderr at most twice a second."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.last = 0.0
        self.shown = False
        self.tty = sys.stderr.isatty()

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if now - self.last < 0.5 and done < total:
            return
        self.last = now
        self.shown = True
        text = (f'{PROG}: reading {self.label}: {100.0 * done / max(total, 1):5.1f} % '
                f'({done / 1e6:.0f} / {total / 1e6:.0f} MB)')
        print('\r' + text if self.tty else text, end='' if self.tty else '\n',
              file=sys.stderr, flush=True)

    def end(self) -> None:
        if self.shown and self.tty:
            print(file=sys.stderr)


def _analyze(path: str, args: argparse.Namespace) -> Analysis:
    bag = Path(path)
    size = sum(p.stat().st_size for p in bag.glob('*.mcap')) if bag.is_dir() else (
        bag.stat().st_size if bag.exists() else 0)
    progress = _Progress(bag.name) if size >= PROGRESS_MIN_BYTES else None
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', BagWarning)  # reported below, once, as text
        run = load_run(bag, args.namespace, progress)
    if progress is not None:
        progress.end()
    for text in run.warnings:
        print(f'{PROG}: warning: {text}', file=sys.stderr)
    return analyze_run(run, args.ignore_events, not args.no_nominal)


@closed_pipe_is_quiet
def main(argv: Optional[List[str]] = None) -> int:
    """Analyze a bag; return the exit code."""
    args = build_parser().parse_args(argv)
    if args.frf or args.identify:
        return _frf_identify(args)
    try:
        analysis = _analyze(args.bag, args)
        compare = _analyze(args.compare, args) if args.compare else None
        timing = loop_timing(analysis.run)
        images = {}
        if args.plots or args.html:
            from friction_drive_axis.analysis.figures import figures
            groups = None
            if compare is not None:
                groups = [(f'{Path(a.run.path).name}: {c}', a, s)
                          for a in (analysis, compare)
                          for c, s in sorted(a.by_controller().items())]
            images = {stem: png_bytes(fig) for stem, fig in
                      figures(analysis, timing, Path(args.bag).name, groups).items()}
            if args.plots:
                out = Path(args.plots)
                out.mkdir(parents=True, exist_ok=True)
                for stem, data in images.items():
                    (out / f'{stem}.png').write_bytes(data)
        if args.html:  # with the FRF and friction sections when the bag holds them
            from friction_drive_axis.analysis.frf_report import identification_section
            extra = identification_section(analysis.run, Path(args.plots) if args.plots
                                           else None, None)
            write_html(Path(args.html), analysis, timing, images, compare, str(extra['html']))
        if args.csv:
            write_csv(analysis, Path(args.csv))
    except (AxisError, OSError) as err:
        return fail(PROG, str(err).rstrip('.') + '.')
    if args.json:
        print(dump_json(report_data(analysis, timing, compare)))
        return EXIT_OK
    config_line = format_configuration(run_configuration(analysis.run.config))
    if config_line:
        print(config_line)
    print(format_table(analysis.steps))
    summary = format_summary(analysis)
    if summary:
        print(summary)
    if compare is not None:
        print(f'--- {args.compare}')
        print(format_table(compare.steps))
        other = format_summary(compare)
        if other:
            print(other)
        both = combined(analysis, compare).comparison()
        if both is not None:
            print('both bags: ' + format_comparison(both))
    for note in analysis.notes:
        print(f'note: {note}')
    return EXIT_OK


def _frf_identify(args: argparse.Namespace) -> int:
    """``--frf`` and/or ``--identify``: responses and friction from the bag alone."""
    from friction_drive_axis.analysis import frf_report
    from friction_drive_axis.analysis.frf import frf_of_run
    from friction_drive_axis.analysis.identify import friction_of_run
    data = {}
    text = []
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', BagWarning)
            run = load_run(Path(args.bag), args.namespace)
        for note in run.warnings:
            print(f'{PROG}: warning: {note}', file=sys.stderr)
        if args.frf:
            results = frf_of_run(run)
            data['frf'] = frf_report.frf_data(results)
            text.append(frf_report.format_frf(results))
            image = None
            if args.plots or args.html:
                image = png_bytes(frf_report.bode_figure(results, Path(args.bag).name))
                if args.plots:
                    Path(args.plots).mkdir(parents=True, exist_ok=True)
                    (Path(args.plots) / 'frf.png').write_bytes(image)
            if args.csv:
                frf_report.write_frf_csv(results, Path(args.csv) / 'frf.csv')
            if args.html:
                Path(args.html).write_text(
                    '<!DOCTYPE html><html><head><meta charset="utf-8"><title>Frequency '
                    'response</title></head><body>' + frf_report.frf_html(results, image)
                    + '</body></html>', encoding='utf-8')
        if args.identify:
            est = friction_of_run(run)
            data['friction'] = frf_report.friction_data(est)
            text.append(frf_report.format_friction(est))
    except (AxisError, OSError) as err:
        return fail(PROG, str(err).rstrip('.') + '.')
    print(dump_json(data) if args.json else '\n'.join(text))
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
