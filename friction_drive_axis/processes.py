"""
Start, stop and inspect ROS 2 node processes without importing rclpy.

Used by the test harness and by the ``bringup`` tool: build an environment that keeps DDS on the
loopback interface, spawn an executable with a parameters file, stop it by PID (SIGINT, then
SIGKILL), clean the Fast DDS shared-memory files dead processes left in ``/dev/shm``, and list the
UDP sockets a process owns (to prove it talks on 127.0.0.1 only).
"""

from collections.abc import Iterable, Mapping, Sequence
import os
from pathlib import Path
import shutil
import signal
import socket
import struct
import subprocess
import sys
import sysconfig
import time
from typing import Optional, Union

from friction_drive_axis.share import executables_dir, loopback_profile_path

PathLike = Union[str, os.PathLike]

RMW_IMPLEMENTATION = 'rmw_fastrtps_cpp'
SHM_DIR = Path('/dev/shm')
SHM_PREFIX = 'fastrtps_'

# Variables that would override or widen the discovery set up by the loopback profile.
_DISCOVERY_OVERRIDES = (
    'ROS_LOCALHOST_ONLY', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
    'ROS_DISCOVERY_SERVER', 'FASTDDS_DEFAULT_PROFILES_FILE', 'FASTDDS_BUILTIN_TRANSPORTS',
)


def ros_env(domain_id: int, log_dir: PathLike, base: Optional[Mapping[str, str]] = None,
            profile: Optional[PathLike] = None) -> dict[str, str]:
    """
    Return an environment for ROS processes that keeps DDS on the loopback interface.

    :param domain_id: ``ROS_DOMAIN_ID``, 0..101.
    :param log_dir: ``ROS_LOG_DIR`` (created if missing), so nothing writes to ``~/.ros/log``.
    :param base: environment to start from; ``os.environ`` when ``None``.
    :param profile: Fast DDS XML profile; the shipped loopback profile when ``None``.
    """
    if not 0 <= domain_id <= 101:
        raise ValueError(f'ROS_DOMAIN_ID must be in 0..101, got {domain_id}.')
    env = dict(os.environ if base is None else base)
    for name in _DISCOVERY_OVERRIDES:
        env.pop(name, None)
    Path(log_dir).mkdir(parents=True, exist_ok=True)
    prefixes = [sys.prefix] + [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                               if p and p != sys.prefix]
    env.update({
        'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile or loopback_profile_path()),
        'ROS_DOMAIN_ID': str(domain_id),
        'ROS_LOG_DIR': str(log_dir),
        'AMENT_PREFIX_PATH': os.pathsep.join(prefixes),
        'RMW_IMPLEMENTATION': RMW_IMPLEMENTATION,
        'PYTHONUNBUFFERED': '1',
    })
    return env


def find_executable(name: str) -> str:
    """
    Return the path of an executable of this package, or of any other program.

    Looked up, in order: ``<prefix>/lib/friction_drive_axis`` from the ament index (where
    colcon installs the executables, as ``ros2 run`` finds them), this Python's scripts
    directory (a venv's ``bin/``), then ``PATH``.

    :raises FileNotFoundError: when it is in none of them.
    """
    dirs = [d for d in (executables_dir(), Path(sysconfig.get_path('scripts'))) if d]
    for directory in dirs:
        candidate = directory / name
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return str(candidate)
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f'No executable {name!r} in '
                                f'{", ".join(str(d) for d in dirs)} or on PATH.')
    return found


