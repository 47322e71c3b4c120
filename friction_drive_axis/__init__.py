"""
Drive, control, test and record one ultra-precision friction-drive positioning axis.

Layers (imports only point down): ``nodes`` (rclpy glue) and ``cli`` (command-line tools) on top
of ``hardware`` (axis backends) and ``bag`` (MCAP files), all on top of ``core`` (numerics,
no ROS).
"""

__version__ = '0.1.0'
