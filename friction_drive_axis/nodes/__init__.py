"""
The rclpy nodes, one package per role, each a thin ``node`` module next to its ROS-free logic.

``driver`` (``servo_loop``, ``loop_timing``, ``diagnostics``), ``controller``
(``control_loop``), ``sequencer`` (``sequencer``, ``jobs``, ``meter``, ``samples``) and
``recorder`` (``bag_recorder``); the glue they share: ``spin``, ``qos``, ``parameters``,
``closing``, ``messages``, ``graph_client`` and ``realtime`` (the realtime servo thread and its
scheduling). ``container`` runs driver, controller and sequencer in one process. Only the
``node`` modules, the container and the shared glue import rclpy.
"""
