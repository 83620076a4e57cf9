"""Ego poses: wheel odometry, LiDAR odometry, the GTSAM fusion with GNSS, and pose quality."""
