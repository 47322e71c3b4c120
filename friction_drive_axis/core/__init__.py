"""Plant model, control, filters, motion profiles, step metrics: no ROS, CAN or MCAP."""
