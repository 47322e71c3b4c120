"""
Realtime at 2 kHz: separate processes and the axis_container, in one run, one table.

Usage: ``python bench/bench_realtime.py [--seconds 30] [--repeat 3] [--rest-seconds 6]
[--variants before,before_fifo,separate_normal,separate,composed_normal,composed]
[--before REV] [--mode pid+imc] [--json FILE] [--floor-seconds 10]``.

Before and after the variants, ``host_floor.py`` runs a bare loop with the same deadlines and
scheduling and no work (``--floor-seconds``): the late cycles the host alone costs in this
stretch, the floor under every variant's "late > 1.5 T".

Variants (driver + controller, ``clock_mode: realtime``, the shipped axis_sim.yaml with the
controller mode ``--mode``: PID + IMC, the issue's subject, unless told otherwise):

* ``before``: the code before the realtime redesign (``--before REV``, extracted with ``git
  archive``): EventsExecutor timer in the driver, callbacks in the controller, default
  scheduling - the configuration the issue measured; ``before_fifo``: the same under
  ``chrt -f 50`` (every thread);
* ``separate_normal``: separate processes, servo threads on absolute deadlines,
  ``realtime.priority: 0`` (what a user without real-time privileges gets);
  ``separate``: the same with the shipped ``realtime.*`` (SCHED_FIFO 80/79, gc frozen);
* ``composed_normal`` / ``composed``: the ``axis_container`` (one servo thread for driver and
  controller), at normal priority / with the shipped ``realtime.*``.

Each run: start, enable, ``--seconds`` of loop with nothing else subscribed to the per-tick
topics (timing from the driver's ``total.*`` diagnostics, which restart at the enable; CPU per
cycle of every process from ``/proc``, split by thread: the servo parts from the servo
thread's own accounting), then the rest phase: the package's recorder (another process, as a
user records a run) records joint_states, the driver is disabled and enabled again, and the
measured position gives the largest 20 ms mean away from the target in the 2 s after the
enable and the std / peak-to-peak at rest after that (a re-enable refused because a fault
latched in the run, and a recording that ends early, are counted in ``faults``, with the
watchdog trips). "cmds >= 2 late": commands that reached the driver after the next cycle had
started, of all it received.
The lockstep figure at rest (the goal's reference) is ``simulate`` of the same rest. Variants
run back to back, rotated per repeat (a slow stretch of a shared machine hits each about
equally); the table holds the medians, and each row the 1-minute load average at its start.
"""

import argparse
import itertools
import json
import os
from pathlib import Path
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

from friction_drive_axis.analysis.recorded import load_run
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.controller import CONTROLLER_MODES
from friction_drive_axis.core.config.params_file import (dump_params_file, load_params_file,
                                                         with_overrides)
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.steps.plans import PlannedStep, StepPlan
from friction_drive_axis.share import config_path
from friction_drive_axis.timebase import s_to_ns
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'test'))
import node_helpers as nh  # noqa: E402, I100
from ros_harness import RosGraph  # noqa: E402

NS = nh.NS
DRIVER = f'{NS}/axis_driver'
CONTROLLER = f'{NS}/axis_controller'
RECORDER = f'{NS}/mcap_recorder'
#: the code before the realtime redesign (main before issue 12)
BEFORE_REV = 'f4a41be591c8ea0999ab971b22c3d07d060f533d'
VARIANTS = ('before', 'before_fifo', 'separate_normal', 'separate', 'composed_normal',
            'composed')
#: window of the enable transient, and the 20 ms means in it [s]
ENABLE_WINDOW_S = 2.0
MEAN_S = 0.02


def loadavg() -> float:
    """Return the 1-minute load average."""
    with open('/proc/loadavg', encoding='ascii') as f:
        return float(f.read().split()[0])


def thread_cpu(pid: int) -> Dict[int, tuple]:
    """Return ``{tid: (name, cpu_s)}`` of every thread of ``pid``."""
    out = {}
    tick = os.sysconf('SC_CLK_TCK')
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{tid}/stat', encoding='ascii') as f:
                head, rest = f.read().rsplit(') ', 1)
        except (FileNotFoundError, ProcessLookupError):
            continue
        fields = rest.split()
        out[int(tid)] = (head.split(' (', 1)[1], (int(fields[11]) + int(fields[12])) / tick)
    return out


def _group(name: str) -> str:
    if name.startswith('dds.'):
        return 'middleware'
    return 'servo' if name == 'servo' else 'executor'


