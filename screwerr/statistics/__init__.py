"""Streaming per-pose statistics."""
