"""
``design_report``: the paper's design procedure (eqs. 1-9) for the configured axis.

Usage: ``design_report [--config FILE] [--json]``.
"""

import argparse
import sys
from typing import List, Optional

from friction_drive_axis.cli.common import (closed_pipe_is_quiet, dump_json, EXIT_OK, fail,
                                            load_config)
from friction_drive_axis.core.design import design_report, report_as_dict
from friction_drive_axis.errors import ConfigurationError

PROG = 'design_report'


def format_table(rows) -> str:
    """Render the report as an aligned text table."""
    lines = [f'{"eq":>3}  {"quantity":<42} {"value":>12}  {"unit":<5} note']
    for r in rows:
        lines.append(f'{r.equation:>3}  {r.name:<42} {r.value:>12.5g}  {r.unit:<5} {r.note}')
    return '\n'.join(lines)


@closed_pipe_is_quiet
def main(argv: Optional[List[str]] = None) -> int:
    """Print the design report; return the exit code."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.strip().splitlines()[0])
    parser.add_argument('--config', help='ROS 2 parameters file (default: config/axis_sim.yaml)')
    parser.add_argument('--json', action='store_true', help='print JSON instead of a table')
    args = parser.parse_args(argv)
    try:
        rows = design_report(load_config(args.config))
    except (ConfigurationError, OSError) as err:
        return fail(PROG, str(err))
    print(dump_json(report_as_dict(rows)) if args.json else format_table(rows))
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
