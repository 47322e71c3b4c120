"""
Print ``doc/parameters.md``: every node's parameters, generated from the schema.

Usage: ``python -m friction_drive_axis.cli.parameter_tables > doc/parameters.md``; a test checks
that the shipped file is current.
"""

import sys
from typing import List, Optional

from friction_drive_axis.cli.common import closed_pipe_is_quiet
from friction_drive_axis.core.config.can import CanConfig
from friction_drive_axis.core.config.canopen import CanopenConfig
from friction_drive_axis.core.config.controller import ControllerConfig
from friction_drive_axis.core.config.design import DesignConfig
from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.realtime import ContainerConfig
from friction_drive_axis.core.config.recorder import RecorderConfig
from friction_drive_axis.core.config.schema import markdown_table
from friction_drive_axis.core.config.sequencer import SequencerConfig
from friction_drive_axis.core.config.shared import SharedConfig

SECTIONS = (
    ('Shared (`/**`: every node declares them; fixed at start-up)', SharedConfig, ()),
    ('Driver (`/**/axis_driver`; live: watchdog_timeout_s, lockstep_watchdog_timeout_s, '
     'force_limit_n, diagnostics_period_s, sim.fault)', DriverConfig, ('can.', 'canopen.')),
    ('CAN backend (`can.*` of the driver; read-only)', CanConfig, ()),
    ('CANopen backend (`canopen.*` of the driver; read-only)', CanopenConfig, ()),
    ('Controller (`/**/axis_controller`; live, applied at the next sample, but realtime.* '
     'fixed at start-up)', ControllerConfig, ()),
    ('Step sequencer (`/**/step_sequencer`; live, applied from the next job)',
     SequencerConfig, ()),
    ('MCAP recorder (`/**/mcap_recorder`)', RecorderConfig, ()),
    ('Container (`/**/axis_container`: driver, controller and sequencer in one process; '
     'fixed at start-up; its realtime.* are the ones applied there)', ContainerConfig, ()),
    ('Design report (`/**/design_report`; read by `design_report`, ignored by ROS)',
     DesignConfig, ()),
)


def render() -> str:
    """Return the whole Markdown document."""
    parts = ['# Parameters', '',
             'Generated from the schema in `friction_drive_axis/core/config/` by '
             '`python -m friction_drive_axis.cli.parameter_tables`. SI units; the unit is in '
             'every name. In a parameters file nested keys are written as YAML mappings '
             '(`imc:` / `cutoff_hz:`), on the command line with dots (`imc.cutoff_hz`).', '']
    for title, cls, skip in SECTIONS:
        prefix = {CanConfig: 'can.', CanopenConfig: 'canopen.'}.get(cls, '')
        table = markdown_table(cls, skip, prefix)
        parts += [f'## {title}', '', table, '']
    return '\n'.join(parts)


@closed_pipe_is_quiet
def main(argv: Optional[List[str]] = None) -> int:
    """Print the document; return 0."""
    sys.stdout.write(render())
    return 0


if __name__ == '__main__':
    sys.exit(main())
