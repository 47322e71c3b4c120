"""
One commander (issue 13 finding 4): a rogue publisher on joint_command cannot move the axis.

A second node answers every joint_states sample with +3 N, copying its stamp (rclpy gives a
subscriber no identity of the publisher, so the stamp alone cannot tell the two apart). Before
the enable token, it raced the controller: +1.3 mm / -27 um excursions and only an
``ignored_commands`` counter, and it kept the watchdog fed after the real controller died. Now
the driver reports an ERROR (two publishers on joint_command), ignores the rogue's commands
(``foreign_commands``), the axis stays where the controller holds it, and a killed controller
still trips the watchdog while the rogue keeps answering.
"""

from pathlib import Path
import sys
import time

import node_helpers as nh
import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: realtime, as in test_node_watchdog.py: a loaded shared VM deschedules a process for > 0.1 s
#: at times; lockstep keeps the shipped lockstep_watchdog_timeout_s (2 s)
WATCHDOG_S = 0.4
ROGUE_FORCE_N = 3.0
#: the rogue: a process of its own (the test process is too slow on a loaded host to answer
#: 2 kHz states itself), answering every state with ROGUE_FORCE_N, stamp copied, no token
ROGUE = [sys.executable, str(Path(__file__).with_name('fixture_rogue_commander.py')),
         repr(ROGUE_FORCE_N)]


def _excursion_report(states: nh.Recorder, start: int, held: float,
                      diagnostics: nh.Diagnostics, driver_name: str) -> str:
    """Say where and how the axis moved (the trace around the worst sample, the counters)."""
    stamps, y = states.column('position', start)
    _, effort = states.column('effort', start)
    tokens = states.tokens(start)
    worst = int(np.argmax(np.abs(y - held)))
    first_bad = int(np.argmax(np.abs(y - held) > 1e-6))
    lo = max(0, first_bad - 20)
    changes = np.nonzero(np.diff(tokens))[0]
    return (f'excursion {(y[worst] - held) * 1e9:.1f} nm at sample {worst} of {len(y)}; '
            f'first beyond 1 um at {first_bad}; token changes at {changes[:10]}; '
            f'effort from {lo}: {np.round(effort[lo:first_bad + 20], 3)}; '
            f'y - held [nm] from {lo}: {np.round((y[lo:first_bad + 20] - held) * 1e9, 1)}; '
            f'stamp steps [ms]: {np.round(np.diff(stamps[lo:first_bad + 20]) * 1e-6, 2)}; '
            f'driver: {diagnostics.latest(driver_name)}; controller: '
            f'{diagnostics.latest(nh.NS + "/axis_controller")}')


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_a_rogue_commander_cannot_move_the_axis_or_feed_the_watchdog(ros_graph, mode):
    config = nh.axis_config({'shared.clock_mode': mode, 'driver.start_enabled': True,
                             'driver.watchdog_timeout_s': WATCHDOG_S,  # (lockstep: 2 s)
                             'controller.imc.enabled': mode == 'lockstep'},
                            shipped_realtime=True)
    loop = nh.start_loop(ros_graph, config, mode)
    client, diagnostics = loop.client, loop.diagnostics
    enabled, states, controller = loop.enabled, loop.states, loop.controller
    driver_name = f'{nh.NS}/axis_driver'
    diagnostics.wait(f'{nh.NS}/axis_controller', lambda v: v['driver_enabled'] == 'True'
                     and int(v['samples']) > 1000, nh.WAIT_S)
    if mode == 'realtime':  # what the OS granted (a refusal runs on at normal priority)
        for name in (driver_name, f'{nh.NS}/axis_controller'):
            values = diagnostics.wait(name, lambda v: 'rt.priority' in v, nh.WAIT_S)
            print(f'realtime: {name}: {nh.realtime_report(values)}')
    held = np.mean(states.column('position', len(states) - 1000)[1])

    rogue = ros_graph.spawn(ROGUE, namespace=nh.NS)
    n_rogue = len(states)
    since = time.monotonic()
    values = diagnostics.wait(driver_name, lambda v: int(v['foreign_commands']) > 500
                              and 'publishers on joint_command' in v['_message'], nh.WAIT_S,
                              since=since)
    assert values['joint_command_publishers'] == '2' and values['backend.fault'] == ''
    assert client.spin_until(lambda: len(states) > n_rogue + 2000, nh.WAIT_S)
    _, y = states.column('position', n_rogue)
    excursion = np.max(np.abs(y - held))
    print(f'{mode}: rogue commands ignored {values["foreign_commands"]}, '
          f'largest excursion {excursion * 1e9:.1f} nm over {len(y)} samples')
    assert len(y) > 2000
    # 3 N unopposed: microns within milliseconds (the old driver: +1.3 mm). Realtime on this
    # shared host (not a real-time one) holds to ~0.1 um on its own: a looser bound there
    assert excursion < (50e-9 if mode == 'lockstep' else 1e-6), _excursion_report(
        states, n_rogue, held, diagnostics, driver_name)

    # the real controller dies; the rogue keeps answering every state: the watchdog trips
    killed_at = time.monotonic()
    controller.kill()
    controller.wait()
    assert rogue.poll() is None, ros_graph.output(rogue)
    assert client.spin_until(lambda: enabled and not enabled[-1], nh.WAIT_S), \
        'the rogue kept the watchdog fed'
    values = diagnostics.wait(driver_name, lambda v: v['backend.fault'] == 'watchdog', nh.WAIT_S)
    foreign = int(values['foreign_commands'])
    print(f'{mode}: watchdog tripped {float(values["fault_monotonic_s"]) - killed_at:.3f} s '
          f'after the kill, the rogue still answering ({foreign} commands ignored)')
    assert rogue.poll() is None, ros_graph.output(rogue)
