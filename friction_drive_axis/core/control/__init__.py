"""The axis controller and its parts: PID, IMC, filters, reference profile, set-points, tuning."""
