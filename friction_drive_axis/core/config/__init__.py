"""
Typed configuration of the axis: one section per node, one shared by all, and the file format.

Every value is SI and its unit is in its name. The field declarations generate the nodes' ROS
parameters (:mod:`.schema`), so their descriptions are what ``ros2 param describe`` shows.
Cross-field rules that involve two sections live in ``check_driver`` and ``check_controller``,
so the nodes validate live parameter changes with the same code that validates a parameters
file (:mod:`.params_file`). Defaults follow the simulated axis of ``doc/plant_model.md`` and the
paper.
"""