def ros_command(command: Union[str, Sequence[str]], params_file: Optional[PathLike] = None,
                namespace: Optional[str] = None, ros_args: Sequence[str] = ()) -> list[str]:
    """
    Return the argv that runs ``command`` with ``--ros-args --params-file FILE -r __ns:=NS``.

    :param command: an executable name (looked up with :func:`find_executable`) or a full argv.
    :param namespace: absolute namespace such as ``'/axis_a'``, or ``None``.
    :param ros_args: further arguments after ``--ros-args`` (remappings, ``-p name:=value``).
    """
    argv = [find_executable(command)] if isinstance(command, str) else list(command)
    extra = []
    if params_file is not None:
        extra += ['--params-file', str(params_file)]
    if namespace:
        extra += ['-r', f'__ns:={namespace}']
    extra += list(ros_args)
    return argv + (['--ros-args'] + extra if extra else [])


def spawn(command: Union[str, Sequence[str]], env: Mapping[str, str],
          params_file: Optional[PathLike] = None, namespace: Optional[str] = None,
          ros_args: Sequence[str] = (), log_path: Optional[PathLike] = None,
          cwd: Optional[PathLike] = None) -> subprocess.Popen:
    """
    Start a ROS executable in its own process (see :func:`ros_command` for the arguments).

    :param env: the process environment, normally from :func:`ros_env`.
    :param log_path: file that receives stdout and stderr; inherited from this process if ``None``.
    """
    argv = ros_command(command, params_file, namespace, ros_args)
    if log_path is None:
        return subprocess.Popen(argv, env=dict(env), cwd=cwd, stdin=subprocess.DEVNULL)
    with open(log_path, 'ab') as log:
        return subprocess.Popen(argv, env=dict(env), cwd=cwd, stdin=subprocess.DEVNULL,
                                stdout=log, stderr=subprocess.STDOUT)


def stop(procs: Iterable[subprocess.Popen], grace_s: float = 5.0) -> list[int]:
    """
    Stop processes by PID: SIGINT to all, then SIGKILL to those still alive after ``grace_s``.

    :returns: the return codes, in order (``-9`` for a process that had to be killed).
    """
    procs = list(procs)
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace_s
    for proc in procs:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return [proc.returncode for proc in procs]


def domain_ports(domain_id: int) -> range:
    """Return the UDP/SHM port range Fast DDS uses for ``domain_id`` (7400 + 250 d, 250 ports)."""
    return range(7400 + 250 * domain_id, 7400 + 250 * (domain_id + 1))


def domain_port_files(domain_id: int) -> set[Path]:
    """Return the ``/dev/shm`` names of the Fast DDS ports of ``domain_id``."""
    return {SHM_DIR / f'{SHM_PREFIX}port{port}' for port in domain_ports(domain_id)}


