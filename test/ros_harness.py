"""
Test harness for nodes in separate processes, all on the loopback-only Fast DDS profile.

``RosGraph`` leases a ``ROS_DOMAIN_ID`` no other test run on this machine holds, gives its
processes a temporary ``ROS_LOG_DIR``, writes parameter files, spawns executables and, on
``close()``, stops them (SIGINT, then SIGKILL by PID) and cleans the Fast DDS files they left in
``/dev/shm``. ``RosClient`` is an in-test rclpy node in its own ``Context`` on the same domain
that waits for discovery by matching, calls services and sets parameters as ``ros2 service call``
and ``ros2 param set`` do.
"""

from collections.abc import Callable, Mapping, Sequence
import fcntl
import itertools
import os
from pathlib import Path
import subprocess
import tempfile
import time
from typing import Any, Optional, Union

from friction_drive_axis import processes
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.signals import SignalHandlerOptions
import yaml

DOMAIN_IDS = range(1, 102)  # 0 is everyone's default; above 101 ports clash on Linux
LOCK_DIR = Path(tempfile.gettempdir()) / 'friction_drive_axis_domain_locks'
DEFAULT_TIMEOUT_S = 30.0  # discovery takes 0.25-3 s; a loaded CI machine gets headroom

_lease_counter = itertools.count()


def lease_domain_id() -> tuple[int, int]:
    """
    Lease a ROS domain id that no other process on this machine holds.

    Each id has a lock file; an exclusive ``flock`` on it is the lease, released by closing the
    returned descriptor or by the process's death (so no stale leases). The search starts at an
    offset from the PID and a counter, so concurrent runs and consecutive tests spread out.

    :returns: (domain id, descriptor of the held lock file).
    """
    LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() * 7 + next(_lease_counter)
    for step in range(len(DOMAIN_IDS)):
        domain_id = DOMAIN_IDS[(start + step) % len(DOMAIN_IDS)]
        try:
            fd = os.open(LOCK_DIR / f'{domain_id}.lock', os.O_CREAT | os.O_RDWR, 0o666)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return domain_id, fd
    raise RuntimeError(f'All ROS domain ids {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} are leased.')


def write_params_file(path: Path, params: Mapping[str, Any], node_name: str = '/**') -> Path:
    """Write ``params`` as a ROS parameters YAML file for ``node_name`` (default: every node)."""
    path.write_text(yaml.safe_dump({node_name: {'ros__parameters': dict(params)}}),
                    encoding='utf-8')
    return path


class RosClient:
    """An rclpy node inside the test process, in its own context on the graph's domain."""

    def __init__(self, domain_id: int, name: str = 'harness_client') -> None:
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
                       timeout_s: float = DEFAULT_TIMEOUT_S) -> list[SetParametersResult]:
        """Set parameters of node ``node_name`` through its SetParameters service."""
        request = SetParameters.Request(parameters=[
            Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
        service = f'{node_name.rstrip("/")}/set_parameters'
        return list(self.call_service(SetParameters, service, request, timeout_s).results)

    def get_parameters(self, node_name: str, names: Sequence[str],
                       timeout_s: float = DEFAULT_TIMEOUT_S) -> dict[str, Any]:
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


class RosGraph:
    """Processes and in-test clients on one leased domain; use as a context manager."""

    def __init__(self, work_dir: Path, grace_s: float = 5.0) -> None:
        self.work_dir = Path(work_dir)
        self.grace_s = grace_s
        self.domain_id, self._lease_fd = lease_domain_id()
        # Ports an earlier, killed run left on this domain would hand their stale state on.
        processes.remove_orphan_ports(processes.domain_port_files(self.domain_id))
        self.log_dir = self.work_dir / 'ros_log'
        self.env = processes.ros_env(self.domain_id, self.log_dir)
        self.procs: list[subprocess.Popen] = []
        self._logs: dict[int, Path] = {}
        self._clients: list[RosClient] = []
        self._serial = itertools.count()  # names files in work_dir

    def __enter__(self) -> 'RosGraph':
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def params_file(self, params: Mapping[str, Any], node_name: str = '/**') -> Path:
        """Write a parameters file in the work directory and return its path."""
        return write_params_file(self.work_dir / f'params_{next(self._serial)}.yaml', params,
                                 node_name)

    def spawn(self, command: Union[str, Sequence[str]],
              params: Union[None, Path, Mapping[str, Any]] = None,
              namespace: Optional[str] = None, ros_args: Sequence[str] = ()
              ) -> subprocess.Popen:
        """
        Start ``command`` with ``--ros-args --params-file`` on this graph's domain.

        :param params: a parameters file, or a dict written to one for every node.
        """
        if isinstance(params, Mapping):
            params = self.params_file(params)
        log_path = self.work_dir / f'proc_{next(self._serial)}.log'
        proc = processes.spawn(command, self.env, params_file=params, namespace=namespace,
                               ros_args=ros_args, log_path=log_path)
        self.procs.append(proc)
        self._logs[proc.pid] = log_path
        return proc

    def output(self, proc: subprocess.Popen) -> str:
        """Return what ``proc`` printed so far (stdout and stderr)."""
        return self._logs[proc.pid].read_text(encoding='utf-8', errors='replace')

    def client(self, name: str = 'harness_client') -> RosClient:
        """Create an in-test client node on this graph's domain."""
        client = RosClient(self.domain_id, name)
        self._clients.append(client)
        return client

    def stop(self, proc: subprocess.Popen, grace_s: Optional[float] = None) -> int:
        """Stop one process (SIGINT, SIGKILL after the grace period); return its exit code."""
        return processes.stop([proc], self.grace_s if grace_s is None else grace_s)[0]

    def close(self) -> None:
        """Close the clients, stop every process, clean /dev/shm and release the domain id."""
        ports = processes.domain_port_files(self.domain_id)
        try:
            # The ports our processes own now: if a peer gets killed, they lose their lock file.
            for pid in [os.getpid()] + [proc.pid for proc in self.procs if proc.poll() is None]:
                ports |= processes.shm_owned(pid)
            for client in self._clients:
                client.close()
        finally:
            try:
                processes.stop(self.procs, self.grace_s)
                processes.clean_shm()
                processes.remove_orphan_ports(ports)
            finally:
                self._clients.clear()
                if self._lease_fd is not None:
                    os.close(self._lease_fd)
                    self._lease_fd = None
