"""Scenario files: the simulated room, the robot's start pose, the walk goal and the obstacles.

Schema (YAML; lengths in metres, angles in degrees in the file, radians in the dataclasses)::

    name: paper
    room: {size_m: [8.0, 8.0], wall_height_m: 2.5, center_m: [0.0, 0.0]}   # center_m optional
    robot: {x: 0.0, y: 0.0, yaw_deg: 0.0}                # start pose in odom
    goal: {x: 3.0, y: 2.0}                               # walk target in odom
    obstacles:
      - {type: box, center: [1.5, 0.8, 0.3], size: [0.5, 0.5, 0.6], yaw_deg: 20}  # centre, full size
      - {type: cylinder, center: [2.0, 1.2], radius: 0.2, height: 0.4}           # stands on the floor
      - {type: chair, position: [1.2, 0.3], yaw_deg: 0}                          # legs, seat, back
      - {type: table, position: [2.5, -1.0], size: [1.2, 0.7], height: 0.72, yaw_deg: 10}  # top, 4 legs
    texture: ideal                                       # optional: ideal (default) or realistic

The room is a closed box (floor, four walls, a ceiling at ``wall_height_m``) centred on ``center_m``
(default: the odom origin). A chair's ``yaw_deg`` is the direction its seat faces (its back is behind,
at -x in the chair frame). A table is a top slab (:data:`TABLE_TOP_THICKNESS_M` thick, ``size`` = its
footprint x, y) on four thin square legs (:data:`TABLE_LEG_SIZE_M`) at its corners, ``height`` = the top's
upper face; its footprint for collisions is the whole top (a robot taller than the table cannot pass
under it). Every obstacle takes an optional ``albedo`` in [0, 1] (mean grey level of
its texture). ``texture`` chooses how the mock renders the room (:data:`TEXTURES`): ``ideal`` gives every
surface the same high-contrast texture, seen identically by both cameras; ``realistic`` renders it as a
room looks to a real stereo head (low-texture painted walls, a uniform floor with some grain, furniture
with real contrast, a brightness and gain difference between the cameras, more sensor noise and a small
rectification error; :mod:`gaze_nav.sim.scene` has the numbers). Unknown keys are errors, so a typo never
silently changes a room.

:func:`load_scenario` raises :class:`ScenarioError` naming the offending field, e.g.
``"obstacles[2].size: expected 3 numbers"``. :func:`save_scenario` writes a :class:`Scenario` in this
schema; :func:`load_scenario` reads it back equal (angles are written in degrees rounded to 10
significant digits: exact for angles given in degrees with up to a few decimals, as the room generator
draws them).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

#: Chair dimensions [m] (a common stacking chair): seat, legs, back.
CHAIR_SEAT_SIZE_M = (0.44, 0.44, 0.04)
CHAIR_SEAT_HEIGHT_M = 0.45  # top of the seat
CHAIR_LEG_SIZE_M = 0.04  # square legs
CHAIR_BACK_THICKNESS_M = 0.04
CHAIR_HEIGHT_M = 0.85  # top of the back

#: Table construction [m]: top slab thickness, square leg side (legs flush with the top's corners).
TABLE_TOP_THICKNESS_M = 0.04
TABLE_LEG_SIZE_M = 0.05

OBSTACLE_TYPES = ("box", "cylinder", "chair", "table")
#: How the mock renders a room (see the module docstring).
TEXTURES = ("ideal", "realistic")


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file and the bad field."""


