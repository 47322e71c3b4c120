"""The ``axis_driver`` node: a backend ticked in lockstep or in real time, with its watchdog."""
