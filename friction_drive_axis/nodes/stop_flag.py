"""
A stop asked for by SIGINT or SIGTERM, shared by the entry points and the spinning.

It imports nothing, so the entry points can install :func:`request` as the signal handler before
the node's heavy imports; :mod:`~friction_drive_axis.nodes.spin` reads the same flag, so a stop
that came during start-up ends the node as soon as it can, quietly.
"""

#: non-empty once a stop was asked for
STOP: list = []


def request(*_args: object) -> None:
    """Ask for a stop (a signal handler: ``(signum, frame)`` ignored)."""
    STOP.append(True)
