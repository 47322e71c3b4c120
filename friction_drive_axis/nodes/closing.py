"""
A node that owns a resource (a backend, an open bag) and releases it before it is destroyed.

:func:`~friction_drive_axis.nodes.spin.spin_node` destroys the node on every way out (SIGINT,
SIGTERM, shutdown, an exception), so :meth:`ClosingNode.close` runs on each of them.
"""

from rclpy.node import Node


class ClosingNode(Node):
    """A Node whose :meth:`destroy_node` calls :meth:`close` first."""

    def close(self) -> None:
        """Release what the node owns (a subclass overrides this)."""

    def destroy_node(self) -> None:
        """Call :meth:`close`, then destroy the node, even when closing raised."""
        try:
            self.close()
        finally:
            super().destroy_node()
