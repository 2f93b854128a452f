"""Training balancing policies: PPO (stable-baselines3) and the imitation of the LQR teacher that can start it."""