def cpu_delta(a: Dict[int, tuple], b: Dict[int, tuple]) -> Dict[str, float]:
    """Return CPU seconds spent between two :func:`thread_cpu` readings, by thread group."""
    out: Dict[str, float] = {}
    for tid, (name, cpu) in b.items():
        g = _group(name)
        out[g] = out.get(g, 0.0) + cpu - a.get(tid, (name, 0.0))[1]
    return out


class Bench:
    """One invocation: the configuration, the old code (if asked for) and the results."""

    def __init__(self, args: argparse.Namespace, work: Path) -> None:
        self.args = args
        self.work = work
        self.before_tree: Optional[Path] = None
        self._serial = itertools.count()
        base = load_params_file(config_path('axis_sim.yaml'))
        self.config = with_overrides(base, {
            'shared.clock_mode': 'realtime', 'driver.start_enabled': False,
            **{f'controller.{k}': v for k, v in CONTROLLER_MODES[args.mode].items()},
            'container.sequencer': False})  # driver + controller in every variant

    def extract_before(self) -> bool:
        """Extract the old package (``--before``) into the work folder; False if impossible."""
        tree = self.work / 'before'
        tree.mkdir()
        try:
            archive = subprocess.run(['git', '-C', str(ROOT), 'archive', self.args.before,
                                      'friction_drive_axis'], check=True, capture_output=True)
            subprocess.run(['tar', '-x', '-C', str(tree)], input=archive.stdout, check=True)
        except (OSError, subprocess.CalledProcessError) as err:
            print(f'(no "before" variants: cannot extract {self.args.before}: {err})')
            return False
        self.before_tree = tree
        return True

    def params(self, variant: str) -> Path:
        """Write the parameters file of a variant."""
        overrides = {}
        if variant.endswith('_normal'):
            overrides = dict(nh.NORMAL_PRIORITY)
        config = with_overrides(self.config, overrides)
        path = self.work / f'{variant}.yaml'
        dump_params_file(config, path)
        return path

    def spawn(self, graph: RosGraph, variant: str, params: Path) -> Dict[str, object]:
        """Start the processes of a variant."""
        if variant.startswith('composed'):
            return {'container': graph.spawn('axis_container', params, namespace=NS)}
        if variant.startswith('before'):
            fifo = ['chrt', '-f', '50'] if variant == 'before_fifo' else []
            graph.env['PYTHONPATH'] = str(self.before_tree)
            try:
                # -P: not the working directory (this checkout) before PYTHONPATH
                return {role: graph.spawn(fifo + [sys.executable, '-P', '-c', (
                    'import sys; from friction_drive_axis.nodes.entry_points import '
                    f'{role}; sys.exit({role}())')], params, namespace=NS)
                    for role in ('controller', 'driver')}
            finally:
                del graph.env['PYTHONPATH']
        return {role: graph.spawn(role, params, namespace=NS)
                for role in ('controller', 'driver')}

    def run(self, variant: str) -> Dict[str, float]:
        """Run one variant once; return its figures."""
        params = self.params(variant)
        out: Dict[str, float] = {'load': loadavg()}
        with RosGraph(self.work) as graph:
            client = graph.client()
            diagnostics = nh.Diagnostics(client)
            procs = self.spawn(graph, variant, params)
            diagnostics.wait(CONTROLLER, lambda v: int(v['samples']) > 100, 60.0)
            nh.spin_for(client, 1.0)  # start-up work (gc, discovery) done
            start = diagnostics.wait(DRIVER, lambda v: True, 10.0, since=time.monotonic())
            reply = nh.set_bool(client, f'{DRIVER}/enable', True)
            assert reply.success, reply.message
            t0 = time.monotonic()
            cpu0 = {k: thread_cpu(p.pid) for k, p in procs.items()}
            nh.spin_for(client, self.args.seconds)
            end = diagnostics.wait(DRIVER, lambda v: True, 10.0, since=time.monotonic())
            t_end = next(t for t, s in reversed(diagnostics.statuses) if s.name == DRIVER)
            cpu1 = {k: thread_cpu(p.pid) for k, p in procs.items()}
            out.update(self.timing(start, end, t_end - t0))
            out.update(self.cpu(variant, end, cpu0, cpu1, int(end['total.periods']) + 1))
            out.update(self.rest(graph, client, diagnostics, variant))
            dead = [k for k, p in procs.items() if p.poll() is not None]
            if dead:  # counted in faults; the output says why
                print(f'  ({variant}: {dead} exited: '
                      + ''.join(graph.output(p)[-800:] for p in procs.values()) + ')', flush=True)
                out['exited'] = 1.0
        return out

    @staticmethod
    def timing(start: dict, end: dict, wall_s: float) -> Dict[str, float]:
        """Return the loop figures from the driver's diagnostics at the enable and the end."""
        periods = int(end['total.periods'])
        received = ('commands', 'stale_commands', 'too_late_commands', 'ignored_commands',
                    'bad_commands')  # every command that reached the driver, used or not
        delta = {k: int(end.get(k, 0)) - int(start.get(k, 0))  # (the old code: no too_late)
                 for k in received + ('late_commands',)}
        delta['received'] = sum(delta[k] for k in received)
        out = {'cycles_per_s': (periods + 1) / wall_s,
               'p50_ms': float(end['total.period_p50_s']) * 1e3,
               'p99_ms': float(end['total.period_p99_s']) * 1e3,
               'p999_ms': float(end['total.period_p999_s']) * 1e3,
               'max_ms': float(end['total.period_max_s']) * 1e3,
               'late15_pct': 100.0 * int(end['total.late']) / max(periods, 1),
               'lat50_ms': float(end['total.latency_p50_s']) * 1e3,
               'lat99_ms': float(end['total.latency_p99_s']) * 1e3,
               'cmd_late_pct': 100.0 * delta['late_commands'] / max(delta['received'], 1),
               'watchdog_trips': float(end['watchdog_trips'])}
        if 'total.late_3t' in end:  # not in the code before
            out['late3_pct'] = 100.0 * int(end['total.late_3t']) / max(periods, 1)
            out['missed'] = float(int(end['servo.missed_deadlines'])
                                  - int(start['servo.missed_deadlines']))
        return out

    @staticmethod
    def cpu(variant: str, end: dict, cpu0: dict, cpu1: dict, cycles: int) -> Dict[str, float]:
        """Return CPU per cycle [us]: per process, and per node in the container."""
        out = {}
        for label in cpu0:
            groups = cpu_delta(cpu0[label], cpu1[label])
            out[f'cpu.{label}'] = sum(groups.values()) / cycles * 1e6
            for g, v in groups.items():
                out[f'cpu.{label}.{g}'] = v / cycles * 1e6
        if variant.startswith('composed'):
            # the servo thread's own split; what the other threads spend is shared
            for part in ('driver', 'controller', 'wait'):
                out[f'cpu.servo.{part}'] = float(end[f'servo.cpu_us_per_cycle.{part}'])
        return out

    def rest(self, graph: RosGraph, client, diagnostics: nh.Diagnostics,
             variant: str) -> Dict[str, float]:
        """
        Disable, enable, and record joint_states with the recorder in its own process.

        The package's ``mcap_recorder`` (another process, as a user records a run): a client in
        this process loses samples when the loop runs under SCHED_FIFO on a loaded machine.
        """
        bags = self.work / f'bags_{variant}_{next(self._serial)}'
        params = self.work / f'{variant}_recorder.yaml'
        dump_params_file(with_overrides(self.config, {
            'recorder.output_dir': str(bags), 'recorder.topics': ('joint_states',)}), params)
        recorder = graph.spawn('recorder', params, namespace=NS)
        try:
            try:
                diagnostics.wait(RECORDER,
                                 lambda v: int(v.get(f'count {NS}/joint_states', 0)) > 100, 60.0)
            except TimeoutError as err:  # a recorder that did not start: counted, not fatal
                print(f'  ({err})', flush=True)
                return {'stalled': 1.0}
            assert nh.set_bool(client, f'{DRIVER}/enable', False).success
            nh.spin_for(client, 0.3)
            t_en = time.time_ns()  # stamps are the driver's system clock
            reply = nh.set_bool(client, f'{DRIVER}/enable', True)
            t_en = (t_en + time.time_ns()) // 2
            if not reply.success:  # a fault latched during the run (the old code's watchdog)
                print(f'  (re-enable refused: {reply.message})', flush=True)
                return {'refused': 1.0}
            target = float(diagnostics.wait(CONTROLLER,
                                            lambda v: v['driver_enabled'] == 'True', 10.0,
                                            since=time.monotonic())['target_m'])
            nh.spin_for(client, self.args.rest_seconds + 0.5)
        finally:
            graph.stop(recorder)
        (bag,) = [p for p in bags.iterdir() if p.is_dir()]
        states = load_run(bag, NS).joint_states
        stamps, y = states.stamp_ns, states.column('position')
        t = (stamps - t_en) * 1e-9
        if t[-1] < self.args.rest_seconds - 0.1:
            print(f'  (joint_states recorded up to {t[-1]:.3f} s after the enable)', flush=True)
            return {'stalled': 1.0}
        window = (t >= 0.0) & (t < ENABLE_WINDOW_S)
        bins = np.floor(t[window] / MEAN_S).astype(int)
        counts = np.bincount(bins)
        means = (np.bincount(bins, y[window]) / np.maximum(counts, 1))[counts > 0]
        at_rest = (t >= ENABLE_WINDOW_S) & (t < self.args.rest_seconds)
        rest = y[at_rest]
        expected = (self.args.rest_seconds - ENABLE_WINDOW_S) * self.config.shared.rate_hz
        return {'std_nm': float(np.std(rest)) * 1e9, 'pp_nm': float(np.ptp(rest)) * 1e9,
                'en20_nm': float(np.max(np.abs(means - target))) * 1e9, 'refused': 0.0,
                'rest_samples_pct': 100.0 * rest.size / expected}


