"""Estimation: fit the model to a measured run, track a running car (ROS-free)."""
