"""The package's executables: one list drives both console scripts and the lib/gaze_nav shims.

This module is read by ``setup.py`` before the package is installed, so it must import nothing.
"""

#: Node executables: executable name = node name = YAML key. ``ros2 run gaze_nav <name>``.
NODE_EXECUTABLES = {
    "stereo_node": "gaze_nav.nodes.stereo_node:main",
    "occupancy_node": "gaze_nav.nodes.occupancy_node:main",
    "planner_node": "gaze_nav.nodes.planner_node:main",
    "gaze_node": "gaze_nav.nodes.gaze_node:main",
    "kobian_bridge": "gaze_nav.nodes.kobian_bridge:main",
    "tf_relay": "gaze_nav.nodes.tf_relay:main",  # /tf for tf2 and RViz; needs tf2_msgs (a ROS install)
}

#: User tools (not nodes): console scripts only.
TOOL_EXECUTABLES = {
    "gaze-nav-bringup": "gaze_nav.tools.bringup:main",
    "gaze-nav-experiment": "gaze_nav.tools.experiment:main",
    "gaze-nav-figures": "gaze_nav.tools.figures:main",
    "gaze-nav-bench": "gaze_nav.tools.bench:main",
    "gaze-nav-demo": "gaze_nav.tools.demo:main",
    "gaze-nav-bag-reindex": "gaze_nav.tools.bag_reindex:main",
}
