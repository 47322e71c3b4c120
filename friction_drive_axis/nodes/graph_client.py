"""
A small rclpy client of the axis graph: wait for discovery, call services, set parameters.

It does what ``ros2 service call`` and ``ros2 param set`` do, from Python: the campaign of
``bringup --campaign`` drives the nodes with it, and the tests use it as their in-test node. It
lives in its own ``Context`` (so it never disturbs another node in the process) and spins with
``spin_once`` in a loop -- repeated ``spin_until_future_complete`` slows down call after call
with these wheels.
"""

import time
from typing import Any, Callable, Mapping, Sequence

from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.signals import SignalHandlerOptions

DEFAULT_TIMEOUT_S = 30.0


class GraphClient:
    """An rclpy node in its own context on a given ROS domain."""

    def __init__(self, domain_id: int, name: str = 'graph_client') -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients = {}

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Spin (``spin_once`` in a loop) until ``predicate()`` is true; False on timeout."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(0.05, remaining))
        return True

    def _wait(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
        if not self.spin_until(predicate, timeout_s):
            raise TimeoutError(f'Timed out after {timeout_s} s waiting for {what}.')

    def wait_for_publishers(self, topic: str, count: int = 1,
                            timeout_s: float = DEFAULT_TIMEOUT_S) -> int:
        """Wait until ``topic`` has at least ``count`` publishers; return the count."""
        self._wait(lambda: self.node.count_publishers(topic) >= count, timeout_s,
                   f'{count} publisher(s) on {topic}')
        return self.node.count_publishers(topic)

    def wait_for_subscribers(self, topic: str, count: int = 1,
                             timeout_s: float = DEFAULT_TIMEOUT_S) -> int:
        """Wait until ``topic`` has at least ``count`` subscribers; return the count."""
        self._wait(lambda: self.node.count_subscribers(topic) >= count, timeout_s,
                   f'{count} subscriber(s) on {topic}')
        return self.node.count_subscribers(topic)

    def _client(self, srv_type: Any, name: str) -> Any:
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, name)
        return self._clients[key]

    def wait_for_service(self, srv_type: Any, name: str,
                         timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        """Wait until a server for service ``name`` is discovered."""
        client = self._client(srv_type, name)
        self._wait(client.service_is_ready, timeout_s, f'service {name}')

    def call_service(self, srv_type: Any, name: str, request: Any,
                     timeout_s: float = DEFAULT_TIMEOUT_S) -> Any:
        """Wait for service ``name``, call it and return the response (spinning with spin_once)."""
        deadline = time.monotonic() + timeout_s
        self.wait_for_service(srv_type, name, timeout_s)
        client = self._client(srv_type, name)
        future = client.call_async(request)
        if not self.spin_until(future.done, deadline - time.monotonic()):
            client.remove_pending_request(future)
            raise TimeoutError(f'Timed out after {timeout_s} s waiting for the reply of {name}.')
        return future.result()

    def set_parameters(self, node_name: str, values: Mapping[str, Any],
                       timeout_s: float = DEFAULT_TIMEOUT_S) -> list:
        """Set parameters of node ``node_name`` through its SetParameters service."""
        request = SetParameters.Request(parameters=[
            Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
        service = f'{node_name.rstrip("/")}/set_parameters'
        return list(self.call_service(SetParameters, service, request, timeout_s).results)

    def get_parameters(self, node_name: str, names: Sequence[str],
                       timeout_s: float = DEFAULT_TIMEOUT_S) -> dict:
        """
        Get parameters of node ``node_name`` through its GetParameters service.

        :raises KeyError: when the node has not declared one of them (rclpy then answers with
            no values at all).
        """
        service = f'{node_name.rstrip("/")}/get_parameters'
        response = self.call_service(GetParameters, service,
                                     GetParameters.Request(names=list(names)), timeout_s)
        if len(response.values) != len(names):
            raise KeyError(f'{node_name} has not declared all of {list(names)}.')
        return {name: parameter_value_to_python(value)
                for name, value in zip(names, response.values)}

    def subscribe(self, msg_type: Any, topic: str, depth: int = 100) -> list:
        """Subscribe to ``topic``; return the list that the received messages are appended to."""
        received = []
        self.node.create_subscription(msg_type, topic, received.append, depth)
        return received

    def wait_for_messages(self, received: list, count: int,
                          timeout_s: float = DEFAULT_TIMEOUT_S) -> list:
        """Spin until ``received`` (from :meth:`subscribe`) holds ``count`` messages."""
        self._wait(lambda: len(received) >= count, timeout_s, f'{count} message(s)')
        return received

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
