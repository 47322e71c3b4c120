"""
The driver node's lifecycle callbacks: rclpy's state machine calls them, the work is elsewhere.

:class:`ManagedDriver` is the rclpy ``LifecycleNode`` the driver node builds on: rclpy keeps the
state machine and serves ``~/change_state``, ``~/get_state`` and the rest as ``ros2 lifecycle``
calls them; each transition callback runs :class:`~friction_drive_axis.nodes.driver.lifecycle.
DriverLifecycle` under the servo loop's lock and turns its outcome into rclpy's return code,
logging a failure at ERROR and asking for ``/diagnostics`` at once (rclpy itself turns an
exception into ERROR without a word). Two rclpy Jazzy traps handled here: a ``~/change_state``
with a transition id the current state does not have raised out of the service callback and
ended the process (now refused: ``success: false`` and an ERROR line), and the exceptions just
mentioned.
"""

import time
from typing import Callable

from friction_drive_axis.errors import BackendError
from friction_drive_axis.nodes.driver.lifecycle import DriverLifecycle, Outcome
from lifecycle_msgs.srv import ChangeState
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn


class ManagedDriver(LifecycleNode):
    """
    A LifecycleNode whose transitions are a :class:`DriverLifecycle`'s.

    The node class provides ``_lock`` (the servo loop's), ``_update_timers()``,
    ``_configured()`` (after a configure that succeeded) and ``_diagnostics_soon()``.
    """

    def _init_managed(self, lifecycle: DriverLifecycle, autostart_enables: bool) -> None:
        """
        Take the transitions' logic; call once, after ``LifecycleNode.__init__``.

        :param autostart_enables: the activation of ``lifecycle.autostart`` enables the output
            (``start_enabled``); an activation asked for later always does.
        """
        self.lifecycle = lifecycle
        self._autostart_enables = autostart_enables
        self._autostarting = False
        service = self._service_change_state
        service.callback = self._refuse_unknown_transitions(service.callback)

    def _autostart(self) -> None:
        """Configure and activate at start; raise the backend's error if it does not open."""
        self._autostarting = True
        try:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise BackendError(self.lifecycle.failure_cause or self.lifecycle.failure)
            self.trigger_activate()
        finally:
            self._autostarting = False

    def _refuse_unknown_transitions(self, change_state: Callable) -> Callable:
        def change_or_refuse(request: ChangeState.Request, response: ChangeState.Response):
            try:
                return change_state(request, response)
            except Exception as err:  # noqa: B902 - rcl's RCLError, before any state changed
                transition = request.transition
                self.get_logger().error(
                    f'lifecycle: transition {transition.id} {transition.label!r} refused in '
                    f'state {self.lifecycle.state}: {err}')
                response.success = False
                return response
        return change_or_refuse

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the backend (unconfigured -> inactive)."""
        result = self._transition('configure', lambda now: self.lifecycle.configure())
        if result == TransitionCallbackReturn.SUCCESS:
            self._configured()
        return result

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the output as ``~/enable true`` does (autostart: only with start_enabled)."""
        enable = self._autostart_enables if self._autostarting else True
        return self._transition('activate', lambda now: self.lifecycle.activate(now, enable))

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Disable the output as ``~/enable false`` does (active -> inactive)."""
        return self._transition('deactivate', self.lifecycle.deactivate)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Close the backend (inactive -> unconfigured)."""
        return self._transition('cleanup', self.lifecycle.cleanup)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Output zero and close the backend (-> finalized)."""
        return self._transition('shutdown', self.lifecycle.shutdown)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Output zero and close the backend (error processing -> unconfigured)."""
        return self._transition('error processing', self.lifecycle.error)

    def _transition(self, name: str, action: Callable[[float], Outcome]
                    ) -> TransitionCallbackReturn:
        """Run one transition under the loop's lock; log and report a failure at ERROR."""
        log = self.get_logger()
        try:
            with self._lock:
                outcome = action(time.monotonic())
                self._update_timers()
        except Exception as err:  # noqa: B902 - rclpy would turn it into ERROR without a word
            self.lifecycle.failure = f'{name} raised {err!r}'
            log.error(f'lifecycle {name}: {self.lifecycle.failure}')
            self._diagnostics_soon()
            return TransitionCallbackReturn.ERROR
        if not outcome.ok:
            log.error(f'lifecycle: {outcome.reason}')
            self._diagnostics_soon()
            return TransitionCallbackReturn.FAILURE
        log.info(f'lifecycle {name}: {self.lifecycle.state}')
        if not self._autostarting:
            self._diagnostics_soon()
        return TransitionCallbackReturn.SUCCESS
