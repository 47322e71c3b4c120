"""
The ``canopen`` backend: a CiA 402 servo drive in cyclic synchronous torque over CANopen.

``state_machine`` is the CiA 402 power state machine (pure: both the drive's side and the
master's), ``scaling`` turns drive codes into forces and checks them against the DAC model,
``pdo_layout`` packs and unpacks the cyclic PDOs, ``drive_link`` configures the drive over SDO
and NMT (the canopen library), ``backend`` is the AxisBackend, and ``sim_drive`` a simulated
drive (canopen's LocalNode with the plant behind it) on the virtual bus. Named ``cia402``, not
``canopen``, so that no module reads as the library.
"""
