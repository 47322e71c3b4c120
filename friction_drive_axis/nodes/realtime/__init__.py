"""
The realtime servo loop's glue, shared by the driver, the controller and the axis_container.

``deadlines`` (the periodic source), ``servo_thread`` (the thread that runs the servo parts),
``scheduling`` (``realtime.*``: SCHED_FIFO, affinity, mlockall, the garbage collector) and
``servo_process`` (the three together, started and reported by the node that owns the process)
are ROS-free; ``take_only`` holds the subscriptions the servo thread takes from itself.
"""
