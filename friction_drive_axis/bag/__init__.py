"""MCAP recording and reading as rosbag2 writes it, without ROS."""
