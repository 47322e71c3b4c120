"""
Axis backends behind one small interface (:mod:`.backend`), found through :mod:`.registry`.

``sim`` (:mod:`.sim_backend`) runs the core plant in-process; ``can`` (:mod:`.can`) talks to an
encoder/DAC I/O module over CAN; ``canopen`` (:mod:`.cia402`) to a CiA 402 servo drive in
cyclic synchronous torque. A simulated device offers its faults through one mechanism
(:mod:`.fault_injection`). A backend imports the core and the package's leaves, never the
nodes.
"""
