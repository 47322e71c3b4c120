"""
Start and stop ROS 2 node processes without importing rclpy.

Used by ``bringup`` (and the test harness): build an environment that keeps DDS on the loopback
interface, find an executable, spawn it with a parameters file, stop it by PID (SIGINT, then
SIGKILL).
"""

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
from typing import Optional, Union

from friction_drive_axis.share import executables_dir, loopback_profile_path

PathLike = Union[str, os.PathLike]

RMW_IMPLEMENTATION = 'rmw_fastrtps_cpp'
#: the largest ROS_DOMAIN_ID ROS 2 allows; above DOMAIN_ID_SAFE_MAX a domain's UDP ports can
#: collide with Linux's ephemeral ports (32768-60999), so it works but may fail at random
DOMAIN_ID_MAX = 232
DOMAIN_ID_SAFE_MAX = 101

# Variables that would override or widen the discovery set up by the loopback profile.
_DISCOVERY_OVERRIDES = (
    'ROS_LOCALHOST_ONLY', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
    'ROS_DISCOVERY_SERVER', 'FASTDDS_DEFAULT_PROFILES_FILE', 'FASTDDS_BUILTIN_TRANSPORTS',
)


def ros_env(domain_id: int, log_dir: PathLike, base: Optional[Mapping[str, str]] = None,
            profile: Optional[PathLike] = None) -> dict[str, str]:
    """
    Return an environment for ROS processes that keeps DDS on the loopback interface.

    :param domain_id: ``ROS_DOMAIN_ID``, 0..232 (see :data:`DOMAIN_ID_MAX`).
    :param log_dir: ``ROS_LOG_DIR`` (created if missing), so nothing writes to ``~/.ros/log``.
    :param base: environment to start from; ``os.environ`` when ``None``.
    :param profile: Fast DDS XML profile; the shipped loopback profile when ``None``.
    """
    if not 0 <= domain_id <= DOMAIN_ID_MAX:
        raise ValueError(f'ROS_DOMAIN_ID must be in 0..{DOMAIN_ID_MAX}, got {domain_id}.')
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
          cwd: Optional[PathLike] = None, own_group: bool = False) -> subprocess.Popen:
    """
    Start a ROS executable in its own process (see :func:`ros_command` for the arguments).

    :param env: the process environment, normally from :func:`ros_env`.
    :param log_path: file that receives stdout and stderr; inherited from this process if ``None``.
    :param own_group: start it in a process group (session) of its own, so a terminal's Ctrl-C
        reaches only the parent, which forwards it once.
    """
    argv = ros_command(command, params_file, namespace, ros_args)
    if log_path is None:
        return subprocess.Popen(argv, env=dict(env), cwd=cwd, stdin=subprocess.DEVNULL,
                                start_new_session=own_group)
    with open(log_path, 'ab') as log:
        return subprocess.Popen(argv, env=dict(env), cwd=cwd, stdin=subprocess.DEVNULL,
                                stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=own_group)


@dataclass(frozen=True)
class Exit:
    """How a process ended: its return code, and what the stopper did to it."""

    code: int
    #: it was still running when the stop began, so it was sent SIGINT
    interrupted: bool
    #: it did not stop within the grace time and was sent SIGKILL
    killed: bool


def stop_all(procs: Iterable[subprocess.Popen], grace_s: float = 5.0) -> list[Exit]:
    """
    Stop processes by PID: SIGINT to all, then SIGKILL to those still alive after ``grace_s``.

    :returns: how each one ended, in order.
    """
    procs = list(procs)
    interrupted = [proc.poll() is None for proc in procs]
    for proc, running in zip(procs, interrupted):
        if running:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace_s
    killed = []
    for proc in procs:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            killed.append(False)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            killed.append(True)
    return [Exit(p.returncode, i, k) for p, i, k in zip(procs, interrupted, killed)]


def stop(procs: Iterable[subprocess.Popen], grace_s: float = 5.0) -> list[int]:
    """Stop processes as :func:`stop_all` does; return their return codes, in order."""
    return [e.code for e in stop_all(procs, grace_s)]


def describe_exit(code: int, by_stopper: Optional[Exit] = None, grace_s: float = 0.0) -> str:
    """
    Return how a process ended, in words, telling its own end from what its stopper did.

    :param code: the return code (negative: the signal that ended it).
    :param by_stopper: what :func:`stop_all` did to it (None: it ended on its own).
    """
    if by_stopper is not None and by_stopper.killed:
        return f'killed with SIGKILL after {grace_s:g} s (it did not stop on SIGINT)'
    if code < 0:
        name = signal.Signals(-code).name if -code in signal.valid_signals() else str(-code)
        sent = by_stopper is not None and by_stopper.interrupted and -code == signal.SIGINT
        return f'ended by {name}' + ('' if sent else ', which it was not sent by its parent')
    if by_stopper is not None and by_stopper.interrupted:
        return f'stopped on SIGINT with code {code}'
    return f'exited with code {code}'
