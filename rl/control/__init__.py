"""Model-based control: linearization around upright and the LQR (with the friction-compensated teacher)."""
