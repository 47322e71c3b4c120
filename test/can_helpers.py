"""Helpers for the CAN backend tests: configurations on private virtual channels, the loop."""

import itertools
import os
import time
from typing import Any, Dict, List

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.control.controller import AxisController
from friction_drive_axis.core.control.setpoints import SetpointSchedule
from friction_drive_axis.core.steps.plans import StepPlan
from friction_drive_axis.hardware.backend import AxisBackend

_channels = itertools.count()


def fresh_channel() -> str:
    """Return a virtual channel no other test of this process uses."""
    return f'test-{os.getpid()}-{next(_channels)}'


def can_flat(**can_values: Any) -> Dict[str, Any]:
    """Return driver overrides for the CAN backend on a fresh channel (``can.`` prefixed)."""
    flat = {'backend': 'can', 'can.channel': fresh_channel(), 'can.feedback_timeout_s': 0.05}
    flat.update({f'can.{k}': v for k, v in can_values.items()})
    return flat


def can_driver(base: DriverConfig = None, **can_values: Any) -> DriverConfig:
    """Return a DriverConfig for the CAN backend with ``can.*`` overrides."""
    return from_flat(DriverConfig, can_flat(**can_values), base=base)


def closed_loop(backend: AxisBackend, config: AxisConfig, plan: StepPlan) -> Dict[str, List]:
    """
    Run ``core.simulation.closed_loop.simulate``'s lockstep order with a backend as the plant.

    Per tick: read, reset the controller at k = 0, target in effect, update, write. The
    backend must be open and enabled; the watchdog is never armed (no feed).
    """
    ctrl = AxisController(config.shared, config.controller)
    schedule = SetpointSchedule()
    for step in plan.steps:
        schedule.push(step.time_ns, step.target_m)
    period_ns = config.shared.period_ns
    out = {'y_m': [], 'command_n': [], 'applied_n': [], 'tick': [], 'counts': [], 'x_true_m': []}
    for k in range(plan.end_ns // period_ns):
        fb = backend.read()
        if k == 0:
            ctrl.reset(fb.position_m)
        target = schedule.advance(k * period_ns)
        if target is None:
            target = ctrl.target_m
        u = ctrl.update(fb.position_m, target)
        out['y_m'].append(fb.position_m)
        out['tick'].append(fb.tick)
        out['counts'].append(fb.counts)
        out['x_true_m'].append(fb.truth.position_m if fb.truth is not None else None)
        out['command_n'].append(u)
        out['applied_n'].append(backend.write_command(u, 0.0))
    return out


def cut_by_an_estop(backend, after: int = 3):
    """
    Install a backend wait hook that estops at its ``after``-th call; return the calls (times).

    The hook is what the driver node installs (``~/estop`` served between the slices of a
    blocking wait); here it stands in for an estop that arrives during the wait.
    """
    calls = []

    def hook() -> bool:
        calls.append(time.monotonic())
        if len(calls) == after:
            backend.estop()
            return True
        return False
    backend.wait_hook = hook
    return calls
