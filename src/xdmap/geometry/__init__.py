"""Geometry core: SE(3) poses, the pinhole camera and the spherical LiDAR model."""
