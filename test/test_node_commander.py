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

import time

from friction_drive_axis import cdr
from friction_drive_axis.nodes.qos import LOOP_QOS
import node_helpers as nh
import numpy as np
import pytest
from sensor_msgs.msg import JointState

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: realtime, as in test_node_watchdog.py: a loaded shared VM deschedules a process for > 0.1 s
#: at times; lockstep keeps the shipped lockstep_watchdog_timeout_s (2 s)
WATCHDOG_S = 0.4
ROGUE_FORCE_N = 3.0


class Rogue:
    """Answers every state with a constant force, stamp copied, no token."""

    def __init__(self, client) -> None:
        self.codec = cdr.JointStateEncoder(['axis'])
        self.pub = client.node.create_publisher(JointState, f'{nh.NS}/joint_command', LOOP_QOS)
        self.answered = 0
        client.node.create_subscription(JointState, f'{nh.NS}/joint_states', self._on,
                                        LOOP_QOS, raw=True)

    def _on(self, data: bytes) -> None:
        stamp_ns, _ = cdr.decode_first(data, 0)
        self.pub.publish(self.codec.encode(stamp_ns, (), (), (ROGUE_FORCE_N,)))
        self.answered += 1


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_a_rogue_commander_cannot_move_the_axis_or_feed_the_watchdog(ros_graph, mode):
    config = nh.axis_config({'shared.clock_mode': mode, 'driver.start_enabled': True,
                             'driver.watchdog_timeout_s': WATCHDOG_S,  # (lockstep: 2 s)
                             'controller.imc.enabled': mode == 'lockstep'})
    loop = nh.start_loop(ros_graph, config, mode)
    client, diagnostics = loop.client, loop.diagnostics
    enabled, states, controller = loop.enabled, loop.states, loop.controller
    driver_name = f'{nh.NS}/axis_driver'
    diagnostics.wait(f'{nh.NS}/axis_controller', lambda v: v['driver_enabled'] == 'True'
                     and int(v['samples']) > 1000, 30.0)
    held = np.mean(states.column('position', len(states) - 1000)[1])

    rogue = Rogue(client)
    n_rogue = len(states)
    since = time.monotonic()
    values = diagnostics.wait(driver_name, lambda v: int(v['foreign_commands']) > 500
                              and 'publishers on joint_command' in v['_message'], 20.0,
                              since=since)
    assert values['joint_command_publishers'] == '2' and values['backend.fault'] == ''
    assert client.spin_until(lambda: len(states) > n_rogue + 2000, 20.0)
    _, y = states.column('position', n_rogue)
    excursion = np.max(np.abs(y - held))
    print(f'{mode}: rogue answered {rogue.answered}, ignored {values["foreign_commands"]}, '
          f'largest excursion {excursion * 1e9:.1f} nm over {len(y)} samples')
    assert rogue.answered > 500 and len(y) > 2000
    # 3 N unopposed: microns within milliseconds (the old driver: +1.3 mm). Realtime on this
    # shared host (not a real-time one) holds to ~0.1 um on its own: a looser bound there
    assert excursion < (50e-9 if mode == 'lockstep' else 1e-6), excursion

    # the real controller dies; the rogue keeps answering every state: the watchdog trips
    killed_at = time.monotonic()
    controller.kill()
    controller.wait()
    assert client.spin_until(lambda: enabled and not enabled[-1], 10.0), \
        'the rogue kept the watchdog fed'
    values = diagnostics.wait(driver_name, lambda v: v['backend.fault'] == 'watchdog', 5.0)
    print(f'{mode}: watchdog tripped {float(values["fault_monotonic_s"]) - killed_at:.3f} s '
          'after the kill, the rogue still answering')
