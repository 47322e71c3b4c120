"""
``~/estop`` served while the driver's executor is blocked in a backend wait.

In lockstep the executor thread runs the whole tick inside the ``joint_command`` callback,
including the backend's wait for the period's feedback (up to ``can.feedback_timeout_s``; a
starved simulated module gets more). An ``~/estop`` called meanwhile would sit in the executor's
queue until the wait ends. A real drive wants its stop served at once, so the backend cuts the
wait into slices (:data:`~friction_drive_axis.hardware.backend.WAIT_SLICE_S`) and calls its
``wait_hook`` between them; :class:`EstopDuringWait` is that hook: it takes a pending request
from the service itself, as the executor would (``service_take_request``, ``send_response``),
runs the estop (the thread already holds the loop's lock) and answers. The wait then ends; the
executor later finds no request left to take.
"""

from typing import Callable

from std_srvs.srv import Trigger

#: serves one estop request (the loop's lock already held): (request, response) -> response
ServeEstop = Callable[[Trigger.Request, Trigger.Response], Trigger.Response]


class EstopDuringWait:
    """
    The backend's ``wait_hook``: serve a pending ``~/estop`` request; True when one was.

    :param service: the node's ``~/estop`` service.
    :param serve: the estop itself, without taking the loop's lock.
    """

    def __init__(self, service, serve: ServeEstop) -> None:
        self.service = service
        self._serve = serve
        #: estops served during a wait
        self.served = 0

    def __call__(self) -> bool:
        """Serve one pending estop request, if there is one; True when it was served."""
        srv = self.service
        with srv.handle:
            taken = srv.handle.service_take_request(srv.srv_type.Request)
        request, header = taken if taken is not None else (None, None)
        if header is None:
            return False
        srv.send_response(self._serve(request, srv.srv_type.Response()), header)
        self.served += 1
        return True
