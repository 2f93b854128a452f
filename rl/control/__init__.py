"""Model-based control of the robot: linearization around upright and the LQR (with the friction-compensated teacher)."""
