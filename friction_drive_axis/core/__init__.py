"""
The ROS-free core: numerics and rules every other layer builds on.

``config`` (typed, validated parameters and the parameters file), ``plant`` (the simulated
friction drive: DAC, contact, pre-rolling friction, encoder), ``control`` (PID, IMC, reference,
set-points, the axis controller, tuning), ``steps`` (plans, step metrics, windows, reports),
``simulation`` (the closed loop offline and studies over it) and ``design`` (the paper's design
procedure). Core code is handed ``dt`` and never reads a clock; it imports nothing from rclpy,
python-can or mcap.
"""
