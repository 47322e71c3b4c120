"""ROS 2 nodes: thin rclpy glue, one Node subclass and main() per module."""
