"""Exact and first-order propagation, compiled kernels beside their engines."""
