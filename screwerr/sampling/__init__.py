"""Distributions, sample blocks and their random streams."""
