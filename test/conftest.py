"""
Shared pytest set-up: DDS stays on 127.0.0.1 for everything in the test session.

Fast DDS reads its profile when the first participant is created, so replacing the environment
here, at import (before any test module calls rclpy.init), puts every in-test node on the
loopback profile, a leased domain id and a temporary ROS_LOG_DIR. Spawned processes get the same
from ``processes.ros_env`` with a domain id of their own test.
"""

import atexit
import os
import shutil
import tempfile

from friction_drive_axis.cli.processes import ros_env
import pytest
from ros_harness import lease_domain_id, RosGraph

SESSION_DOMAIN_ID, _session_lease = lease_domain_id()
_session_log_dir = tempfile.mkdtemp(prefix='friction_drive_axis_ros_log_')
atexit.register(shutil.rmtree, _session_log_dir, True)
_environ = ros_env(SESSION_DOMAIN_ID, _session_log_dir)
os.environ.clear()
os.environ.update(_environ)


@pytest.fixture
def ros_graph(tmp_path):
    """Yield a RosGraph on a leased domain; after the test it stops all and cleans /dev/shm."""
    with RosGraph(tmp_path) as graph:
        yield graph
