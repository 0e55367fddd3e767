"""gaze_node's parameters (declared by the node; also read by the tools that redo its computations, such
as ``gaze-nav-figures``, without a node): specs, the combined check, and the core configuration."""

from __future__ import annotations

import math
from typing import Any

from gaze_nav.core.gaze import STRATEGIES, GazeConfig
from gaze_nav.core.kobian import HeadGeometry
from gaze_nav.core.recovery import RecoveryConfig
from gaze_nav.ros.params import ParamSpec, check_frame_name, check_limit_pair

FRAME_PARAMETERS = ("odom_frame", "base_frame", "head_frame")

PARAMETERS = (
    ParamSpec("strategy", "active", "Gaze strategy: the paper's active gaze or one of its two baselines.",
              choices=STRATEGIES),
    ParamSpec("window_start_s", 3.0, "Start of the first search window along the timed path [s] "
              "(paper Fig. 4: 3 s, closer is too near the robot to be seen).", minimum=0.0, maximum=600.0),
    ParamSpec("window_s", 3.0, "Window duration d of eq. 6 [s].", minimum=0.1, maximum=600.0),
    ParamSpec("uncertainty_threshold", 2.0, "TH_uncertain on the column entropy H = sum_z h [bit]; the "
              "first window maximum above it is gazed at, else the goal.", minimum=0.0, maximum=1000.0),
    ParamSpec("region_level", 0.5, "Fig. 5 height rule: a layer is in a high-uncertainty region when "
              "h >= region_level * max h of the column.", minimum=0.01, maximum=1.0),
    ParamSpec("gaze_period", 4, "A gaze decision every this many iterations (published maps; paper: 4).",
              minimum=1, maximum=1000),
    ParamSpec("first_gaze_update", 3, "Iteration (1-based published map) of the first gaze decision "
              "(paper: 3).", minimum=1, maximum=1000),
    ParamSpec("random_seed", 0, "Seed of the random-gaze baseline. Read-only.", minimum=0,
              maximum=2**31 - 1, read_only=True),
    ParamSpec("target_height_m", 0.5, "Height of the gaze point over the goal [m] (target strategy and "
              "the active fallback).", minimum=0.0, maximum=3.0),
    ParamSpec("random_distance_m", 2.0, "Distance from the head of the random-gaze point along the drawn "
              "view direction [m].", minimum=0.1, maximum=50.0),
    ParamSpec("wait_for_plan", True, "Evaluate an iteration once the path planned on its map arrives (else "
              "at once with the latest path)."),
    ParamSpec("transform_wait_s", 1.0, "An iteration's voxels wait up to this long [s] (wall clock) for "
              "odom -> grid at their stamp.", minimum=0.0, maximum=10.0, read_only=True),
    ParamSpec("neck_yaw_limits_deg", [-60.0, 60.0], "Neck yaw (pan) joint limits [deg], left positive "
              "(shared with the bridge).", minimum=-180.0, maximum=180.0, validate=check_limit_pair),
    ParamSpec("neck_pitch_limits_deg", [-20.0, 50.0], "Neck pitch (tilt) joint limits [deg], positive = "
              "looking down (shared with the bridge).", minimum=-90.0, maximum=90.0, validate=check_limit_pair),
    ParamSpec("recovery_max_tries", 6, "No path: recovery decisions (gaze at what blocks the way, or a turn "
              "request) on this many consecutive iterations, then 'goal unreachable' (active strategy; the "
              "others only count and report).", minimum=0, maximum=1000),
    ParamSpec("recovery_radius_m", 3.0, "Recovery: blocking cells are searched this far from the robot [m] "
              "(stereo depth is mapped up to ~3.5 m).", minimum=0.3, maximum=20.0),
    ParamSpec("recovery_spacing_m", 0.6, "Recovery: a blocking cell closer than this [m] to a point looked "
              "at in a previous try is skipped, so the gaze sweeps.", minimum=0.0, maximum=5.0),
    ParamSpec("recovery_occupied_p", 0.65, "Recovery: a column whose top view (max_z P) is at least this "
              "blocks the way (the planner's p_walkable).", minimum=0.5, maximum=1.0),
    ParamSpec("odom_frame", "odom", "World frame of the gaze target and the goal.",
              validate=check_frame_name),
    ParamSpec("base_frame", "base_footprint", "Robot base frame (its yaw orients the random pan).",
              validate=check_frame_name),
    ParamSpec("head_frame", "camera_left_optical_frame", "Head (camera) frame: origin of random gaze.",
              validate=check_frame_name),
)


def config_from_params(values: Any) -> GazeConfig:
    """The core's :class:`GazeConfig` from the node's parameter values (degrees → radians)."""
    return GazeConfig(
        strategy=values["strategy"],
        window_start_s=float(values["window_start_s"]),
        window_s=float(values["window_s"]),
        uncertainty_threshold_bits=float(values["uncertainty_threshold"]),
        region_level=float(values["region_level"]),
        target_height_m=float(values["target_height_m"]),
        neck_yaw_limits_rad=tuple(math.radians(v) for v in values["neck_yaw_limits_deg"]),
        neck_pitch_limits_rad=tuple(math.radians(v) for v in values["neck_pitch_limits_deg"]),
        random_distance_m=float(values["random_distance_m"]),
    )


def recovery_config_from_params(values: Any) -> RecoveryConfig:
    """The recovery core's :class:`RecoveryConfig` (the default head geometry with the node's neck limits)."""
    gaze = config_from_params(values)
    return RecoveryConfig(
        max_tries=int(values["recovery_max_tries"]),
        radius_m=float(values["recovery_radius_m"]),
        spacing_m=float(values["recovery_spacing_m"]),
        occupied_p=float(values["recovery_occupied_p"]),
        uncertainty_threshold_bits=gaze.uncertainty_threshold_bits,
        region_level=gaze.region_level,
        target_height_m=gaze.target_height_m,
        head=HeadGeometry(yaw_limits_rad=gaze.neck_yaw_limits_rad, pitch_limits_rad=gaze.neck_pitch_limits_rad),
    )


def check_all(values: dict[str, Any]) -> str | None:
    """Why a combination of values is impossible (three distinct frames, a valid core config), or None."""
    frames = [values[name] for name in FRAME_PARAMETERS]
    if len(set(frames)) != len(frames):
        return f"{', '.join(FRAME_PARAMETERS)} must be three different frames, got {frames}"
    try:
        recovery_config_from_params(values)
    except (ValueError, TypeError) as error:
        return str(error)
    return None


__all__ = ["FRAME_PARAMETERS", "PARAMETERS", "check_all", "config_from_params", "recovery_config_from_params"]
