"""Parameters that several nodes read with one value (the ``/**`` block of ``config/gaze_nav.yaml``),
declared once here so that their description and range cannot drift apart."""

from __future__ import annotations

from gaze_nav.ros.params import ParamSpec

__all__ = ["FOOTPRINT_PARAMETER", "SENSOR_MODEL_PARAMETERS"]


#: The map's inverse sensor model, one value for every node that uses it (in ``/**`` of the parameters
#: file): the occupancy node integrates with it, the info_gain gaze predicts views with it.
SENSOR_MODEL_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("p_occupied", 0.7, "Inverse sensor model p(O|z) of the cell a point falls in (paper: 0.7).",
              minimum=0.501, maximum=0.999),
    ParamSpec("p_free", 0.4, "Inverse sensor model p(O|z) of the cells a ray crosses (paper: 0.4).",
              minimum=0.001, maximum=0.499),
    ParamSpec("logodds_limit", 10.0, "Log-odds clamp L_max: L stays in [-L_max, L_max] (paper: 10).",
              minimum=0.1, maximum=100.0),
    ParamSpec("max_range_m", 3.5, "Rays longer than this are cut here and only clear [m]. Block matching "
              "reads far points too close (the floor at 4.3-4.6 m comes out at 4.0-4.2 m, inside the grid's "
              "first layer): beyond 3.5 m they would be phantom obstacles.", minimum=0.1, maximum=100.0),
)

#: The robot's footprint: the planner dilates the map by it, the info_gain gaze weighs its swept cells.
FOOTPRINT_PARAMETER = ParamSpec(
    "footprint_m", 0.60, "Side of the robot's square footprint [m] (paper: about 60 x 60 cm); the planner dilates "
    "the map by it (the square at each step's heading, or a disc or the paper's window: footprint_model), and the "
    "info_gain gaze weighs the cells it sweeps along the path.", minimum=0.01, maximum=5.0)
