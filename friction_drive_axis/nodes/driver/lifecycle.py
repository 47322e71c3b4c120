"""
The driver's lifecycle, ROS-free: what each managed-node transition does to the servo loop.

The driver node is an rclpy ``LifecycleNode``; rclpy keeps the state machine and its services
(``~/change_state``, ``~/get_state``, ...), and each transition callback hands over to this
object, which does the work and says whether it succeeded:

==============  ==============================================================================
configure       open the backend (``canopen``: SDO set-up, PDO mapping, NMT start)
activate        enable the output exactly as ``~/enable true`` does (a new enable token, the
                watchdog armed, a new set-point scope; ``canopen``: operation enabled); refused
                while a fault is latched. Before the loop's first tick the enable is left to
                the tick (:attr:`DriverLifecycle.enable_at_start`), as ``start_enabled`` was.
deactivate      disable the output exactly as ``~/enable false`` does (``canopen``: out of
                operation enabled)
cleanup         disable, close the backend
shutdown, error output zero (disable), close the backend
==============  ==============================================================================

The output can be enabled only while *active* (:meth:`DriverLifecycle.enable_refusal`); active
does not mean enabled: ``~/enable false``, the watchdog, an estop or any other fault turn the
output off and the node stays active (a fault latches as without the lifecycle: ``~/reset_fault``
and ``~/enable true`` bring the output back; the lifecycle state is the operator's, a fault is
the axis'). While the backend is closed the loop ticks on without reading it
(:mod:`.servo_loop`). A failed transition leaves the state where it was and its reason in
:attr:`DriverLifecycle.failure` until the next transition succeeds.
"""

from typing import NamedTuple, Optional, Tuple

from friction_drive_axis.errors import AxisError
from friction_drive_axis.nodes.driver.servo_loop import ServoLoop

UNCONFIGURED = 'unconfigured'
INACTIVE = 'inactive'
ACTIVE = 'active'
FINALIZED = 'finalized'


class Outcome(NamedTuple):
    """The result of one transition: ok, else why (and the backend's own error text)."""

    ok: bool
    reason: str = ''    # why it failed, a sentence ('' on success)
    cause: str = ''     # the backend's error text, when it is the cause ('' otherwise)


class DriverLifecycle:
    """
    The transitions of the driver's managed node, applied to its servo loop and backend.

    Call every method with the node's loop lock held (the realtime servo thread runs the loop).

    :param loop: the driver's servo loop (its backend closed: the node starts unconfigured).
    :param node_name: the node's fully qualified name, for the commands in refusals.
    """

    def __init__(self, loop: ServoLoop, node_name: str) -> None:
        self.loop = loop
        self.backend = loop.backend
        self.node_name = node_name
        self.state = UNCONFIGURED
        #: the loop's first tick enables the output (an activation before that tick)
        self.enable_at_start = False
        #: the reason of the last failed transition ('' after one that succeeded)
        self.failure = ''
        #: ... and the backend's own error text, where it is the cause
        self.failure_cause = ''

    # -- transitions ---------------------------------------------------------------------------
    def configure(self) -> Outcome:
        """Open the backend: unconfigured -> inactive (failure: it stays closed)."""
        try:
            self.backend.open()
        except AxisError as err:
            return self._failed(f'configure failed: the {self.backend.name} backend did not '
                                f'open: {err}', str(err))
        return self._reached(INACTIVE)

    def activate(self, now_s: float, enable_output: bool = True) -> Outcome:
        """
        Enable the output as ``~/enable true`` does: inactive -> active.

        :param enable_output: False: active with the output still off (the activation of
            ``lifecycle.autostart`` without ``start_enabled``).
        """
        fault = self.backend.fault
        if fault is not None:
            return self._failed(f'activate failed: fault latched ({fault}): call '
                                f'{self.node_name}/reset_fault, then activate again')
        if not self.loop.started:
            self.enable_at_start = enable_output
        elif enable_output:
            try:
                self.loop.enable(now_s)
            except AxisError as err:
                return self._failed(f'activate failed: the output did not enable: {err}',
                                    str(err))
        return self._reached(ACTIVE)

    def deactivate(self, now_s: float) -> Outcome:
        """Disable the output as ``~/enable false`` does: active -> inactive."""
        self.enable_at_start = False
        self.loop.disable(now_s)
        return self._reached(INACTIVE)

    def cleanup(self, now_s: float) -> Outcome:
        """Close the backend: inactive -> unconfigured."""
        self._zero_and_close(now_s)
        return self._reached(UNCONFIGURED)

    def shutdown(self, now_s: float) -> Outcome:
        """Output zero, backend closed: any state -> finalized."""
        self._zero_and_close(now_s)
        return self._reached(FINALIZED)

    def error(self, now_s: float) -> Outcome:
        """Error processing: output zero, backend closed -> unconfigured."""
        self._zero_and_close(now_s)
        return self._reached(UNCONFIGURED)

    # -- what the node asks --------------------------------------------------------------------
    def enable_refusal(self) -> Optional[str]:
        """Return why ``~/enable true`` is refused in this state (None: active, allowed)."""
        if self.state == ACTIVE:
            return None
        command = f'ros2 lifecycle set {self.node_name}'
        if self.state == INACTIVE:
            how = f'activate it first: {command} activate'
        elif self.state == UNCONFIGURED:
            how = f'configure and activate it first: {command} configure, then activate'
        else:
            how = 'restart the driver'
        return f'the driver is {self.state} (lifecycle): {how}'

    def status(self, level: str, message: str) -> Tuple[str, str]:
        """Return the diagnostics' level and message with the lifecycle state on top."""
        if self.failure:
            return 'error', (self.failure if level != 'error'
                             else f'{message}; {self.failure}')
        if self.state != ACTIVE and level == 'ok':
            return 'ok', f'lifecycle {self.state}: output off'
        return level, message

    # -- internals -----------------------------------------------------------------------------
    def _zero_and_close(self, now_s: float) -> None:
        self.enable_at_start = False
        self.loop.disable(now_s)
        self.backend.close()

    def _reached(self, state: str) -> Outcome:
        self.state = state
        self.failure = self.failure_cause = ''
        return Outcome(True)

    def _failed(self, reason: str, cause: str = '') -> Outcome:
        self.failure, self.failure_cause = reason, cause
        return Outcome(False, reason, cause)
