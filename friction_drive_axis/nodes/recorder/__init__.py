"""The ``mcap_recorder`` node: the axis topics recorded to MCAP as rosbag2 writes them."""
