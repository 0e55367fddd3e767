"""gaze_node's parameters (declared by the node; also read by the tools that redo its computations, such
as ``gaze-nav-figures``, without a node): specs, the combined check, and the core configurations.

The ``info_gain`` strategy predicts views under the map's own sensor model and along the planner's
footprint: ``p_occupied``, ``p_free``, ``logodds_limit``, ``max_range_m`` (the occupancy node's) and
``footprint_m`` (the planner's) are declared here under the same names and set once for all nodes in
the parameters file's shared section. The head model is the default KOBIAN geometry with the node's
neck limits (as for the recovery)."""

from __future__ import annotations

import math
from typing import Any

from gaze_nav.core.gaze import STRATEGIES, GazeConfig
from gaze_nav.core.info_gain import DEFAULT_HFOV_RAD, DEFAULT_VFOV_RAD, InfoGainConfig
from gaze_nav.core.kobian import HeadGeometry
from gaze_nav.core.recovery import RecoveryConfig
from gaze_nav.ros.params import ParamSpec, check_frame_name, check_limit_pair
from gaze_nav.ros.shared_parameters import FOOTPRINT_PARAMETER, SENSOR_MODEL_PARAMETERS

FRAME_PARAMETERS = ("odom_frame", "base_frame", "head_frame")


def _check_unknown_occupancy(value: Any) -> str | None:
    return None if value == -1.0 or 0.0 <= value <= 1.0 else "expected -1 (estimated) or a probability in [0, 1]"


PARAMETERS = (
    ParamSpec("strategy", "active", "Gaze strategy: the paper's active gaze, one of its two baselines, or the "
              "view of largest expected entropy reduction along the swept path (info_gain).", choices=STRATEGIES),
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
              "request) on this many consecutive iterations, then 'goal unreachable' (every strategy).",
              minimum=0, maximum=1000),
    ParamSpec("recovery_radius_m", 3.0, "Recovery: blocking cells are searched this far from the robot [m] "
              "(stereo depth is mapped up to ~3.5 m).", minimum=0.3, maximum=20.0),
    ParamSpec("recovery_spacing_m", 0.6, "Recovery: a blocking cell closer than this [m] to a point looked "
              "at in a previous try is skipped, so the gaze sweeps.", minimum=0.0, maximum=5.0),
    ParamSpec("recovery_occupied_p", 0.65, "Recovery: a column whose top view (max_z P) is at least this "
              "blocks the way (the planner's p_walkable).", minimum=0.5, maximum=1.0),
    ParamSpec("camera_hfov_deg", round(math.degrees(DEFAULT_HFOV_RAD), 2), "info_gain and the recovery's looks: the "
              "camera's horizontal field of view [deg] (the mock's 320 x 240 px camera: 60).", minimum=1.0,
              maximum=179.0),
    ParamSpec("camera_vfov_deg", round(math.degrees(DEFAULT_VFOV_RAD), 2), "info_gain and the recovery's looks: the "
              "camera's vertical field of view [deg] (the mock's: 46.83).", minimum=1.0, maximum=179.0),
    ParamSpec("info_gain_ray_spacing_deg", 2.0, "info_gain: angle between the predicted view's rays [deg] "
              "(2: 12 cm apart at 3.5 m, less than a cell).", minimum=0.1, maximum=30.0),
    ParamSpec("info_gain_scans", 5, "info_gain: scans a held view integrates in the prediction (one "
              "iteration at 5 Hz).", minimum=1, maximum=1000),
    ParamSpec("info_gain_horizon_s", 10.0, "info_gain: a swept cell reached t seconds from now weighs "
              "exp(-t / horizon) [s].", minimum=0.1, maximum=1000.0),
    ParamSpec("info_gain_travel_cost", 0.5, "info_gain: cost of neck travel, pan plus tilt [bit/rad].",
              minimum=0.0, maximum=1000.0),
    ParamSpec("info_gain_min_gain", 0.1, "info_gain: below this best expected gain [bit] the gaze goes to "
              "the goal (the path is known).", minimum=0.0, maximum=1000.0),
    ParamSpec("info_gain_pan_steps", 13, "info_gain: pan angles of the candidate lattice, limits included "
              "(13: 10 deg apart over 120 deg).", minimum=1, maximum=181),
    ParamSpec("info_gain_tilt_steps", 8, "info_gain: tilt angles of the candidate lattice, limits included "
              "(8: 10 deg apart over 70 deg).", minimum=1, maximum=181),
    ParamSpec("info_gain_unknown_occupancy", -1.0, "info_gain: probability that a never-observed cell blocks a "
              "predicted ray; -1: the occupied fraction of the map's observed cells; 0.5: the map's prior.",
              minimum=-1.0, maximum=1.0, validate=_check_unknown_occupancy),
    FOOTPRINT_PARAMETER,  # the planner's: info_gain weighs the cells it sweeps
    *SENSOR_MODEL_PARAMETERS,  # the map's, shared with the occupancy node: views are predicted with it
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


def info_gain_config_from_params(values: Any) -> InfoGainConfig:
    """The information-gain core's :class:`InfoGainConfig` (degrees → radians)."""
    return InfoGainConfig(
        hfov_rad=math.radians(float(values["camera_hfov_deg"])),
        vfov_rad=math.radians(float(values["camera_vfov_deg"])),
        ray_spacing_rad=math.radians(float(values["info_gain_ray_spacing_deg"])),
        max_range_m=float(values["max_range_m"]),
        p_occupied=float(values["p_occupied"]),
        p_free=float(values["p_free"]),
        logodds_limit=float(values["logodds_limit"]),
        scans_per_view=int(values["info_gain_scans"]),
        footprint_m=float(values["footprint_m"]),
        horizon_s=float(values["info_gain_horizon_s"]),
        travel_cost_bits_per_rad=float(values["info_gain_travel_cost"]),
        min_gain_bits=float(values["info_gain_min_gain"]),
        pan_steps=int(values["info_gain_pan_steps"]),
        tilt_steps=int(values["info_gain_tilt_steps"]),
        unknown_occupancy=None if float(values["info_gain_unknown_occupancy"]) < 0.0
        else float(values["info_gain_unknown_occupancy"]),
    )


def info_gain_from_params(values: Any) -> tuple[InfoGainConfig, HeadGeometry]:
    """The information-gain core's configuration and head model."""
    return info_gain_config_from_params(values), head_from_params(values)


def head_from_params(values: Any) -> HeadGeometry:
    """The head model of the gaze decisions: the default geometry with the node's neck limits."""
    gaze = config_from_params(values)
    return HeadGeometry(yaw_limits_rad=gaze.neck_yaw_limits_rad, pitch_limits_rad=gaze.neck_pitch_limits_rad)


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
        head=head_from_params(values),
        hfov_rad=math.radians(float(values["camera_hfov_deg"])),
        vfov_rad=math.radians(float(values["camera_vfov_deg"])),
        max_range_m=float(values["max_range_m"]),
    )


def check_all(values: dict[str, Any]) -> str | None:
    """Why a combination of values is impossible (three distinct frames, a valid core config), or None."""
    frames = [values[name] for name in FRAME_PARAMETERS]
    if len(set(frames)) != len(frames):
        return f"{', '.join(FRAME_PARAMETERS)} must be three different frames, got {frames}"
    try:
        recovery_config_from_params(values)
        info_gain_config_from_params(values)
    except (ValueError, TypeError) as error:
        return str(error)
    return None


__all__ = ["FRAME_PARAMETERS", "PARAMETERS", "check_all", "config_from_params", "head_from_params",
           "info_gain_config_from_params", "info_gain_from_params", "recovery_config_from_params"]
