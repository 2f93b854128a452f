"""Gymnasium environments of the paper's two tasks (velocity tracking, station keeping)."""
