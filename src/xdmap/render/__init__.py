"""Spherical (range-image) projection and the pseudo-label renderers."""
