"""
Start the axis nodes as separate processes, copy their output, stop them together.

The engine of ``bringup`` (and of its ``--campaign``): :func:`bring_up` starts ``driver``,
``controller``, ``step_sequencer`` and ``recorder`` (or, with ``--compose``, ``axis_container``
hosting the first three, and ``recorder``) with ``--ros-args --params-file FILE
[--params-file OVERLAY ...] -r __ns:=NAMESPACE`` (every node gets every file, in order: later
files win, as rcl applies them), prints each process's output lines prefixed with its name
(and keeps them in
``DIR/<name>.log``), and stops all of them (SIGINT, then SIGKILL after the grace time, by PID)
on Ctrl-C / SIGTERM or as soon as one of them exits. It takes an optional *job*, a function run
in a worker thread once the processes are started; its return value is the exit code, and the
processes are stopped when it returns.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from typing import Any, Callable, Dict, List, Optional, Sequence, TextIO, Tuple

from friction_drive_axis.cli import processes
from friction_drive_axis.cli.common import (EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_OK, fail,
                                            load_config, params_paths)
from friction_drive_axis.errors import AxisError
from friction_drive_axis.interface import COMPOSED, CONTAINER, NODES

PROG = 'bringup'
#: (label, executable) of the processes, in start order
#: how often output is copied and the children are checked [s]
POLL_S = 0.05
#: how long a job gets to return once stop is set [s]
JOB_JOIN_S = 30.0

#: width of the widest label, for aligned output
_LABEL_WIDTH = max(len(name) for name in [n.label for n in NODES] + [PROG])

Job = Callable[['ProcessGroup', threading.Event], int]


@dataclass
class Child:
    """One started process, its output file and how much of it was printed."""

    name: str
    proc: subprocess.Popen
    log_path: Path
    offset: int = 0
    partial: bytes = b''


@dataclass
class ProcessGroup:
    """
    Processes started from one parameters file, their output prefixed, stopped together.

    :param env: the environment of every process (see :func:`make_env`).
    :param params_file: the ROS parameters file every process is given.
    :param overlays: further parameters files every process is given after it (later win).
    :param namespace: absolute namespace of the nodes, e.g. ``/axis``.
    :param log_dir: where each process's output file goes.
    :param out: where the prefixed output lines are printed.
    :param grace_s: time between SIGINT and SIGKILL when stopping.
    """

    env: Dict[str, str]
    params_file: Path
    namespace: str
    log_dir: Path
    out: TextIO = sys.stdout
    grace_s: float = 5.0
    children: List[Child] = field(default_factory=list)
    overlays: Sequence[Path] = ()

    def say(self, name: str, line: str) -> None:
        """Print one line prefixed with ``[name]``."""
        self.out.write(f'[{name}]'.ljust(_LABEL_WIDTH + 3) + line + '\n')
        self.out.flush()

    def start(self, name: str, executable: str, ros_args: Sequence[str] = ()) -> Child:
        """Start one executable with the parameters file and the namespace."""
        log_path = self.log_dir / f'{name}.log'
        files = [arg for path in self.overlays for arg in ('--params-file', str(path))]
        proc = processes.spawn(executable, self.env, params_file=self.params_file,
                               namespace=self.namespace, ros_args=[*files, *ros_args],
                               log_path=log_path, own_group=True)
        child = Child(name, proc, log_path)
        self.children.append(child)
        self.say(PROG, f'{name}: {executable} started, pid {proc.pid}, output {log_path}')
        return child

    def pump(self, final: bool = False) -> None:
        """Print the output lines the children wrote since the last call."""
        for child in self.children:
            try:
                with open(child.log_path, 'rb') as stream:
                    stream.seek(child.offset)
                    data = stream.read()
            except FileNotFoundError:
                continue
            child.offset += len(data)
            lines = (child.partial + data).split(b'\n')
            child.partial = lines.pop()
            if final and child.partial:
                lines.append(child.partial)
                child.partial = b''
            for line in lines:
                self.say(child.name, line.decode('utf-8', errors='replace').rstrip('\r'))

    def first_exit(self) -> Optional[Tuple[str, int]]:
        """Return ``(name, exit code)`` of a child that has exited, or None."""
        for child in self.children:
            code = child.proc.poll()
            if code is not None:
                return child.name, code
        return None

    def watch(self, stop: threading.Event, poll_s: float = POLL_S) -> Optional[Tuple[str, int]]:
        """
        Copy output until ``stop`` is set or a child exits.

        :returns: ``(name, exit code)`` of the child that exited, None when stopped.
        """
        while not stop.wait(poll_s):
            self.pump()
            dead = self.first_exit()
            if dead is not None:
                self.pump(final=True)
                return dead
        return None

    def stop(self) -> Dict[str, int]:
        """Stop every child (SIGINT, SIGKILL after the grace period); return the exit codes."""
        running = [c.name for c in self.children if c.proc.poll() is None]
        if running:
            self.say(PROG, f'stopping {", ".join(running)}')
        exits = processes.stop_all([c.proc for c in self.children], self.grace_s)
        self.pump(final=True)
        result = {c.name: e.code for c, e in zip(self.children, exits)}
        unusual = [f'{c.name} {processes.describe_exit(e.code, e, self.grace_s)}'
                   for c, e in zip(self.children, exits) if e.code != 0 or e.killed]
        self.say(PROG, 'exit codes: ' + ', '.join(f'{n} {c}' for n, c in result.items())
                 + (f' ({"; ".join(unusual)})' if unusual else ''))
        return result


def make_env(localhost: bool, domain_id: Optional[int], log_dir: Path,
             base: Optional[Dict[str, str]] = None) -> Dict[str, str]:
    """
    Return the environment of the processes.

    :param localhost: apply the loopback-only profile (:func:`processes.ros_env`); otherwise the
        environment's discovery settings are kept.
    :param domain_id: ``ROS_DOMAIN_ID``; None keeps the environment's (default 0).
    """
    base = dict(os.environ if base is None else base)
    if domain_id is None:
        domain_id = int(base.get('ROS_DOMAIN_ID') or 0)
    if localhost:
        return processes.ros_env(domain_id, log_dir, base)
    env = dict(base)
    env.update({'ROS_DOMAIN_ID': str(domain_id), 'ROS_LOG_DIR': str(log_dir),
                'PYTHONUNBUFFERED': '1'})
    prefixes = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        env['AMENT_PREFIX_PATH'] = os.pathsep.join([sys.prefix] + prefixes)
    return env


def node_list(args: Any) -> List[Tuple[str, str]]:
    """Return the (label, executable) pairs to start (``--compose``: the container first)."""
    skip = {'sequencer'} if args.no_sequencer else set()
    skip |= set() if args.record else {'recorder'}
    entries = [(n.label, n.executable) for n in NODES if n.label not in skip]
    if getattr(args, 'compose', False):
        entries = [(CONTAINER.label, CONTAINER.executable)] + [
            e for e in entries if e[0] not in COMPOSED]
    return entries


def node_ros_args(args: Any, label: str) -> List[str]:
    """Return the extra ROS arguments of one process (the container without the sequencer)."""
    if label == CONTAINER.label and args.no_sequencer:
        return ['-p', f'{CONTAINER.node}:sequencer:=false']
    return []


def bring_up(args: Any, job: Optional[Job] = None,
             out: TextIO = sys.stdout) -> int:
    """
    Start the processes, then wait for a stop signal, a dead child, or ``job`` to return.

    :param job: run in a worker thread with ``(group, stop)`` once all are started; its return
        value is the exit code; it should return soon after ``stop`` is set.
    :returns: 0 after Ctrl-C / SIGTERM, 1 when a child exited on its own, else the job's code;
        2 for a usage error (nothing started).
    """
    try:
        files = params_paths(args.params)
        load_config(files)  # a clear error now rather than three failing nodes
    except (AxisError, OSError) as err:
        return fail(PROG, f'cannot use the parameters file: {err}')
    params, overlays = files[0], files[1:]
    if not args.namespace.startswith('/'):
        return fail(PROG, f'--namespace must be absolute (start with "/"), got '
                    f'{args.namespace!r}')
    domain_id = args.domain_id
    if domain_id is None:
        try:
            domain_id = int(os.environ.get('ROS_DOMAIN_ID') or 0)
        except ValueError:
            return fail(PROG, f'ROS_DOMAIN_ID must be an integer, got '
                        f'{os.environ["ROS_DOMAIN_ID"]!r}')
    source = '--domain-id' if args.domain_id is not None else 'ROS_DOMAIN_ID'
    if not 0 <= domain_id <= processes.DOMAIN_ID_MAX:
        return fail(PROG, f'{source} must be in 0..{processes.DOMAIN_ID_MAX}, got {domain_id}')
    if domain_id > processes.DOMAIN_ID_SAFE_MAX:
        out.write(f'[{PROG}] warning: {source} {domain_id} is above '
                  f'{processes.DOMAIN_ID_SAFE_MAX}: its ports can collide with the Linux '
                  'ephemeral ports (32768-60999), which makes discovery fail at random\n')
    nodes = node_list(args)
    for _, executable in nodes:
        try:
            processes.find_executable(executable)
        except FileNotFoundError:
            return fail(PROG, f'the {executable!r} executable is not installed (make venv)')
    temporary = args.log_dir is None
    log_dir = Path(tempfile.mkdtemp(prefix='bringup-') if temporary else args.log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    env = make_env(args.localhost, domain_id, log_dir)

    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    group = ProcessGroup(env, params, args.namespace, log_dir, out, args.grace,
                         overlays=overlays)
    group.say(PROG, f'{" + ".join(str(f) for f in files)} in {args.namespace}, ROS_DOMAIN_ID '
              f'{env["ROS_DOMAIN_ID"]}' + (', loopback only' if args.localhost else ''))
    code = EXIT_OK
    try:
        for name, executable in nodes:
            group.start(name, executable, node_ros_args(args, name))
        result: List[int] = []
        worker = None
        if job is not None:
            def run_job() -> None:
                try:
                    result.append(job(group, stop))
                finally:
                    stop.set()
            worker = threading.Thread(target=run_job, name='job', daemon=True)
            worker.start()
        dead = group.watch(stop)
        if dead is not None:
            reason = ('' if dead[1] >= 0 else f' ({processes.describe_exit(dead[1])})')
            group.say(PROG, f'{dead[0]} exited with code {dead[1]}: stopping the others{reason}')
            code = EXIT_FAILURE
            stop.set()
        if worker is not None:
            worker.join(timeout=JOB_JOIN_S)
            if dead is None:
                code = result[0] if result else EXIT_FAILURE
    finally:
        group.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if temporary and code in (EXIT_OK, EXIT_INTERRUPTED):
        shutil.rmtree(log_dir, ignore_errors=True)
    elif temporary:
        group.say(PROG, f'output kept in {log_dir}')
    return code
