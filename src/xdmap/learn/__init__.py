"""Trained LiDAR models: data, Mask2Former on range images, Cylinder3D on points, training and evaluation."""