def clean_shm(timeout_s: float = 30.0) -> bool:
    """
    Remove the Fast DDS files of dead processes from ``/dev/shm`` with ``fastdds shm clean``.

    It removes the segments and ports whose lock file no live process holds, so it never
    touches what a running process uses. See also :func:`remove_orphan_ports`.

    :returns: ``False`` when the ``fastdds`` tool is not installed, else ``True``.
    :raises subprocess.CalledProcessError: when the tool fails.
    """
    try:
        tool = find_executable('fastdds')
    except FileNotFoundError:
        return False
    subprocess.run([tool, 'shm', 'clean'], check=True, timeout=timeout_s,
                   stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    return True


def remove_orphan_ports(ports: Iterable[Path]) -> list[Path]:
    """
    Remove the Fast DDS port files among ``ports`` that have lost their lock file.

    ``fastdds shm clean`` misses them: after a peer was SIGKILLed, a survivor that closes its
    port removes the port's lock file but not the port (the dead peer still counts as a user).
    A later process that reuses the port number inherits the stale count. Pass only ports of
    processes that are gone, e.g. a leased domain's (:func:`domain_port_files`) or those a
    finished set of processes owned (:func:`shm_owned`).

    :returns: the files removed (port and its ``sem.*_mutex``).
    """
    removed = []
    for segment in ports:
        if not segment.name.startswith(f'{SHM_PREFIX}port') or not segment.exists() or any(
                (SHM_DIR / f'{segment.name}{suffix}').exists() for suffix in ('_el', '_sl')):
            continue
        for path in (segment, SHM_DIR / f'sem.{segment.name}_mutex'):
            try:
                path.unlink()
                removed.append(path)
            except FileNotFoundError:
                pass
    return removed


def shm_locks() -> dict[Path, set[int]]:
    """
    Map each Fast DDS segment and port in ``/dev/shm`` that has a lock file to its holders' PIDs.

    Fast DDS keeps an ``_el`` (or ``_sl``) lock file beside each segment and port, locked while
    the owner lives; the holders are read from ``/proc/locks``. An empty set means a zombie.
    """
    by_inode = {}
    for lock in SHM_DIR.glob(f'{SHM_PREFIX}*'):
        if lock.name.endswith(('_el', '_sl')):
            try:
                stat = lock.stat()
            except FileNotFoundError:
                continue
            by_inode[(stat.st_dev, stat.st_ino)] = lock.with_name(lock.name[:-3])
    holders = {path: set() for path in by_inode.values()}
    with open('/proc/locks', encoding='ascii') as locks:
        for line in locks:  # '1: FLOCK  ADVISORY  WRITE 5086 00:1c:16 0 EOF' ('1: ->' if blocked)
            fields = line.replace('->', ' ').split()
            major, minor, inode = fields[5].split(':')
            key = (os.makedev(int(major, 16), int(minor, 16)), int(inode))
            if key in by_inode:
                holders[by_inode[key]].add(int(fields[4]))
    return holders


def shm_owned(pid: int) -> set[Path]:
    """Return the Fast DDS segments and ports in ``/dev/shm`` that live process ``pid`` owns."""
    return {path for path, pids in shm_locks().items() if pid in pids}


def socket_inodes(pid: Union[int, str] = 'self') -> set[int]:
    """Return the inodes of the sockets open in process ``pid`` (from ``/proc/PID/fd``)."""
    inodes = set()
    fd_dir = Path(f'/proc/{pid}/fd')
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:  # closed meanwhile
            continue
        if target.startswith('socket:['):
            inodes.add(int(target[len('socket:['):-1]))
    return inodes


def decode_proc_net_address(hex_address: str) -> tuple[str, int]:
    """
    Decode a ``/proc/net/udp{,6}`` address such as ``'0100007F:1CEB'`` to ``('127.0.0.1', 7403)``.

    The kernel prints the address as 32-bit words in host byte order and the port in hex.
    """
    hex_ip, hex_port = hex_address.split(':')
    packed = b''.join(struct.pack('=I', int(hex_ip[i:i + 8], 16))
                      for i in range(0, len(hex_ip), 8))
    family = socket.AF_INET if len(packed) == 4 else socket.AF_INET6
    return socket.inet_ntop(family, packed), int(hex_port, 16)


def udp_table(path: PathLike) -> dict[int, tuple[str, int]]:
    """Parse ``/proc/net/udp`` or ``/proc/net/udp6``: socket inode -> (local address, port)."""
    table = {}
    with open(path, encoding='ascii') as lines:
        next(lines)  # header
        for line in lines:
            fields = line.split()
            table[int(fields[9])] = decode_proc_net_address(fields[1])
    return table


def udp_sockets(pid: Union[int, str] = 'self') -> list[tuple[str, int]]:
    """Return (local address, port) of each UDP socket (IPv4 and IPv6) process ``pid`` owns."""
    inodes = socket_inodes(pid)
    table = {}
    for path in ('/proc/net/udp', '/proc/net/udp6'):
        if os.path.exists(path):
            table.update(udp_table(path))
    return sorted(table[inode] for inode in inodes if inode in table)


def off_loopback(sockets: Iterable[tuple[str, int]],
                 allowed: Sequence[str] = ('127.0.0.1',)) -> list[tuple[str, int]]:
    """Return the sockets whose local address is not one of ``allowed`` (e.g. ``0.0.0.0``)."""
    return [entry for entry in sockets if entry[0] not in allowed]
