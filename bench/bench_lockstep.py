"""
Lockstep speed: ticks/s of driver + controller (+ the step sequencer, when installed).

Usage: ``python bench/bench_lockstep.py [--windows 5] [--no-sequencer] [--no-true-state]
[--no-compose]``. Goal: >= 3.5 k ticks/s with driver + controller + sequencer. Each case runs as
separate processes and then composed (the same nodes in one ``axis_container``, driver and
controller on one executor thread), back to back in the same invocation. ``--no-true-state``
switches the sim driver's ``~/sim/true_state`` off (``publish_true_state``, on by default) to
show its cost.

The rate is the driver's ``loop_rate_hz`` diagnostics (ticks per 1 s window; median over
``--windows`` windows after one warm-up window), so nothing is added to the per-tick path. Also
printed: the tick round trip (state published -> its command applied: the driver's command
latency p50/p99) and each process's CPU per tick (``/proc/PID/stat``). Runs on a leased ROS
domain with the loopback profile like the tests; needs ``make venv``.
"""

import argparse
from pathlib import Path
import shutil
import statistics
import sys
import tempfile
import time
from typing import Dict, List

from friction_drive_axis.cli.processes import find_executable
from friction_drive_axis.core.config.params_file import (dump_params_file, load_params_file,
                                                         with_overrides)
from friction_drive_axis.share import config_path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))
import node_helpers as nh  # noqa: E402, I100
from ros_harness import RosGraph  # noqa: E402

NS = nh.NS


def measure(graph: RosGraph, diagnostics: nh.Diagnostics, procs: Dict[str, object],
            windows: int) -> Dict[str, float]:
    """Return the median tick rate, latency and CPU per tick over ``windows`` windows."""
    name = f'{NS}/axis_driver'
    diagnostics.wait(name, lambda v: v['started'] == 'True' and int(v['ticks']) > 1000, 60.0)
    start = diagnostics.wait(name, lambda v: True, 5.0, since=time.monotonic())
    cpu0 = {k: nh.cpu_s(p.pid) for k, p in procs.items()}
    rates: List[float] = []
    p50: List[float] = []
    p99: List[float] = []
    for _ in range(windows):
        values = diagnostics.wait(name, lambda v: True, 5.0, since=time.monotonic())
        rates.append(float(values['loop_rate_hz']))
        p50.append(float(values['latency_p50_s']))
        p99.append(float(values['latency_p99_s']))
    ticks = int(values['ticks']) - int(start['ticks'])
    out = {'ticks_per_s': statistics.median(rates), 'rtt_p50_s': statistics.median(p50),
           'rtt_p99_s': statistics.median(p99)}
    for key, proc in procs.items():
        out[f'cpu_us_per_tick.{key}'] = (nh.cpu_s(proc.pid) - cpu0[key]) / max(ticks, 1) * 1e6
    return out


def run(with_sequencer: bool, windows: int, true_state: bool = True,
        composed: bool = False) -> Dict[str, float]:
    """Start the graph (separate processes, or one ``axis_container``), measure, stop it."""
    work = Path(tempfile.mkdtemp(prefix='bench_lockstep_'))
    try:
        config = with_overrides(load_params_file(config_path('axis_sim.yaml')), {
            'shared.clock_mode': 'lockstep', 'driver.start_enabled': True,
            'driver.publish_true_state': true_state, 'container.sequencer': with_sequencer,
            # a wall-time stall of a shared machine must not fault the loop while measuring
            'driver.watchdog_timeout_s': 5.0})
        params = work / 'axis.yaml'
        dump_params_file(config, params)
        with RosGraph(work) as graph:
            client = graph.client()
            diagnostics = nh.Diagnostics(client)
            if composed:
                procs = {'container': graph.spawn('axis_container', params, namespace=NS)}
                return measure(graph, diagnostics, procs, windows)
            procs = {'controller': graph.spawn('controller', params, namespace=NS),
                     'driver': graph.spawn('driver', params, namespace=NS)}
            if with_sequencer:
                procs['sequencer'] = graph.spawn('step_sequencer', params, namespace=NS)
            return measure(graph, diagnostics, procs, windows)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main() -> int:
    """Print the lockstep figures."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--windows', type=int, default=5, help='1 s windows measured')
    parser.add_argument('--no-sequencer', action='store_true')
    parser.add_argument('--no-true-state', action='store_true',
                        help='driver.publish_true_state false (no ~/sim/true_state)')
    parser.add_argument('--no-compose', action='store_true',
                        help='separate processes only (no axis_container runs)')
    args = parser.parse_args()
    cases = [('driver + controller', False)]
    try:
        find_executable('step_sequencer')
        if not args.no_sequencer:
            cases.append(('driver + controller + sequencer', True))
    except FileNotFoundError:
        print('(no step_sequencer executable: measuring driver + controller only)')
    layouts = [False] if args.no_compose else [False, True]
    for (label, with_sequencer), composed in ((c, m) for c in cases for m in layouts):
        figures = run(with_sequencer, args.windows, not args.no_true_state, composed)
        label = ('axis_container: ' if composed else 'separate: ') + label
        cpu = ', '.join(f'{k.split(".", 1)[1]} {v:.0f}' for k, v in figures.items()
                        if k.startswith('cpu_us_per_tick.'))
        label += '' if args.no_true_state else ' (true state published)'
        load = Path('/proc/loadavg').read_text(encoding='ascii').split()[0]
        print(f'(load {load}) {label}: {figures["ticks_per_s"]:.0f} ticks/s (goal >= 3500); '
              'tick round trip '
              f'p50 {figures["rtt_p50_s"] * 1e3:.3f} ms, p99 {figures["rtt_p99_s"] * 1e3:.3f} '
              f'ms; CPU per tick [us]: {cpu}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
