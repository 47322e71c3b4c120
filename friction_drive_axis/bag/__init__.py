"""
The bag file format, without ROS: MCAP files as rosbag2 writes them, and reading them back.

``mcap_file`` (one ``.mcap`` file), ``bag_folder`` (a bag folder: its files, splits and
``metadata.yaml``), ``message_definitions`` (ros2msg schemas), ``metadata_yaml`` (rosbag2's
metadata and QoS YAML), ``run_config`` (the run's configuration records) and ``reader``.
"""
