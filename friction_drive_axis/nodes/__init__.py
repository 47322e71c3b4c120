"""
The rclpy nodes, one package per role, each a thin ``node`` module next to its ROS-free logic.

``driver`` (``servo_loop``, ``loop_timing``), ``controller`` (``control_loop``), ``sequencer``
(``sequencer``, ``jobs``, ``meter``, ``samples``) and ``recorder`` (``bag_recorder``); the glue
they share: ``spin``, ``qos``, ``parameters``, ``closing``, ``messages`` and ``graph_client``.
Only the ``node`` modules and the shared glue import rclpy.
"""
