"""Shipped hyperparameter files (rl-baselines3-zoo format)."""
