"""Mechanism models: canonical kinematic descriptions that error sources act on."""
