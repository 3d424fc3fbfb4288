"""Trajectories: joint values (serial) and platform poses (parallel)."""
