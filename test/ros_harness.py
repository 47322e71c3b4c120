"""
Test harness for nodes in separate processes, all on the loopback-only Fast DDS profile.

``RosGraph`` leases a ``ROS_DOMAIN_ID`` no other test run on this machine holds, gives its
processes a temporary ``ROS_LOG_DIR``, writes parameter files, spawns executables and, on
``close()``, stops them (SIGINT, then SIGKILL by PID) and cleans the Fast DDS files they left in
``/dev/shm``. ``RosClient`` is an in-test rclpy node in its own ``Context`` on the same domain
that waits for discovery by matching, calls services and sets parameters as ``ros2 service call``
and ``ros2 param set`` do.
"""

from collections.abc import Mapping, Sequence
import fcntl
import itertools
import os
from pathlib import Path
import subprocess
import tempfile
from typing import Any, Optional, Union

from friction_drive_axis.cli import processes
from friction_drive_axis.nodes.graph_client import GraphClient
import process_inspection
import yaml

DOMAIN_IDS = range(1, 102)  # 0 is everyone's default; above 101 ports clash on Linux
LOCK_DIR = Path(tempfile.gettempdir()) / 'friction_drive_axis_domain_locks'

_lease_counter = itertools.count()


def lease_domain_id(ids: range = DOMAIN_IDS) -> tuple[int, int]:
    """
    Lease a ROS domain id that no other process on this machine holds.

    Each id has a lock file; an exclusive ``flock`` on it is the lease, released by closing the
    returned descriptor or by the process's death (so no stale leases). The search starts at an
    offset from the PID and a counter, so concurrent runs and consecutive tests spread out.

    :returns: (domain id, descriptor of the held lock file).
    """
    LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() * 7 + next(_lease_counter)
    for step in range(len(ids)):
        domain_id = ids[(start + step) % len(ids)]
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
    raise RuntimeError(f'All ROS domain ids {ids.start}..{ids.stop - 1} are leased.')


def write_params_file(path: Path, params: Mapping[str, Any], node_name: str = '/**') -> Path:
    """Write ``params`` as a ROS parameters YAML file for ``node_name`` (default: every node)."""
    path.write_text(yaml.safe_dump({node_name: {'ros__parameters': dict(params)}}),
                    encoding='utf-8')
    return path


RosClient = GraphClient  # the harness's name for it


class RosGraph:
    """Processes and in-test clients on one leased domain; use as a context manager."""

    def __init__(self, work_dir: Path, grace_s: float = 5.0) -> None:
        self.work_dir = Path(work_dir)
        self.grace_s = grace_s
        self.domain_id, self._lease_fd = lease_domain_id()
        # Ports an earlier, killed run left on this domain would hand their stale state on.
        process_inspection.remove_orphan_ports(
            process_inspection.domain_port_files(self.domain_id))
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
              namespace: Optional[str] = None, ros_args: Sequence[str] = (),
              own_group: bool = False) -> subprocess.Popen:
        """
        Start ``command`` with ``--ros-args --params-file`` on this graph's domain.

        :param params: a parameters file, or a dict written to one for every node.
        :param own_group: in a process group of its own (a terminal's foreground job).
        """
        if isinstance(params, Mapping):
            params = self.params_file(params)
        log_path = self.work_dir / f'proc_{next(self._serial)}.log'
        proc = processes.spawn(command, self.env, params_file=params, namespace=namespace,
                               ros_args=ros_args, log_path=log_path, own_group=own_group)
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
        ports = process_inspection.domain_port_files(self.domain_id)
        try:
            # The ports our processes own now: if a peer gets killed, they lose their lock file.
            for pid in [os.getpid()] + [proc.pid for proc in self.procs if proc.poll() is None]:
                ports |= process_inspection.shm_owned(pid)
            for client in self._clients:
                client.close()
        finally:
            try:
                processes.stop(self.procs, self.grace_s)
                process_inspection.clean_shm()
                process_inspection.remove_orphan_ports(ports)
            finally:
                self._clients.clear()
                if self._lease_fd is not None:
                    os.close(self._lease_fd)
                    self._lease_fd = None
