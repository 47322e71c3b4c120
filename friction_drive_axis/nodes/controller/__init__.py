"""The ``axis_controller`` node: PID + IMC, one force command per joint_states sample."""
