"""XD-MAP: LiDAR pseudo labels from camera masks through a semantic parametric map."""

__version__ = "0.1.0"
