"""Motion primitives of the planner, as data (paper: "a set of predefined robot motions").

The paper plans "in (angle, length) space": one motion turns the robot in place by an angle, then
walks a straight step of a fixed length along the new heading. Headings are discrete: the absolute
heading (in the planning grid's frame) is ``k * heading_step_rad`` with ``k`` in
``[0, num_headings)``, where ``heading_step_rad`` is the turn increment ``turn_step_deg``. A motion
changes ``k`` by ``turn_steps`` (``|turn_steps| * turn_step_deg <= max_turn_deg``, the robot's
maximum turning angle per step) and moves ``length_m``.

Pure data and numpy, no ROS. Units: metres and radians unless a name says ``_deg``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Motion", "MotionSet", "generate_motions"]


@dataclass(frozen=True)
class Motion:
    """One primitive: turn in place by ``turn_steps`` heading increments, then walk ``length_m``.

    Attributes:
        turn_steps: signed heading change in units of the motion set's ``heading_step_rad``
            (positive = counter-clockwise, REP-103).
        turn_rad: the same change in radians.
        length_m: straight step length after the turn [m].
    """

    turn_steps: int
    turn_rad: float
    length_m: float


@dataclass(frozen=True)
class MotionSet:
    """The motions the search may use from any state, and the discrete heading set they live on.

    Attributes:
        motions: the primitives, ordered by ``turn_steps`` (right turns first, straight in the middle).
        num_headings: number of discrete headings over the full circle.
        heading_step_rad: angle between two consecutive discrete headings [rad].
        max_turn_rad: the largest ``|turn_rad|`` in ``motions`` [rad].
        step_m: the step length of every motion [m].
    """

    motions: tuple[Motion, ...]
    num_headings: int
    heading_step_rad: float
    max_turn_rad: float
    step_m: float

    def heading_rad(self, k: int) -> float:
        """Absolute heading [rad] of discrete heading index ``k`` (taken modulo ``num_headings``)."""
        return (k % self.num_headings) * self.heading_step_rad

    def displacement_m(self, k: int) -> tuple[float, float]:
        """(dx, dy) [m] of one step walked along discrete heading ``k``."""
        theta = self.heading_rad(k)
        return self.step_m * math.cos(theta), self.step_m * math.sin(theta)

    def headings_within_turn(self, heading_rad: float) -> tuple[int, ...]:
        """Discrete headings reachable in one motion from a continuous ``heading_rad``.

        Used for the start state, whose heading (the robot's yaw) is not on the discrete set: every
        ``k`` whose heading differs from ``heading_rad`` by at most ``max_turn_rad`` (+1e-9).
        """
        result = []
        for k in range(self.num_headings):
            diff = math.remainder(self.heading_rad(k) - heading_rad, 2.0 * math.pi)
            if abs(diff) <= self.max_turn_rad + 1e-9:
                result.append(k)
        return tuple(result)


def generate_motions(max_turn_deg: float, turn_step_deg: float, step_m: float) -> MotionSet:
    """Build the motion set: turns ``-max_turn_deg .. +max_turn_deg`` in ``turn_step_deg`` increments.

    Args:
        max_turn_deg: maximum turn per step [deg], ``0 <= max_turn_deg < 180``; rounded down to a
            whole number of increments.
        turn_step_deg: turn increment [deg]; must divide 360 (it also is the heading resolution).
        step_m: step length [m], > 0.

    Returns:
        The :class:`MotionSet` (``2 * floor(max_turn/turn_step) + 1`` motions).

    Raises:
        ValueError: for a non-positive or non-finite value, an increment that does not divide 360, or
            a maximum turn of 180 degrees or more.
    """
    for name, value in (("max_turn_deg", max_turn_deg), ("turn_step_deg", turn_step_deg), ("step_m", step_m)):
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value}")
    if turn_step_deg <= 0.0:
        raise ValueError(f"turn_step_deg must be > 0, got {turn_step_deg}")
    if step_m <= 0.0:
        raise ValueError(f"step_m must be > 0, got {step_m}")
    if not 0.0 <= max_turn_deg < 180.0:
        raise ValueError(f"max_turn_deg must be in [0, 180), got {max_turn_deg}")
    ratio = 360.0 / turn_step_deg
    num_headings = round(ratio)
    if abs(ratio - num_headings) > 1e-6:
        raise ValueError(f"turn_step_deg must divide 360, got {turn_step_deg}")
    max_steps = int(math.floor(max_turn_deg / turn_step_deg + 1e-9))
    step_rad = math.radians(turn_step_deg)
    motions = tuple(
        Motion(turn_steps=s, turn_rad=s * step_rad, length_m=step_m) for s in range(-max_steps, max_steps + 1)
    )
    return MotionSet(
        motions=motions,
        num_headings=num_headings,
        heading_step_rad=2.0 * math.pi / num_headings,
        max_turn_rad=max_steps * step_rad,
        step_m=step_m,
    )
