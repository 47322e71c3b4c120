"""
Reading recorded runs into steps, delta-t, tables, figures and reports (no ROS).

Built on :mod:`friction_drive_axis.bag` (the file format) and the core's step metrics; used by
``analyze_bag`` and the campaign of ``bringup``.
"""
