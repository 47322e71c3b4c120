"""
Axis backends behind one small interface (:mod:`.backend`), found through :mod:`.registry`.

``sim`` (:mod:`.sim_backend`) runs the core plant in-process; ``can`` (:mod:`.can`) talks to an
encoder/DAC I/O module over CAN. A backend imports the core and the package's leaves, never the
nodes.
"""
