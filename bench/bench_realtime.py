"""
Realtime loop timing: driver + controller on the wall clock at 2 kHz.

Usage: ``python bench/bench_realtime.py [--seconds 60] [--rate 2000.0] [--no-imc]
[--imc-delay N]``. Goals:
fewer than 0.1 % of cycles later than 1.5 periods; command latency below one period
(the PID+IMC defaults assume the command acts one sample late).

The driver starts disabled; once the controller answers, ``~/enable`` starts the measurement
(the driver's ``total.*`` statistics run from the last enable), and after ``--seconds`` its
diagnostics give: period p50/p99/p99.9/max, late cycles, command latency p50/p99 (state
published -> its command received), commands acting two or more samples late, watchdog trips.
Also printed: CPU per cycle of each process, and the position spread at rest (a loop upset by
late commands shows up there first). Runs on a leased ROS domain with the loopback profile;
needs ``make venv``.
"""

import argparse
from pathlib import Path
import shutil
import sys
import tempfile
import time

from friction_drive_axis.core.config.params_file import (dump_params_file, load_params_file,
                                                         with_overrides)
from friction_drive_axis.share import config_path
import numpy as np
from sensor_msgs.msg import JointState

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))
import node_helpers as nh  # noqa: E402, I100
from ros_harness import RosGraph  # noqa: E402

NS = nh.NS


def main() -> int:
    """Run the loop for a while and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--rate', type=float, default=2000.0, help='rate_hz [Hz]')
    parser.add_argument('--no-imc', action='store_true', help='PID only')
    parser.add_argument('--imc-delay', type=int, default=-1,
                        help='imc.transport_delay_samples (-1: auto, 1 in realtime)')
    parser.add_argument('--imc-model', choices=('applied', 'command'), default='applied',
                        help='imc.model_input (default: applied)')
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix='bench_realtime_'))
    try:
        config = with_overrides(load_params_file(config_path('axis_sim.yaml')), {
            'shared.clock_mode': 'realtime', 'shared.rate_hz': args.rate,
            'driver.start_enabled': False, 'controller.imc.enabled': not args.no_imc,
            'controller.imc.transport_delay_samples': args.imc_delay,
            'controller.imc.model_input': args.imc_model})
        params = work / 'axis.yaml'
        dump_params_file(config, params)
        driver_name = f'{NS}/axis_driver'
        with RosGraph(work) as graph:
            client = graph.client()
            diagnostics = nh.Diagnostics(client)
            controller = graph.spawn('controller', params, namespace=NS)
            driver = graph.spawn('driver', params, namespace=NS)
            diagnostics.wait(f'{NS}/axis_controller', lambda v: int(v['samples']) > 100, 60.0)
            start = diagnostics.wait(driver_name, lambda v: True, 10.0, since=time.monotonic())
            reply = nh.set_bool(client, f'{driver_name}/enable', True)
            assert reply.success, reply.message
            t0 = time.monotonic()
            cpu0 = (nh.cpu_s(driver.pid), nh.cpu_s(controller.pid))
            nh.spin_for(client, args.seconds)
            states = nh.Recorder(client, JointState, f'{NS}/joint_states')
            client.spin_until(lambda: len(states) > 2200, 10.0)
            end = diagnostics.wait(driver_name, lambda v: True, 10.0, since=time.monotonic())
            cpu1 = (nh.cpu_s(driver.pid), nh.cpu_s(controller.pid))
            wall = time.monotonic() - t0
            _, y = states.column('position', 200, 2200)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    period = config.shared.dt_s
    cycles = int(end['ticks']) - int(start['ticks'])
    periods = int(end['total.periods'])
    late = int(end['total.late'])
    delta = {k: int(end[k]) - int(start[k])
             for k in ('commands', 'late_commands', 'stale_commands')}
    ms = 1e3
    law = 'PID' if args.no_imc else (f'PID+IMC, imc.model_input {args.imc_model}, '
                                     f'transport_delay_samples {args.imc_delay}')
    print(f'realtime {args.rate:g} Hz for {wall:.0f} s ({law}): {cycles} cycles, '
          f'{cycles / wall:.0f} cycles/s')
    print(f'  period p50 {float(end["total.period_p50_s"]) * ms:.3f} ms, p99 '
          f'{float(end["total.period_p99_s"]) * ms:.3f} ms, p99.9 '
          f'{float(end["total.period_p999_s"]) * ms:.3f} ms, max '
          f'{float(end["total.period_max_s"]) * ms:.3f} ms (T = {period * ms:.3f} ms)')
    print(f'  late cycles (> 1.5 T): {late} of {periods} = {100.0 * late / max(periods, 1):.3f} %'
          ' (goal < 0.1 %)')
    print(f'  command latency p50 {float(end["total.latency_p50_s"]) * ms:.3f} ms, p99 '
          f'{float(end["total.latency_p99_s"]) * ms:.3f} ms, max '
          f'{float(end["total.latency_max_s"]) * ms:.3f} ms; commands acting >= 2 samples late: '
          f'{100.0 * delta["late_commands"] / max(delta["commands"], 1):.2f} %, older than the '
          f'watchdog: {delta["stale_commands"]}')
    print(f'  watchdog trips {end["watchdog_trips"]}, fault {end["fault"] or "none"}; '
          'CPU per cycle: driver '
          f'{(cpu1[0] - cpu0[0]) / max(cycles, 1) * 1e6:.0f} us, controller '
          f'{(cpu1[1] - cpu0[1]) / max(cycles, 1) * 1e6:.0f} us')
    print(f'  position at rest: std {np.std(y) * 1e9:.2f} nm, peak-to-peak {np.ptp(y) * 1e9:.1f} '
          f'nm (encoder noise sigma {config.shared.encoder.effective[0] * 1e9:.2f} nm)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
