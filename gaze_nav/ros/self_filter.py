"""occupancy_node's self-filter: parameters, and the hook that removes the robot's own body from a cloud.

The body is :class:`gaze_nav.core.body.BodyModel` (``body_boxes``, 7 numbers per box in
``base_footprint``, shared with the bridge's mock, which renders it); a cloud's points inside a box
grown by ``body_margin_m`` are dropped before integration (counted as ``self_points_removed``; the
clouds they came from as ``self_filtered_clouds``). It needs ``odom → base_frame`` at the cloud's stamp
(the bridge's transforms carry it); without it the cloud is integrated unfiltered and counted
(``self_filter_no_base``), so a graph without a base frame keeps working.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from gaze_nav.core.body import BODY_BOX_WIDTH, KOBIAN_BODY_BOXES, BodyModel
from gaze_nav.geometry import invert
from gaze_nav.ros.params import ParamSpec, check_frame_name
from gaze_nav.transform_history import TransformHistory, TransformLookupError

__all__ = ["BODY_PARAMETERS", "SELF_FILTER_PARAMETERS", "SelfFilter"]


def _check_boxes(value: Any) -> str | None:
    """A multiple of 7 finite numbers with positive sizes."""
    try:
        BodyModel.from_flat(value)
    except (TypeError, ValueError) as error:
        return f"body_boxes: {error} (7 numbers per box: cx cy cz sx sy sz [m] yaw [deg])"
    return None


#: The body, shared by the bridge (the mock renders it) and occupancy_node (the self-filter).
BODY_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("body_boxes", list(KOBIAN_BODY_BOXES),
              f"The robot's own body in base_footprint: {BODY_BOX_WIDTH} numbers per box (cx cy cz sx sy sz [m], "
              "yaw [deg]); default KOBIAN's torso, legs, feet and arms.", read_only=True, validate=_check_boxes),
)

#: occupancy_node's self-filter parameters.
SELF_FILTER_PARAMETERS: tuple[ParamSpec, ...] = BODY_PARAMETERS + (
    ParamSpec("self_filter", True, "Remove the robot's own body (body_boxes grown by body_margin_m) from every "
              "cloud before integration.", read_only=True),
    ParamSpec("body_margin_m", 0.05, "Self-filter padding of every body box on every side [m] (calibration "
              "error, stereo noise at the body's edges).", minimum=0.0, maximum=0.5, read_only=True),
    ParamSpec("base_frame", "base_footprint", "Robot base frame the body boxes are given in.", read_only=True,
              validate=check_frame_name),
)


class SelfFilter:
    """Drops a cloud's points inside the robot's body (module docstring); a no-op when disabled."""

    def __init__(self, body: BodyModel | None, margin_m: float, odom_frame: str, base_frame: str,
                 health: Any = None) -> None:
        self.body, self.margin_m = body, float(margin_m)
        self.odom_frame, self.base_frame, self.health = odom_frame, base_frame, health

    @classmethod
    def from_params(cls, params: Any, health: Any = None) -> SelfFilter:
        """From occupancy_node's parameters."""
        body = BodyModel.from_flat(params["body_boxes"]) if params["self_filter"] else None
        return cls(body, params["body_margin_m"], params["odom_frame"], params["base_frame"], health)

    def apply(self, cloud: Any, t_odom_sensor: np.ndarray, history: TransformHistory) -> Any:
        """``cloud`` (a dataclass with ``points`` in the sensor frame and ``stamp_ns``) without its body points."""
        if self.body is None:
            return cloud
        try:
            t_odom_base = history.lookup(self.odom_frame, self.base_frame, cloud.stamp_ns)
        except TransformLookupError:
            if self.health is not None:
                self.health.count("self_filter_no_base")
            return cloud
        kept, removed = self.body.remove_from(cloud.points, invert(t_odom_base) @ t_odom_sensor, self.margin_m)
        if self.health is not None:
            self.health.count("self_points_removed", removed)
            self.health.count("self_filtered_clouds")
        return dataclasses.replace(cloud, points=kept) if removed else cloud
