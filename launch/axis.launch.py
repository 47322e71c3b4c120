"""
Launch the axis nodes: ``ros2 launch friction_drive_axis axis.launch.py``.

Arguments: ``params_file`` (default: the shipped ``config/axis_sim.yaml``), ``namespace``
(default ``/axis``), ``nodes`` (comma-separated labels, default all: driver, controller,
sequencer, recorder) and ``use_sim_time`` (default false; given to every node but the driver,
which is the clock in lockstep). The nodes come from ``friction_drive_axis.interface.NODES``,
the table ``bringup`` starts them from, so the two cannot drift apart.
"""

import os

from ament_index_python.packages import get_package_share_directory
from friction_drive_axis.interface import DEFAULT_NAMESPACE, DRIVER_NODE, NODES
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'friction_drive_axis'


def _nodes(context):
    """Return a Node action per selected entry of the table."""
    params = LaunchConfiguration('params_file').perform(context)
    namespace = LaunchConfiguration('namespace').perform(context)
    wanted = {label.strip() for label in LaunchConfiguration('nodes').perform(context).split(',')}
    unknown = wanted - {n.label for n in NODES}
    if unknown:
        raise RuntimeError(f'unknown node labels {sorted(unknown)}; known: '
                           f'{", ".join(n.label for n in NODES)}')
    sim_time = LaunchConfiguration('use_sim_time').perform(context).lower() == 'true'
    return [Node(package=PACKAGE, executable=n.executable, name=n.node, namespace=namespace,
                 parameters=[params] + ([{'use_sim_time': True}]
                                        if sim_time and n.node != DRIVER_NODE else []),
                 output='screen')
            for n in NODES if n.label in wanted]


def generate_launch_description() -> LaunchDescription:
    """Declare the arguments; the nodes are built from them at launch time."""
    default_params = os.path.join(get_package_share_directory(PACKAGE), 'config', 'axis_sim.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 parameters file of the axis'),
        DeclareLaunchArgument('namespace', default_value=DEFAULT_NAMESPACE,
                              description='namespace of the nodes'),
        DeclareLaunchArgument('nodes', default_value=','.join(n.label for n in NODES),
                              description='comma-separated labels of the nodes to start'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='use /clock (all nodes but the driver)'),
        OpaqueFunction(function=_nodes),
    ])
