"""
The ``can`` backend: an encoder/DAC I/O module over CAN, its frames described by a DBC file.

``dbc`` loads and checks the database, ``codec`` encodes and decodes the frames (pure),
``bus_link`` moves frames over python-can, ``feedback_monitor`` checks what arrives,
``backend`` is the AxisBackend, and ``sim_device`` a simulated I/O module on the virtual bus.
"""
