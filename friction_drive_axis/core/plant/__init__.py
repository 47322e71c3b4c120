"""The simulated axis: force DAC, two-mass drive with contact and pre-rolling friction, encoder."""
