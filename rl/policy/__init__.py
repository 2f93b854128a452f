"""Trained policies: the files a training run writes and loading a policy as a benchmark controller."""