def host_floor(seconds: float) -> str:
    """Run ``host_floor.py`` (the bare loop at the shipped scheduling); return its line."""
    done = subprocess.run([sys.executable, str(ROOT / 'bench' / 'host_floor.py'), '--seconds',
                           f'{seconds:g}'], capture_output=True, text=True, check=False)
    return (done.stdout.strip() or done.stderr.strip()) + f' (load {loadavg():.2f})'


def lockstep_rest_std_nm(config: AxisConfig, rest_s: float) -> float:
    """Return the measured-position std at rest of the same axis in lockstep (``simulate``)."""
    cfg = with_overrides(config, {'shared.clock_mode': 'lockstep'})
    plan = StepPlan(0.0, s_to_ns(rest_s), (PlannedStep(0, 0, 0.0, 0.0),))
    result = simulate(cfg, plan)
    return float(np.std(result.y_m[result.t_s >= ENABLE_WINDOW_S])) * 1e9


COLUMNS = (('load', 'load', '{:.1f}'), ('cycles_per_s', 'cycles/s', '{:.0f}'),
           ('p50_ms', 'p50 ms', '{:.3f}'), ('p99_ms', 'p99 ms', '{:.3f}'),
           ('p999_ms', 'p99.9 ms', '{:.3f}'), ('max_ms', 'max ms', '{:.2f}'),
           ('late15_pct', 'late > 1.5 T', '{:.3f} %'), ('late3_pct', 'late > 3 T', '{:.3f} %'),
           ('missed', 'skipped', '{:.0f}'), ('lat50_ms', 'cmd lat p50 ms', '{:.3f}'),
           ('lat99_ms', 'cmd lat p99 ms', '{:.3f}'),
           ('cmd_late_pct', 'cmds >= 2 late', '{:.2f} %'), ('cpu', 'CPU/cycle us', '{}'),
           ('std_nm', 'rest std nm', '{:.2f}'), ('pp_nm', 'rest p-p nm', '{:.0f}'),
           ('en20_nm', 'enable 20 ms max nm', '{:.1f}'), ('faults', 'faults', '{}'))


