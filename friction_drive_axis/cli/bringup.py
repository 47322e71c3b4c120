"""
``bringup``: start the axis nodes as separate processes from one parameters file; stop together.

Usage::

    bringup [--params FILE [--params OVERLAY ...]] [--namespace /axis] [--localhost]
            [--domain-id N] [--no-record] [--no-sequencer] [--compose] [--log-dir DIR]
            [--grace S]
            [--campaign [--out runs] [--sizes 25e-9,50e-9] [--patterns updown,reverse]
                        [--steps 4] [--dwell 1.0] [--controllers pid,pid+imc,pid+friction]
                        [--encoder 16nm|1nm] [--no-identify]]

Starts ``driver``, ``controller``, ``step_sequencer`` and ``recorder`` (not with ``--no-record``;
it records to the file's ``recorder.output_dir``, ``runs`` by default)
with ``--ros-args --params-file FILE -r __ns:=NAMESPACE`` (several ``--params``: every node
gets every file, in order, later files win, e.g. the shipped file then a ``tune`` overlay),
prints each process's output lines
prefixed with its name, and stops all of them (SIGINT, then SIGKILL after ``--grace`` seconds,
by PID) on Ctrl-C / SIGTERM (exit code 0) or as soon as one of them exits (exit code 1).
``--compose`` runs driver, controller and sequencer as the same nodes in one process instead
(``axis_container``: one servo thread for driver and controller in realtime; the recorder stays
a process of its own).
``--localhost`` applies the shipped loopback-only Fast DDS profile. It stands in for a launch
file (there is no launch wheel here).

Each process's output also goes to ``DIR/<name>.log`` (``ROS_LOG_DIR`` is ``DIR`` too); without
``--log-dir`` a temporary directory is used and removed after a clean stop.

``--campaign`` runs the paper's step campaign through the nodes' services and reports it (see
:mod:`friction_drive_axis.cli.campaign`). The processes are started and stopped by
:mod:`friction_drive_axis.cli.launcher`.
"""

import argparse
import sys
from typing import List, Optional

from friction_drive_axis.cli.campaign import run_campaign
from friction_drive_axis.cli.launcher import bring_up, PROG
from friction_drive_axis.interface import DEFAULT_NAMESPACE


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.strip().splitlines()[0])
    p.add_argument('--params', action='append',
                   help='ROS 2 parameters file (default: config/axis_sim.yaml); repeat for '
                   'overlays: later files win')
    p.add_argument('--namespace', default=DEFAULT_NAMESPACE,
                   help=f'namespace of the nodes (default: {DEFAULT_NAMESPACE})')
    p.add_argument('--localhost', action='store_true',
                   help='keep DDS on 127.0.0.1 (the shipped loopback Fast DDS profile)')
    p.add_argument('--domain-id', type=int,
                   help="ROS_DOMAIN_ID (default: the environment's, else 0)")
    p.add_argument('--record', action=argparse.BooleanOptionalAction, default=True,
                   help='start the MCAP recorder (default; --no-record: do not)')
    p.add_argument('--no-sequencer', action='store_true', help='do not start step_sequencer')
    p.add_argument('--compose', action='store_true',
                   help='driver, controller and sequencer in one process (axis_container)')
    p.add_argument('--log-dir', help="directory for ROS_LOG_DIR and each process's output "
                   '(default: a temporary directory, removed after a clean stop)')
    p.add_argument('--grace', type=float, default=5.0,
                   help='seconds between SIGINT and SIGKILL when stopping (default: 5)')
    c = p.add_argument_group('campaign', 'run the step campaign, record and report it')
    c.add_argument('--campaign', action='store_true',
                   help='each controller mode over every size and pattern, recorded to '
                   'OUT/<timestamp>/campaign.mcap and analyzed into report.html')
    c.add_argument('--out', default='runs', help='folder of the campaign runs (default: runs)')
    c.add_argument('--sizes', default='25e-9,50e-9', help='step sizes [m] (default: 25e-9,50e-9)')
    c.add_argument('--patterns', default='updown,reverse',
                   help='step patterns (default: updown,reverse)')
    c.add_argument('--steps', type=int, default=4,
                   help='steps per plan; updown: up, then as many down (default: 4)')
    c.add_argument('--dwell', type=float, default=1.0, help='dwell per step [s] (default: 1.0)')
    c.add_argument('--controllers', default='pid,pid+imc,pid+friction',
                   help='controller modes, in order (default: pid,pid+imc,pid+friction; any of '
                   'CONTROLLER_MODES: pid, pid+imc, pid+sched, ff+dob, ff+ki, pid+friction)')
    c.add_argument('--encoder', choices=('16nm', '1nm'), default=None,
                   help="encoder preset of the run (default: the parameters file's)")
    c.add_argument('--no-identify', action='store_true',
                   help='skip the identification phase (frequency response and friction)')
    return p


def main(argv: Optional[List[str]] = None) -> int:
    """Run ``bringup``; see the module docstring."""
    args = build_parser().parse_args(argv)
    if args.campaign:
        return run_campaign(args)
    return bring_up(args)


if __name__ == '__main__':
    sys.exit(main())