@dataclass(frozen=True)
class Obstacle:
    """One obstacle, standing in odom. ``type`` is ``"box"``, ``"cylinder"``, ``"chair"`` or ``"table"``.

    ``center_m`` and ``size_m`` are the obstacle's bounding box in its own yawed frame (centre and full
    size [m]): for a cylinder ``size_m = (2r, 2r, height)``, for a chair or a table its overall extent
    (``center_m`` z = half its height). ``yaw_rad`` turns the obstacle about z. ``albedo`` is the mean
    grey level of its texture in [0, 1], or ``None`` for the renderer's per-obstacle default.
    """

    type: str
    center_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    yaw_rad: float = 0.0
    albedo: float | None = None

    @property
    def radius_m(self) -> float:
        """Radius [m] of a cylinder (half the footprint width for the other types)."""
        return self.size_m[0] / 2.0

    @property
    def bottom_m(self) -> float:
        """Height of the obstacle's lowest point above the floor [m]."""
        return self.center_m[2] - self.size_m[2] / 2.0

    @property
    def top_m(self) -> float:
        """Height of the obstacle's highest point above the floor [m]."""
        return self.center_m[2] + self.size_m[2] / 2.0

    def boxes(self) -> tuple[tuple[np.ndarray, np.ndarray, float], ...]:
        """The solid boxes making up a box, chair or table, in odom: ``(centre (3,), full size (3,), yaw)``.

        Empty for a cylinder. These are what the scene renders (:class:`gaze_nav.sim.scene.Scene`).
        """
        centre = np.asarray(self.center_m, dtype=float)
        if self.type == "box":
            return ((centre, np.asarray(self.size_m, dtype=float), self.yaw_rad),)
        if self.type == "table":
            return self._placed(centre, self._table_parts())
        if self.type != "chair":
            return ()
        seat_x, seat_y, seat_z = CHAIR_SEAT_SIZE_M
        leg = CHAIR_LEG_SIZE_M
        leg_h = CHAIR_SEAT_HEIGHT_M - seat_z
        local = []  # (x, y, z centre, size) in the chair frame, z from the floor
        for lx in (-1.0, 1.0):
            for ly in (-1.0, 1.0):
                local.append(
                    ((lx * (seat_x - leg) / 2, ly * (seat_y - leg) / 2, leg_h / 2), (leg, leg, leg_h))
                )
        local.append(((0.0, 0.0, CHAIR_SEAT_HEIGHT_M - seat_z / 2), CHAIR_SEAT_SIZE_M))
        back_h = CHAIR_HEIGHT_M - CHAIR_SEAT_HEIGHT_M
        local.append(
            (
                (-(seat_x - CHAIR_BACK_THICKNESS_M) / 2, 0.0, CHAIR_SEAT_HEIGHT_M + back_h / 2),
                (CHAIR_BACK_THICKNESS_M, seat_y, back_h),
            )
        )
        return self._placed(centre, local)

    def _table_parts(self) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        """Top slab and four corner legs, (centre, size) in the table frame, z from the floor."""
        top_x, top_y, height = self.size_m
        leg = TABLE_LEG_SIZE_M
        leg_h = height - TABLE_TOP_THICKNESS_M
        local = [((lx * (top_x - leg) / 2, ly * (top_y - leg) / 2, leg_h / 2), (leg, leg, leg_h))
                 for lx in (-1.0, 1.0) for ly in (-1.0, 1.0)]
        local.append(((0.0, 0.0, height - TABLE_TOP_THICKNESS_M / 2), (top_x, top_y, TABLE_TOP_THICKNESS_M)))
        return local

    def _placed(self, centre: np.ndarray, local: list) -> tuple[tuple[np.ndarray, np.ndarray, float], ...]:
        """Parts given in the obstacle frame (x, y from its centre, z from the floor) moved into odom."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        parts = []
        for (lx, ly, lz), size in local:
            world = np.array([centre[0] + c * lx - s * ly, centre[1] + s * lx + c * ly, lz])
            parts.append((world, np.asarray(size, dtype=float), self.yaw_rad))
        return tuple(parts)

    def footprint_corners(self) -> np.ndarray:
        """Corners (4,2) [m] of the obstacle's footprint rectangle on the floor (counter-clockwise)."""
        hx, hy = self.size_m[0] / 2.0, self.size_m[1] / 2.0
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.center_m[:2])


