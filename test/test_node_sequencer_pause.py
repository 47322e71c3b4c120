"""
A sequencer paused by SIGSTOP on a running lockstep graph finishes its plan (issue 13 8a).

Before the fix (paused 1 s or more) its stall check, the first callback to run after SIGCONT,
found no joint_states for over the 1 s bound - the samples were waiting in its own queue - and
aborted the run blaming the driver ("no joint_states ...: driver stopped?"). Now the check sees
that it ran late itself (:mod:`friction_drive_axis.nodes.sequencer.stall`), counts
``self_paused`` and gives the driver a full bound again; the backlog then carries the plan on.

Two steps; the pause starts right after the first step's event, when the second (last)
set-point was handed out already, so none falls due inside the pause. (One that did would be
handed out from the backlog, stamped a lead after an old sample: in the past for a controller
that ran on meanwhile, and refused. Not tested here: the lockstep loop runs on without the
sequencer, up to ~1.7x real time when idle.)
"""

import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from friction_drive_axis.core.steps.report import parse_step_event
from friction_drive_axis.nodes.messages import diagnostic_values
import node_helpers as nh
import pytest
from std_srvs.srv import Trigger

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SEQ = f'{nh.NS}/step_sequencer'
STEPS = 2
#: 2 s of sim time left at the pause, so the plan normally still runs when it ends (the graph
#: runs on without the sequencer, up to ~1.7x real time when idle): with the fix reverted the
#: stall check then aborts it (seen); with a 0.5 s dwell the backlog finished it first and only
#: self_paused (0) told the two apart
DWELL_S = 2.0
#: beyond the 1 s stall bound by a clear margin: the old check, whichever callback ran first
#: after SIGCONT, saw over 1 s of silence (a pause of exactly the bound is a coin toss)
PAUSE_S = 1.5


def test_a_paused_sequencer_finishes_its_plan_without_blaming_the_driver(ros_graph):
    # (this test is about the sequencer: a loaded host's wall-time stalls must not fault the
    # lockstep loop, whose watchdog arms at the enable; the watchdog tests are elsewhere)
    config = nh.axis_config({'driver.start_enabled': True, 'sequencer.pattern': 'staircase',
                             'driver.lockstep_watchdog_timeout_s': 30.0,
                             'controller.stale_timeout_s': 1.0,
                             'sequencer.steps': STEPS, 'sequencer.dwell_s': DWELL_S,
                             'sequencer.lead_s': 0.1})
    params = nh.write_config(config, ros_graph.work_dir / 'pause.yaml')
    procs = {name: ros_graph.spawn(name, params, namespace=nh.NS)
             for name in ('driver', 'controller', 'step_sequencer')}
    client = ros_graph.client('pause_test')
    diagnostics = nh.Diagnostics(client)
    events = client.subscribe(DiagnosticArray, f'{nh.NS}/step_events', depth=100)
    client.wait_for_service(Trigger, f'{SEQ}/run', timeout_s=nh.WAIT_S)
    # the loop runs and the sequencer takes its samples (discovery takes seconds when loaded)
    diagnostics.wait(SEQ, lambda v: int(v['samples_received']) > 2000
                     and v['output_enabled'] == 'True', nh.WAIT_S)
    reply = nh.trigger(client, f'{SEQ}/run')
    assert reply.success, reply.message

    def logs() -> str:
        return '\n'.join(f'--- {name}\n{ros_graph.output(proc)[-1500:]}'
                         for name, proc in procs.items()) + f'\n{diagnostics.latest(SEQ)}'
    # the first step is measured: mid-run (lockstep on a loaded host: slower than real time)
    assert client.spin_until(lambda: len(events) >= 1, nh.WAIT_S), logs()
    sequencer = procs['step_sequencer']
    os.kill(sequencer.pid, signal.SIGSTOP)
    stopped_at = time.monotonic()
    try:
        nh.spin_for(client, PAUSE_S)
    finally:
        os.kill(sequencer.pid, signal.SIGCONT)
    paused_s = time.monotonic() - stopped_at
    reported = len(events)

    assert client.spin_until(lambda: len(events) >= STEPS, nh.WAIT_S), logs()
    values = diagnostics.wait(SEQ, lambda v: v['state'] == 'idle', nh.WAIT_S,
                              since=time.monotonic())
    log = ros_graph.output(sequencer)
    reports = [parse_step_event(diagnostic_values(msg.status[0])) for msg in events]
    print(f'paused {paused_s:.2f} s after {reported} of {STEPS} step events; self_paused '
          f'{values["self_paused"]}; '
          + '; '.join(f'step {r.step_id}: moved {r.metrics.shift_m * 1e9:+.1f} nm, aborted '
                      f'{r.aborted}, missing samples {r.missing_samples}' for r in reports))
    # the plan ran to its end: no step cut short, no abort naming the driver
    assert not any(r.aborted for r in reports), logs()
    assert 'driver stopped' not in log and 'sim time stalled' not in log, logs()
    assert 'run) finished: ' in log, logs()
    # the sequencer knew the silence was its own; every sample of every window was taken
    assert int(values['self_paused']) >= 1, values
    assert all(r.missing_samples == 0 for r in reports), reports
    assert [r.size_m for r in reports] == [config.sequencer.step_size_m] * STEPS
    assert all(r.metrics.resolved for r in reports), reports