def median(runs: List[Dict[str, float]], key: str) -> float:
    """Return the median of ``key`` over the runs that have it (nan if none)."""
    values = [r[key] for r in runs if key in r]
    return statistics.median(values) if values else float('nan')


def cpu_text(variant: str, runs: List[Dict[str, float]]) -> str:
    """Return the CPU column: per process (separate) or per node + shared (container)."""
    if variant.startswith('composed'):
        total = median(runs, 'cpu.container')
        drv, ctl = median(runs, 'cpu.servo.driver'), median(runs, 'cpu.servo.controller')
        return (f'{total:.0f} both: driver {drv:.0f}, controller {ctl:.0f}, shared '
                f'{total - drv - ctl:.0f}')
    drv, ctl = median(runs, 'cpu.driver'), median(runs, 'cpu.controller')
    return f'driver {drv:.0f}, controller {ctl:.0f}'


def row(variant: str, runs: List[Dict[str, float]]) -> str:
    """Return one Markdown table row of medians."""
    cells = [variant]
    for key, _, fmt in COLUMNS:
        if key == 'cpu':
            cells.append(cpu_text(variant, runs))
            continue
        if key == 'faults':  # watchdog trips in the loop; runs whose re-enable was refused
            trips = sum(int(r.get('watchdog_trips', 0)) for r in runs)
            refused = sum(int(r.get('refused', 0)) for r in runs)
            stalled = sum(int(r.get('stalled', 0)) for r in runs)
            exited = sum(int(r.get('exited', 0)) for r in runs)
            cells.append(f'{trips} trips, {refused}/{len(runs)} refused'
                         + (f', {stalled}/{len(runs)} stalled' if stalled else '')
                         + (f', {exited}/{len(runs)} exited' if exited else ''))
            continue
        value = median(runs, key)
        cells.append('–' if value != value else fmt.format(value))
    return '| ' + ' | '.join(cells) + ' |'