@dataclass(frozen=True)
class Scenario:
    """A simulated room: walls, the robot's start pose, the walk goal and the obstacles.

    ``room_size_m`` (x, y) and ``wall_height_m`` [m]; the room is centred on ``room_center_m``;
    ``robot_start`` = (x [m], y [m], yaw [rad]) in odom; ``goal`` = (x, y) [m] in odom; ``texture`` one of
    :data:`TEXTURES`.
    """

    name: str
    room_size_m: tuple[float, float]
    wall_height_m: float
    robot_start: tuple[float, float, float]
    goal: tuple[float, float]
    obstacles: tuple[Obstacle, ...] = ()
    room_center_m: tuple[float, float] = (0.0, 0.0)
    texture: str = "ideal"

    def __post_init__(self) -> None:
        if self.texture not in TEXTURES:
            raise ScenarioError(f"texture: expected one of {TEXTURES}, got {self.texture!r}")

    def inside_room(self, x: float, y: float, margin_m: float = 0.0) -> bool:
        """True when ``(x, y)`` [m] is inside the walls by at least ``margin_m``."""
        return (
            abs(x - self.room_center_m[0]) <= self.room_size_m[0] / 2.0 - margin_m
            and abs(y - self.room_center_m[1]) <= self.room_size_m[1] / 2.0 - margin_m
        )


