"""
Inspect what ROS 2 processes leave behind: Fast DDS files in ``/dev/shm`` and UDP sockets.

Test scaffolding (not installed with the package): clean the shared-memory files that dead
processes left in ``/dev/shm``, and list the UDP sockets a process owns from ``/proc``, to prove
it talks on 127.0.0.1 only.
"""

from collections.abc import Iterable, Sequence
import os
from pathlib import Path
import socket
import struct
import subprocess
from typing import Union

from friction_drive_axis.cli.processes import find_executable, PathLike

SHM_DIR = Path('/dev/shm')
SHM_PREFIX = 'fastrtps_'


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
