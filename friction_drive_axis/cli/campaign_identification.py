"""
The campaign's identification phase: frequency responses and friction, through the services.

After the step plans, with PID + IMC, the campaign sets the controller's ``excitation.*``
parameters and calls ``~/excite`` for each excitation of :data:`EXCITATIONS` (the plant at
nanometre amplitudes in two bands, then once at micrometre amplitude), waiting for each to end on
the controller's ``/diagnostics``; then the sequencer runs :data:`FRICTION_PLAN`, micrometre
reverse steps for the Dahl sigma0 and F_r. About 8 s of sim time (under 15 s): the report's
frequency-response section and identification table come from this part of the bag.
"""

import re
import time
from typing import Any, Callable, Dict, List, Tuple

from friction_drive_axis.interface import CONTROLLER_NODE, SEQUENCER_NODE
from std_srvs.srv import SetBool, Trigger

#: (label, excitation.* parameters) in order: small amplitude in two bands, then large
EXCITATIONS: Tuple[Tuple[str, Dict[str, Any]], ...] = (
    ('plant 10-60 Hz, nm', {'excitation.signal': 'multisine', 'excitation.injection': 'force',
                            'excitation.f_min_hz': 10.0, 'excitation.f_max_hz': 60.0,
                            'excitation.slope': 0.0, 'excitation.force_amplitude_n': 0.02,
                            'excitation.lines': 20, 'excitation.duration_s': 2.0}),
    # each parameter is checked as it is set: the band is widened before it is narrowed
    ('plant 60-500 Hz, nm', {'excitation.f_max_hz': 500.0, 'excitation.f_min_hz': 60.0,
                             'excitation.slope': 1.2, 'excitation.force_amplitude_n': 0.6}),
    ('plant 10-40 Hz, um', {'excitation.f_min_hz': 10.0, 'excitation.f_max_hz': 40.0,
                            'excitation.slope': 0.0, 'excitation.force_amplitude_n': 4.0}),
)
#: the sequencer's plan for the friction: micrometre reverse steps
FRICTION_PLAN = {'pattern': 'reverse', 'step_size_m': 2e-6, 'steps': 4, 'dwell_s': 0.3}
#: wall time between ~/excite attempts while the reference is still settling [s]
RETRY_S = 0.1
#: how long (wall) refusals that wait for the axis are retried [s]
RETRY_FOR_S = 60.0


def run_identification(job: Any, client: Any, stop: Any, status: Callable[[], Dict[str, str]],
                       wait_plan: Callable[[int, int], None]) -> List[int]:
    """
    Run the excitations and the friction plan; return the sequencer's plan id(s) of the latter.

    :param job: the campaign job (``_name``, ``say``, ``_check``, ``_check_progress``).
    :param status: returns the controller's latest ``/diagnostics`` values.
    :param wait_plan: waits for ``count`` step events of plan ``plan_id``.
    """
    controller = job._name(CONTROLLER_NODE)
    wall = time.monotonic()
    sim = _stamp_s(status())
    job._check(client.call_service(SetBool, f'{controller}/set_imc', SetBool.Request(data=True)),
               'engage the IMC')
    for index, (label, params) in enumerate(EXCITATIONS, 1):
        for r in client.set_parameters(controller, params):
            if not r.successful:
                raise RuntimeError(f'the controller refused the excitation: {r.reason}')
        done = int(status().get('excitations', '0') or 0)
        asked = time.monotonic()
        while True:  # refused until the enable reached the controller and the reference rests
            job._check_progress(stop, job._diagnostics)
            reply = client.call_service(SetBool, f'{controller}/excite',
                                        SetBool.Request(data=True))
            if reply.success:
                break
            waiting = any(w in reply.message for w in ('moving', 'running', 'output is off'))
            if not waiting or time.monotonic() - asked > RETRY_FOR_S:
                raise RuntimeError(f'could not start the excitation: {reply.message}')
            client.spin_until(lambda: False, RETRY_S)
        job.say(f'identification {index}/{len(EXCITATIONS) + 1}: {label}: {reply.message}')
        started = time.monotonic()
        while not (int(status().get('excitations', '0') or 0) > done
                   and status().get('excitation_active') == 'False'):
            job._check_progress(stop, job._diagnostics)
            client.spin_until(lambda: False, 0.2)
            if time.monotonic() - started > 600.0:
                raise RuntimeError('the excitation did not end')
    job.say(f'identification {len(EXCITATIONS) + 1}/{len(EXCITATIONS) + 1}: friction, '
            f'{FRICTION_PLAN["steps"]} reverse steps of {FRICTION_PLAN["step_size_m"] * 1e6:g} um')
    sequencer = job._name(SEQUENCER_NODE)
    for r in client.set_parameters(sequencer, FRICTION_PLAN):
        if not r.successful:
            raise RuntimeError(f'the sequencer refused the friction plan: {r.reason}')
    reply = job._check(client.call_service(Trigger, f'{sequencer}/run', Trigger.Request()),
                       'start the friction plan')
    match = re.search(r'plan (\d+)', reply.message)
    plan_id = int(match.group(1)) if match else -1
    wait_plan(plan_id, FRICTION_PLAN['steps'])
    client.spin_until(lambda: _stamp_s(status()) > sim, 2.0)
    job.say(f'identification took {_stamp_s(status()) - sim:.1f} s of sim time, '
            f'{time.monotonic() - wall:.1f} s of wall time')
    return [plan_id]


def _stamp_s(values: Dict[str, str]) -> float:
    """Return the controller's last sample time from its diagnostics [s] (0: not known)."""
    text = values.get('last_stamp_ns', '')
    return int(text) / 1e9 if text.isdigit() else 0.0