# --------------------------------------------------------------------------------------------- parsing
def _mapping(value: Any, where: str, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> Mapping:
    if not isinstance(value, Mapping):
        raise ScenarioError(f"{where}: expected a mapping, got {type(value).__name__}")
    for key in required:
        if key not in value:
            raise ScenarioError(f"{where}.{key}: missing" if where else f"{key}: missing")
    unknown = sorted(str(k) for k in value if k not in required + optional)
    if unknown:
        prefix = f"{where}." if where else ""
        raise ScenarioError(f"{prefix}{unknown[0]}: unknown field (expected one of {required + optional})")
    return value


def _number(value: Any, where: str, positive: bool = False, unit_range: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: expected a finite number, got {value!r}")
    if positive and value <= 0.0:
        raise ScenarioError(f"{where}: must be > 0, got {value!r}")
    if unit_range and not 0.0 <= value <= 1.0:
        raise ScenarioError(f"{where}: must be in [0, 1], got {value!r}")
    return float(value)


def _numbers(value: Any, count: int, where: str, positive: bool = False) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != count:
        raise ScenarioError(f"{where}: expected {count} numbers, got {value!r}")
    return tuple(_number(v, f"{where}[{i}]", positive=positive) for i, v in enumerate(value))


def _parse_obstacle(item: Any, where: str) -> Obstacle:
    if not isinstance(item, Mapping):
        raise ScenarioError(f"{where}: expected a mapping, got {type(item).__name__}")
    kind = item.get("type")
    if kind not in OBSTACLE_TYPES:
        raise ScenarioError(f"{where}.type: expected one of {OBSTACLE_TYPES}, got {kind!r}")
    if kind == "box":
        fields = _mapping(item, where, ("type", "center", "size"), ("yaw_deg", "albedo"))
        center = _numbers(fields["center"], 3, f"{where}.center")
        size = _numbers(fields["size"], 3, f"{where}.size", positive=True)
    elif kind == "cylinder":
        fields = _mapping(item, where, ("type", "center", "radius", "height"), ("albedo",))
        x, y = _numbers(fields["center"], 2, f"{where}.center")
        radius = _number(fields["radius"], f"{where}.radius", positive=True)
        height = _number(fields["height"], f"{where}.height", positive=True)
        center, size = (x, y, height / 2.0), (2.0 * radius, 2.0 * radius, height)
    elif kind == "table":
        fields = _mapping(item, where, ("type", "position", "size", "height"), ("yaw_deg", "albedo"))
        x, y = _numbers(fields["position"], 2, f"{where}.position")
        top_x, top_y = _numbers(fields["size"], 2, f"{where}.size", positive=True)
        height = _number(fields["height"], f"{where}.height", positive=True)
        if min(top_x, top_y) <= 2.0 * TABLE_LEG_SIZE_M or height <= TABLE_TOP_THICKNESS_M:
            raise ScenarioError(f"{where}: a table needs a top wider than two legs ({2 * TABLE_LEG_SIZE_M} m) "
                                f"and a height above its top's thickness ({TABLE_TOP_THICKNESS_M} m)")
        center, size = (x, y, height / 2.0), (top_x, top_y, height)
    else:
        fields = _mapping(item, where, ("type", "position"), ("yaw_deg", "albedo"))
        x, y = _numbers(fields["position"], 2, f"{where}.position")
        center = (x, y, CHAIR_HEIGHT_M / 2.0)
        size = (CHAIR_SEAT_SIZE_M[0], CHAIR_SEAT_SIZE_M[1], CHAIR_HEIGHT_M)
    yaw = math.radians(_number(fields.get("yaw_deg", 0.0), f"{where}.yaw_deg"))
    albedo = fields.get("albedo")
    if albedo is not None:
        albedo = _number(albedo, f"{where}.albedo", unit_range=True)
    return Obstacle(kind, center, size, yaw, albedo)


def parse_scenario(data: Any, source: str = "<scenario>") -> Scenario:
    """Build a :class:`Scenario` from already-loaded YAML data; errors are prefixed with ``source``."""
    try:
        top = _mapping(data, "", ("name", "room", "robot", "goal"), ("obstacles", "texture"))
        name = top["name"]
        if not isinstance(name, str) or not name:
            raise ScenarioError(f"name: expected a non-empty string, got {name!r}")
        room = _mapping(top["room"], "room", ("size_m",), ("wall_height_m", "center_m"))
        size = _numbers(room["size_m"], 2, "room.size_m", positive=True)
        wall_height = _number(room.get("wall_height_m", 2.5), "room.wall_height_m", positive=True)
        center = _numbers(room.get("center_m", [0.0, 0.0]), 2, "room.center_m")
        robot = _mapping(top["robot"], "robot", ("x", "y"), ("yaw_deg",))
        start = (
            _number(robot["x"], "robot.x"),
            _number(robot["y"], "robot.y"),
            math.radians(_number(robot.get("yaw_deg", 0.0), "robot.yaw_deg")),
        )
        goal_map = _mapping(top["goal"], "goal", ("x", "y"))
        goal = (_number(goal_map["x"], "goal.x"), _number(goal_map["y"], "goal.y"))
        items = top.get("obstacles") or []
        if not isinstance(items, list):
            raise ScenarioError(f"obstacles: expected a list, got {type(items).__name__}")
        obstacles = tuple(_parse_obstacle(item, f"obstacles[{i}]") for i, item in enumerate(items))
        texture = top.get("texture", "ideal")
        if texture not in TEXTURES:
            raise ScenarioError(f"texture: expected one of {TEXTURES}, got {texture!r}")
        scenario = Scenario(
            name, (size[0], size[1]), wall_height, start, goal, obstacles, (center[0], center[1]), texture
        )
        if not scenario.inside_room(start[0], start[1]):
            raise ScenarioError(f"robot: start ({start[0]}, {start[1]}) is outside the room")
        if not scenario.inside_room(goal[0], goal[1]):
            raise ScenarioError(f"goal: ({goal[0]}, {goal[1]}) is outside the room")
        return scenario
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file; raises :class:`ScenarioError` naming the bad field."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read scenario file ({exc.strerror or exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML ({exc})") from None
    return parse_scenario(data, str(path))


def _degrees(angle_rad: float) -> float:
    """``angle_rad`` in degrees, rounded to 10 significant digits (a file's ``30`` reads back as 30)."""
    return float(f"{math.degrees(angle_rad):.10g}")


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The YAML document of ``scenario`` (the module docstring's schema; :func:`parse_scenario` inverts it)."""
    obstacles: list[dict[str, Any]] = []
    for ob in scenario.obstacles:
        x, y, z = (float(v) for v in ob.center_m)
        if ob.type == "box":
            item: dict[str, Any] = {"type": "box", "center": [x, y, z], "size": [float(v) for v in ob.size_m]}
        elif ob.type == "cylinder":
            item = {"type": "cylinder", "center": [x, y], "radius": ob.radius_m, "height": float(ob.size_m[2])}
        elif ob.type == "table":
            item = {"type": "table", "position": [x, y], "size": [float(ob.size_m[0]), float(ob.size_m[1])],
                    "height": float(ob.size_m[2])}
        else:
            item = {"type": "chair", "position": [x, y]}
        if ob.type != "cylinder":
            item["yaw_deg"] = _degrees(ob.yaw_rad)
        if ob.albedo is not None:
            item["albedo"] = float(ob.albedo)
        obstacles.append(item)
    sx, sy = scenario.room_size_m
    room: dict[str, Any] = {"size_m": [float(sx), float(sy)], "wall_height_m": float(scenario.wall_height_m)}
    if tuple(scenario.room_center_m) != (0.0, 0.0):
        room["center_m"] = [float(v) for v in scenario.room_center_m]
    x, y, yaw = scenario.robot_start
    document: dict[str, Any] = {
        "name": scenario.name,
        "room": room,
        "robot": {"x": float(x), "y": float(y), "yaw_deg": _degrees(yaw)},
        "goal": {"x": float(scenario.goal[0]), "y": float(scenario.goal[1])},
        "obstacles": obstacles,
    }
    if scenario.texture != "ideal":
        document["texture"] = scenario.texture
    return document


def save_scenario(scenario: Scenario, path: str | Path, comment: str | None = None) -> Path:
    """Write ``scenario`` as a scenario YAML file (parent folders created); returns the path.

    ``comment``: optional text written as ``#`` lines at the top. :func:`load_scenario` reads the file
    back to an equal :class:`Scenario` (see the module docstring for the angles).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = scenario_to_dict(scenario)
    head = "".join(f"# {line}\n" for line in (comment or "").splitlines())
    lines = [f"name: {yaml.safe_dump(data['name'], default_flow_style=True).splitlines()[0]}"]
    for key in ("room", "robot", "goal"):
        lines.append(f"{key}: {_flow(data[key])}")
    lines.append("obstacles:" if data["obstacles"] else "obstacles: []")
    lines.extend(f"  - {_flow(item)}" for item in data["obstacles"])
    if "texture" in data:
        lines.append(f"texture: {data['texture']}")
    path.write_text(head + "\n".join(lines) + "\n", encoding="utf-8")
    return path


def with_texture(scenario: str | Path | None, texture: str, folder: str | Path) -> Path:
    """A copy of the scenario file (default: :func:`default_scenario_path`) with ``texture`` (one of
    :data:`TEXTURES`), saved as ``folder/<name>_<texture>.yaml``; returns its path."""
    from dataclasses import replace

    source = Path(scenario or default_scenario_path())
    room = replace(load_scenario(source), texture=texture)
    return save_scenario(room, Path(folder) / f"{source.stem}_{texture}.yaml",
                         comment=f"{source.name} with texture: {texture}")


def _flow(value: Any) -> str:
    """One YAML flow-style line (``{a: 1, b: [2, 3]}``), keys in insertion order."""
    return yaml.safe_dump(value, default_flow_style=True, sort_keys=False, width=10_000).strip()


def default_scenario_path() -> Path:
    """The installed ``share/gaze_nav/config/scenarios/paper.yaml``, else the source tree's copy.

    Looks in the ament index first (colcon / ``AMENT_PREFIX_PATH``), then under ``sys.prefix`` (a pip
    install into a venv), then in the source checkout this module was imported from.
    """
    relative = Path("config") / "scenarios" / "paper.yaml"
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("gaze_nav")) / relative)
    except Exception:  # not installed / no ament index: try the other places
        pass
    candidates.append(Path(sys.prefix) / "share" / "gaze_nav" / relative)
    source = Path(__file__).resolve().parents[2] / relative
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    return source
