"""Conversions between ROS messages and numpy arrays (message types only, no rclpy).

One module per concern: ``time``, ``pointcloud``, ``image``, ``occupancy_grid``, ``camera_info``,
``transforms``, ``path`` (``nav_msgs/Path``, also in its serialized form).
"""
