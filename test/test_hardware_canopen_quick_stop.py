"""
Issue 13 finding 3 on a CANopen axis: a travel limit stops the carriage by the drive's quick stop.

The driver's servo loop (ROS-free) runs the CANopen backend with the simulated CiA 402 drive in
lockstep and pushes the axis at 10 N through a limit 1 mm away. The backend's quick stop is the
drive's own (:meth:`~friction_drive_axis.hardware.cia402.backend.CanopenBackend.quick_stop`):
the fault is latched at once with its reason, and the drive - quick stop command 0x0002, option
0x605A = 2 - brakes at its max torque on the motion it senses until standstill, then disables
(quick stop active, transition 11, then switch on disabled, transition 12). The generic braking
of the driver is not used.
"""

from canopen_helpers import canopen_driver
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.hardware.cia402.backend import CanopenBackend
from friction_drive_axis.hardware.cia402.state_machine import State
from friction_drive_axis.nodes.driver.servo_loop import ServoLoop


def test_a_travel_limit_is_stopped_by_the_drives_own_quick_stop():
    shared = from_flat(SharedConfig, {'clock_mode': 'lockstep', 'position_max_m': 1e-3})
    backend = CanopenBackend(shared, canopen_driver())
    states = []
    with backend:
        loop = ServoLoop(backend, True, lambda: 0, lambda t, fb: states.append(fb),
                         lambda enabled: None)
        loop.start(0.0, enable=True)
        for k in range(6000):      # 3 s of sim time: the limit is reached after ~0.45 s
            now = 1e-4 * k
            if loop.waiting:
                loop.command(loop.pending_ns, 10.0, now, loop.token)
            else:
                loop.cycle(now)
        diagnostics = backend.diagnostics()
        transitions = [(n, a, b) for n, a, b in backend.drive.sm.transitions]
    assert backend.fault.startswith('travel limit: machine position')
    assert loop.counters['travel_trips'] == 1
    assert loop.counters['braking_stops'] == 0         # not the driver's generic braking
    assert loop.brake.start_velocity_m_s > 0.03         # it crossed at speed
    # the drive's state machine went through quick stop active, then disabled itself
    assert (11, State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE) in transitions
    assert transitions[-1] == (12, State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED)
    assert diagnostics['canopen_quick_stop_active'] == '1'
    assert diagnostics['canopen_quick_stops_ended'] == '1'
    assert diagnostics['canopen_state'] == 'switch on disabled'
    drive = backend.drive.counters
    assert drive['quick_stops'] == drive['quick_stops_done'] == 1
    assert drive['quick_stop_periods'] > 10
    ys = [fb.position_m for fb in states]
    # braked at the drive's max torque (30 N): ~0.35 mm past the limit, then at rest
    assert max(ys) < 1e-3 + 0.5e-3, max(ys)
    assert abs(states[-1].velocity_m_s) < 1e-3
    braking = [fb.applied_force_n for fb in states if fb.applied_force_n < 0.0]
    assert len(braking) > 10 and min(braking) > -30.5   # reported: the drive's torque actual
    assert all(fb.applied_force_n == 0.0 for fb in states[-100:])