def main() -> int:
    """Run every variant ``--repeat`` times and print the table of medians."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--seconds', type=float, default=30.0, help='loop time per run [s]')
    parser.add_argument('--repeat', type=int, default=3, help='runs per variant (median)')
    parser.add_argument('--rest-seconds', type=float, default=6.0,
                        help='rest phase after the enable, its first 2 s the transient [s]')
    parser.add_argument('--variants', default=','.join(VARIANTS))
    parser.add_argument('--before', default=BEFORE_REV,
                        help='git revision of the "before" variants')
    parser.add_argument('--mode', default='pid+imc', choices=sorted(CONTROLLER_MODES),
                        help='controller mode (the shipped default is pid+friction)')
    parser.add_argument('--json', help='write every run to this file')
    parser.add_argument('--floor-seconds', type=float, default=10.0,
                        help='bare loop before and after the variants (0: none) [s]')
    args = parser.parse_args()
    variants = [v for v in args.variants.split(',') if v]
    unknown = set(variants) - set(VARIANTS)
    if unknown:
        parser.error(f'unknown variants {sorted(unknown)}; known: {", ".join(VARIANTS)}')
    # SIGTERM ends the run like Ctrl-C: the graph's processes are stopped on the way out
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    work = Path(tempfile.mkdtemp(prefix='bench_realtime_'))
    results: Dict[str, List[Dict[str, float]]] = {v: [] for v in variants}
    print(f'load at start {loadavg():.2f}; {args.repeat} x {args.seconds:g} s per variant, '
          f'controller mode {args.mode}, 2 kHz', flush=True)
    floors = [host_floor(args.floor_seconds)] if args.floor_seconds > 0 else []
    print(*floors, sep='\n', flush=True)
    try:
        bench = Bench(args, work)
        if any(v.startswith('before') for v in variants) and not bench.extract_before():
            variants = [v for v in variants if not v.startswith('before')]
        for r in range(args.repeat):
            order = variants[r % len(variants):] + variants[:r % len(variants)]
            for variant in order:
                figures = bench.run(variant)
                results[variant].append(figures)
                print(f'[{r + 1}/{args.repeat}] ' + row(variant, [figures]), flush=True)
        reference = lockstep_rest_std_nm(bench.config, args.rest_seconds)
        if args.floor_seconds > 0:
            floors.append(host_floor(args.floor_seconds))
    finally:
        shutil.rmtree(work, ignore_errors=True)
        if args.json:
            Path(args.json).write_text(json.dumps(results, indent=1), encoding='utf-8')
    print(f'\nmedians of {args.repeat} runs of {args.seconds:g} s; load at the end '
          f'{loadavg():.2f}; lockstep at rest: std {reference:.2f} nm (goal <= 1.3 x = '
          f'{1.3 * reference:.2f} nm)')
    print('| variant | ' + ' | '.join(h for _, h, _ in COLUMNS) + ' |')
    print('|' + '---|' * (len(COLUMNS) + 1))
    for variant in variants:
        print(row(variant, results[variant]))
    for when, line in zip(('before', 'after'), floors):
        print(f'{line} [{when} the variants]')
    print('goals: >= 1990 cycles/s, late > 1.5 T < 0.1 %, commands >= 2 late < 1 %, CPU <= 120 '
          'us per cycle per node, rest std <= 1.3 x lockstep, enable 20 ms max <= 10 nm')
    return 0


if __name__ == '__main__':
    sys.exit(main())
