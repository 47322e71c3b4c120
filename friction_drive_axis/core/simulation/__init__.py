"""The closed loop offline, in the nodes' lockstep order, and studies that run it."""
