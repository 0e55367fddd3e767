"""gaze_nav: active gaze for reducing map uncertainty along a path (ROS 2 Jazzy)."""

__version__ = "0.1.0"
