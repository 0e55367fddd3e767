"""The occupancy node's parameters (declared with description and range; defaults in
``config/gaze_nav.yaml``) and the core configuration they give. Kept apart from the node, which imports
them, so that the node stays thin."""

from __future__ import annotations

from typing import Any

from gaze_nav.core.occupancy import OccupancyConfig
from gaze_nav.ros.params import ParamSpec, check_frame_name
from gaze_nav.ros.self_filter import SELF_FILTER_PARAMETERS
from gaze_nav.ros.shared_parameters import SENSOR_MODEL_PARAMETERS

#: Parameters that are fields of :class:`OccupancyConfig` (the others are frames and the tolerance).
CONFIG_PARAMETERS = ("size_cells", "resolution_xy_m", "resolution_z_m", "z_min_m", "p_occupied", "p_free",
                     "logodds_limit", "max_range_m", "min_points_occupied", "range_sigma_per_m2",
                     "height_sigmas")


def _check_size(value: Any) -> str | None:
    if len(value) != 3:
        return f"size_cells must be [N_x, N_y, N_z], got {value}"
    return None


PARAMETERS = (
    ParamSpec("size_cells", [61, 61, 5], "Grid size [N_x, N_y, N_z] in cells (paper: 61 x 61 x 5).",
              minimum=1, maximum=1001, read_only=True, validate=_check_size),
    ParamSpec("resolution_xy_m", 0.15, "Cell size in x and y [m] (paper: 0.15).", minimum=0.01, maximum=5.0,
              read_only=True),
    ParamSpec("resolution_z_m", 0.30, "Cell height [m] (paper: 0.30).", minimum=0.01, maximum=5.0,
              read_only=True),
    ParamSpec("z_min_m", 0.05, "Grid bottom above the floor [m]: floor points below it only clear.",
              minimum=-2.0, maximum=2.0, read_only=True),
    *SENSOR_MODEL_PARAMETERS,
    ParamSpec("min_points_occupied", 3, "A cell is measured occupied only when at least this many of a "
              "scan's points fall in it, else it only ends their rays (measured free). 1 = the paper's max "
              "rule; stereo needs a few: block matching puts some far floor points 5-15 cm up.",
              minimum=1, maximum=1000),
    ParamSpec("range_sigma_per_m2", 0.008, "Range noise of a point: standard deviation per squared metre "
              "of range [1/m] (stereo: disparity noise / (f B); 0.15 px / 18 px m for the KOBIAN head). "
              "0 = exact points (the paper).", minimum=0.0, maximum=1.0),
    ParamSpec("height_sigmas", 2.0, "A point marks its cell occupied only when it is at least this many "
              "standard deviations of its height above the grid bottom; lower, it only ends its ray (the "
              "floor it most likely is).", minimum=0.0, maximum=10.0),
    ParamSpec("transform_tolerance_s", 0.05, "How far [s] outside the transform history a cloud's stamp "
              "may lie and still take the nearest pose; further, the cloud is dropped.", minimum=0.0,
              maximum=10.0, read_only=True),
    ParamSpec("transform_wait_s", 0.2, "A cloud stamped up to this much [s] after the newest transform "
              "sample of its pose waits up to this long (wall clock) for that transform; 0 = never wait.",
              minimum=0.0, maximum=5.0, read_only=True),
    ParamSpec("max_pending_clouds", 5, "At most this many clouds wait for their transforms; one more "
              "pushes the oldest out.", minimum=1, maximum=100, read_only=True),
    ParamSpec("iteration_period_s", 1.0, "Iteration period P [s] in message time (camera stamps): the "
              "views are published by the cloud that reaches the next boundary (previous + P), stamped "
              "with it; the first cloud publishes at once. 0 = every integrated cloud.", minimum=0.0,
              maximum=60.0, read_only=True),
    ParamSpec("odom_frame", "odom", "World frame (REP-105).", read_only=True, validate=check_frame_name),
    ParamSpec("head_frame", "camera_left_optical_frame", "Head (optical) frame: the gaze_grid is its "
              "origin projected on the floor with the yaw of its viewing axis.", read_only=True,
              validate=check_frame_name),
    ParamSpec("grid_frame", "gaze_grid", "Name of the egocentric grid frame.", read_only=True,
              validate=check_frame_name), *SELF_FILTER_PARAMETERS,
)


def config_from_params(values: Any) -> OccupancyConfig:
    """The core configuration of a parameter mapping (raises ValueError for an impossible one)."""
    changes = {name: values[name] for name in CONFIG_PARAMETERS}
    changes["size_cells"] = tuple(int(n) for n in changes["size_cells"])
    return OccupancyConfig(**changes)


def check_all(values: dict[str, Any]) -> str | None:
    frames = [values[name] for name in ("odom_frame", "head_frame", "grid_frame")]
    if len(set(frames)) != len(frames):
        return f"odom_frame, head_frame and grid_frame must be three different frames, got {frames}"
    try:
        config_from_params(values)
    except (ValueError, TypeError) as error:
        return str(error)
    return None


__all__ = ["CONFIG_PARAMETERS", "PARAMETERS", "SENSOR_MODEL_PARAMETERS", "check_all", "config_from_params"]
