"""Maths: SE(3) and screws (lie), units, ISO 286 fits."""
