"""Procedural rooms for the experiment, and the ground-truth shortest route of any scenario.

:func:`generate_room` draws a :class:`~gaze_nav.sim.scenario.Scenario` from a seed (a pure function of
it: same seed, same room); :func:`ground_truth_route` finds a scenario's shortest walkable route on the
simulator's ground truth. Pure numpy / scipy.

**Generator rules** (all lengths in metres, drawn in mm, angles in 0.1° steps, so that a room saved with
:func:`~gaze_nav.sim.scenario.save_scenario` reads back equal):

* a square room of side U(7, 9) (0.1 m steps), walls 2.5 m high; the robot starts at the odom origin
  facing +x (as in the shipped rooms);
* the goal 3–4 m from the start at a uniformly random bearing; the room's centre is the midpoint of
  start and goal shifted by up to ±0.5 m in x and y, so both stand well inside (the goal ≥ 0.35 m from
  the walls by construction; in practice ≥ 1 m);
* 4–12 obstacles from the shipped types: boxes (footprint 0.3–0.8 m, 0.3–1.2 m high, any yaw), chairs,
  cylinders (radius 0.1–0.3 m, 0.4–1.2 m high), tables (top 0.8–1.6 × 0.6–0.9 m at 0.70–0.76 m on four
  thin legs: ``type: table``) and low stools (cylinders of radius 0.15–0.20 m, 0.25–0.35 m high, written
  as ``type: cylinder``). About 40 % of the obstacles (at least one) stand near the straight segment from
  start to goal (along 25–85 % of it, up to 0.5 m to either side), the others anywhere in the room;
  stools stand 1.2–1.9 m from the start within ±25° of the goal's bearing (their footprint ≥ 1 m
  away: walking from the second iteration, the robot reaches one after the first gaze decision) and
  must be **invisible in the head's initial view** (neck level, both cameras: no pixel ray of the
  default :class:`~gaze_nav.sim.render.StereoRig` hits them; level cameras at 1.25 m with a 47° vertical field
  of view see the floor from ≈ 2.9 m, the top of a 0.3 m stool from ≈ 2.2 m), so only a gaze down finds
  them; a stool drawn where it is visible is drawn again;
* obstacles do not overlap (their footprints' bounding circles keep 5 cm apart), stay inside the walls,
  keep their footprint ≥ 0.55 m from the start (the robot can turn in place there: its 0.60 m square
  reaches 0.43 m from its centre) and ≥ 0.35 m from the goal;
* a room is accepted when at least one obstacle's footprint lies within 0.6 m of the straight
  start-goal segment, every stool is invisible, the start footprint is free and the room is
  :attr:`GroundTruthRoute.solvable`; otherwise it is drawn again from the same random stream.

**Ground truth.** A 5 cm grid over the room; each cell centre's clearance is its exact distance to the
nearest obstacle footprint (obstacles whose bottom is at or above the robot's 1.4 m height do not count;
a table counts with its whole top, as :meth:`~gaze_nav.sim.scene.Scene.footprint_overlaps`) or wall.
Two footprint models give two cell sets:

* the **route** uses the planner costmap's model, a disc of the footprint's inscribed radius (0.30 m):
  cells with clearance > 0.30 m. Its 8-connected shortest path (``scipy.sparse.csgraph.dijkstra``) from
  the start to the nearest cell within 0.3 m of the goal, shortened by string pulling (any-angle
  segments whose every point, sampled each 2 cm, keeps the clearance), gives ``length_m``: a lower bound
  of what any walk of the 0.60 m robot needs; ``time_s = length_m / velocity_mps`` (the planner's
  0.15 m/s, turning not counted);
* **solvable** uses the circumscribed disc (0.43 m): a route exists on which the square footprint,
  at any heading and turning anywhere, overlaps nothing (a sufficient condition, so every accepted room
  can really be walked). ``length_any_heading_m`` is that route's length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaze_nav.sim.scenario import Obstacle, Scenario
from gaze_nav.sim.scene import ROBOT_FOOTPRINT_M, ROBOT_HEIGHT_M

__all__ = [
    "GroundTruthRoute",
    "clearance_m",
    "describe_obstacle",
    "generate_room",
    "ground_truth_route",
    "overlapping_obstacles",
    "room_name",
    "stool_visible",
]

#: Room side range [m], obstacle count range (inclusive), goal distance range [m].
ROOM_SIDE_M = (7.0, 9.0)
OBSTACLE_COUNT = (4, 12)
GOAL_DISTANCE_M = (3.0, 4.0)
#: The goal keeps this far from the walls [m] (the issue's rule; satisfied by construction).
GOAL_WALL_MARGIN_M = 0.35
#: At least one obstacle footprint lies within this distance of the straight start-goal segment [m].
NEAR_SEGMENT_M = 0.6
#: Obstacle footprints keep this far from the start and from the goal [m].
START_CLEARANCE_M = 0.55
GOAL_CLEARANCE_M = 0.35
#: Ground-truth grid cell [m], goal tolerance [m] (the planner's and the simulator's), walking speed [m/s].
GT_RESOLUTION_M = 0.05
GOAL_TOLERANCE_M = 0.3
VELOCITY_MPS = 0.15
#: Footprint radii [m]: inscribed (the costmap's disc) and circumscribed (any heading) of the square.
INSCRIBED_RADIUS_M = ROBOT_FOOTPRINT_M / 2.0
CIRCUMSCRIBED_RADIUS_M = ROBOT_FOOTPRINT_M / math.sqrt(2.0)
#: Type weights of the drawn obstacles.
TYPE_WEIGHTS = {"box": 0.25, "chair": 0.2, "cylinder": 0.15, "table": 0.15, "stool": 0.25}
_SALT = 0x520037  # separates the room stream from other uses of the same seed
_MAX_ROOM_ATTEMPTS = 200
_MAX_PLACEMENT_TRIES = 60
_LOS_STEP_M = 0.02


def room_name(seed: int) -> str:
    """The name of generated room ``seed`` (also its file stem: ``room_<seed>.yaml``)."""
    return f"room_{int(seed)}"


# ------------------------------------------------------------------------------------------ clearance
def _obstacles_on_the_floor(scenario: Scenario) -> list[Obstacle]:
    return [ob for ob in scenario.obstacles if ob.bottom_m < ROBOT_HEIGHT_M]


def _footprint_distance(obstacle: Obstacle, points: np.ndarray) -> np.ndarray:
    """Distance [m] of points (N, 2) to an obstacle's footprint (0 inside)."""
    rel = points - np.asarray(obstacle.center_m[:2])
    if obstacle.type == "cylinder":
        return np.maximum(np.hypot(rel[:, 0], rel[:, 1]) - obstacle.radius_m, 0.0)
    c, s = math.cos(obstacle.yaw_rad), math.sin(obstacle.yaw_rad)
    lx, ly = c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]
    dx = np.maximum(np.abs(lx) - obstacle.size_m[0] / 2.0, 0.0)
    dy = np.maximum(np.abs(ly) - obstacle.size_m[1] / 2.0, 0.0)
    return np.hypot(dx, dy)


def _wall_distance(scenario: Scenario, points: np.ndarray) -> np.ndarray:
    half = np.asarray(scenario.room_size_m) / 2.0
    inside = half - np.abs(points - np.asarray(scenario.room_center_m))
    return np.min(inside, axis=1)


def clearance_m(scenario: Scenario, points: np.ndarray, walls: bool = True) -> np.ndarray:
    """Distance [m] from each point (N, 2) in odom to the nearest ground-truth obstacle footprint
    (obstacles whose bottom is below the robot's height) or, with ``walls``, wall; 0 inside an obstacle,
    negative outside the room."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    out = np.full(len(points), np.inf)
    for obstacle in _obstacles_on_the_floor(scenario):
        out = np.minimum(out, _footprint_distance(obstacle, points))
    if walls:
        out = np.minimum(out, _wall_distance(scenario, points))
    return out


def _segment_points(a: np.ndarray, b: np.ndarray, step_m: float = _LOS_STEP_M) -> np.ndarray:
    n = max(2, math.ceil(float(np.hypot(*(b - a))) / step_m) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return a[None, :] * (1.0 - t) + b[None, :] * t


# ------------------------------------------------------------------------------------------ route
@dataclass(frozen=True, eq=False)
class GroundTruthRoute:
    """A scenario's ground-truth shortest route (module docstring).

    Attributes:
        solvable: a route exists for the square footprint at any heading (circumscribed disc).
        length_m: shortest route with the inscribed-disc model [m] (``inf`` if none).
        time_s: ``length_m / velocity_mps`` [s].
        length_any_heading_m: shortest route with the circumscribed disc [m] (``inf`` if not solvable).
        waypoints: (N, 2) [m] the inscribed-disc route, start first, ending within the goal tolerance.
        straight_line_blocked: the straight start-goal segment passes within the inscribed radius of an
            obstacle footprint (walls not counted).
        nearest_obstacle_to_segment_m: smallest distance of an obstacle footprint to that segment [m].
        start_free: the robot's footprint at the start pose overlaps nothing.
        velocity_mps: the walking speed of ``time_s``.
    """

    solvable: bool
    length_m: float
    time_s: float
    length_any_heading_m: float
    waypoints: np.ndarray
    straight_line_blocked: bool
    nearest_obstacle_to_segment_m: float
    start_free: bool
    velocity_mps: float

    def as_dict(self) -> dict:
        """JSON-ready summary (lengths rounded to mm, times to 0.01 s; ``inf`` as None)."""
        def num(value: float, digits: int) -> float | None:
            return round(float(value), digits) if math.isfinite(value) else None

        return {
            "solvable": bool(self.solvable), "length_m": num(self.length_m, 3), "time_s": num(self.time_s, 2),
            "length_any_heading_m": num(self.length_any_heading_m, 3),
            "straight_line_blocked": bool(self.straight_line_blocked),
            "nearest_obstacle_to_segment_m": num(self.nearest_obstacle_to_segment_m, 3),
            "start_free": bool(self.start_free), "velocity_mps": self.velocity_mps,
            "waypoints": [[round(float(x), 3), round(float(y), 3)] for x, y in self.waypoints],
        }


def _grid(scenario: Scenario, resolution_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cell centres of a grid covering the room: xs (nx,), ys (ny,), clearance (ny, nx)."""
    cx, cy = scenario.room_center_m
    sx, sy = scenario.room_size_m
    nx, ny = max(1, int(sx // resolution_m)), max(1, int(sy // resolution_m))
    xs = cx - nx * resolution_m / 2.0 + (np.arange(nx) + 0.5) * resolution_m
    ys = cy - ny * resolution_m / 2.0 + (np.arange(ny) + 0.5) * resolution_m
    gx, gy = np.meshgrid(xs, ys)
    clearance = clearance_m(scenario, np.column_stack([gx.ravel(), gy.ravel()])).reshape(ny, nx)
    return xs, ys, clearance


def _shortest(free: np.ndarray, start_cell: tuple[int, int], targets: np.ndarray,
              resolution_m: float) -> list[tuple[int, int]] | None:
    """8-connected shortest cell path (row, col) from ``start_cell`` to any ``targets`` cell, or None."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    ny, nx = free.shape
    if not free[start_cell] or not np.any(targets & free):
        return None
    index = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, weights = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r0, r1 = max(0, -dr), ny - max(0, dr)
        c0, c1 = max(0, -dc), nx - max(0, dc)
        a = free[r0:r1, c0:c1] & free[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        rows.append(index[r0:r1, c0:c1][a])
        cols.append(index[r0 + dr:r1 + dr, c0 + dc:c1 + dc][a])
        weights.append(np.full(int(a.sum()), resolution_m * math.hypot(dr, dc)))
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    graph = coo_matrix((w, (r, c)), shape=(ny * nx, ny * nx)).tocsr()
    source = int(index[start_cell])
    dist, pred = dijkstra(graph, directed=False, indices=source, return_predecessors=True)
    goal_ids = index[targets & free]
    best = goal_ids[np.argmin(dist[goal_ids])]
    if not math.isfinite(dist[best]):
        return None
    cells = []
    node = int(best)
    while node != source and node >= 0:
        cells.append(divmod(node, nx))
        node = int(pred[node])
    cells.append(divmod(source, nx))
    return cells[::-1]


def _string_pull(scenario: Scenario, points: np.ndarray, radius_m: float) -> np.ndarray:
    """Greedy any-angle shortening of a polyline: from each kept point, jump to the farthest later point
    whose straight segment keeps ``clearance > radius_m`` everywhere (sampled each 2 cm)."""
    def visible(a: np.ndarray, b: np.ndarray) -> bool:
        return bool(np.all(clearance_m(scenario, _segment_points(a, b)) > radius_m))

    kept = [0]
    i = 0
    while i < len(points) - 1:
        j = i + 1
        while j + 1 < len(points) and visible(points[i], points[j + 1]):
            j += 1
        kept.append(j)
        i = j
    return points[kept]


def _route(scenario: Scenario, xs: np.ndarray, ys: np.ndarray, clearance: np.ndarray, radius_m: float,
           goal_tolerance_m: float, resolution_m: float) -> tuple[float, np.ndarray]:
    start = np.asarray(scenario.robot_start[:2], dtype=float)
    goal = np.asarray(scenario.goal, dtype=float)
    free = clearance > radius_m
    if clearance_m(scenario, start[None, :])[0] <= radius_m:
        return math.inf, np.zeros((0, 2))
    col = int(np.clip(np.searchsorted(xs, start[0]), 0, len(xs) - 1))
    row = int(np.clip(np.searchsorted(ys, start[1]), 0, len(ys) - 1))
    # the free cell nearest the start, among the 3 x 3 around it, that the start sees
    best = None
    for r in range(max(0, row - 2), min(len(ys), row + 2)):
        for c in range(max(0, col - 2), min(len(xs), col + 2)):
            d = math.hypot(xs[c] - start[0], ys[r] - start[1])
            if free[r, c] and (best is None or d < best[0]) and np.all(
                    clearance_m(scenario, _segment_points(start, np.array([xs[c], ys[r]]))) > radius_m):
                best = (d, (r, c))
    if best is None:
        return math.inf, np.zeros((0, 2))
    gx, gy = np.meshgrid(xs, ys)
    targets = np.hypot(gx - goal[0], gy - goal[1]) <= goal_tolerance_m
    cells = _shortest(free, best[1], targets, resolution_m)
    if cells is None:
        return math.inf, np.zeros((0, 2))
    points = np.array([start] + [(xs[c], ys[r]) for r, c in cells])
    pulled = _string_pull(scenario, points, radius_m)
    return float(np.sum(np.hypot(*np.diff(pulled, axis=0).T))), pulled


def ground_truth_route(scenario: Scenario, resolution_m: float = GT_RESOLUTION_M,
                       goal_tolerance_m: float = GOAL_TOLERANCE_M,
                       velocity_mps: float = VELOCITY_MPS) -> GroundTruthRoute:
    """The scenario's ground-truth shortest route and solvability (module docstring)."""
    from gaze_nav.sim.scene import Scene

    xs, ys, clearance = _grid(scenario, resolution_m)
    length, waypoints = _route(scenario, xs, ys, clearance, INSCRIBED_RADIUS_M, goal_tolerance_m, resolution_m)
    any_heading, _ = _route(scenario, xs, ys, clearance, CIRCUMSCRIBED_RADIUS_M, goal_tolerance_m, resolution_m)
    start = np.asarray(scenario.robot_start[:2], dtype=float)
    segment = _segment_points(start, np.asarray(scenario.goal, dtype=float))
    nearest = float(np.min(clearance_m(scenario, segment, walls=False)))
    start_free = not Scene.from_scenario(scenario).footprint_overlaps(*scenario.robot_start)
    return GroundTruthRoute(
        solvable=bool(math.isfinite(any_heading) and start_free), length_m=length,
        time_s=length / velocity_mps, length_any_heading_m=any_heading, waypoints=waypoints,
        straight_line_blocked=nearest <= INSCRIBED_RADIUS_M, nearest_obstacle_to_segment_m=nearest,
        start_free=start_free, velocity_mps=float(velocity_mps),
    )


def overlapping_obstacles(scenario: Scenario, poses: np.ndarray, size_m: float = ROBOT_FOOTPRINT_M) -> list[int]:
    """Indices of the obstacles the square footprint (side ``size_m``) overlaps somewhere along the poses
    (N, 3) x, y, yaw (swept each 2 cm / 2°, as the simulator), in the order first met; ``-1`` stands for
    a wall."""
    from gaze_nav.sim.scene import Scene

    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    samples = [poses[0]]
    for a, b in zip(poses[:-1], poses[1:], strict=True):
        delta = b - a
        delta[2] = math.atan2(math.sin(delta[2]), math.cos(delta[2]))
        n = max(1, math.ceil(math.hypot(delta[0], delta[1]) / 0.02), math.ceil(abs(delta[2]) / math.radians(2.0)))
        samples.extend(a + delta * (k / n) for k in range(1, n + 1))
    singles = [Scenario(scenario.name, scenario.room_size_m, scenario.wall_height_m, scenario.robot_start,
                        scenario.goal, (ob,), scenario.room_center_m) for ob in scenario.obstacles]
    scenes = [Scene.from_scenario(s) for s in singles]
    walls = Scene.from_scenario(Scenario(scenario.name, scenario.room_size_m, scenario.wall_height_m,
                                         scenario.robot_start, scenario.goal, (), scenario.room_center_m))
    found: list[int] = []
    for x, y, yaw in samples:
        for index, scene in enumerate(scenes):
            if index not in found and scene.footprint_overlaps(x, y, yaw, size_m=size_m):
                found.append(index)
        if -1 not in found and walls.footprint_overlaps(x, y, yaw, size_m=size_m):
            found.append(-1)
    return found


def describe_obstacle(scenario: Scenario, index: int) -> dict:
    """``{"index", "type", "height_m"}`` of obstacle ``index`` (``type`` ``stool`` for a cylinder at most
    0.35 m high, ``wall`` for index -1)."""
    if index < 0:
        return {"index": -1, "type": "wall", "height_m": float(scenario.wall_height_m)}
    ob = scenario.obstacles[index]
    kind = "stool" if ob.type == "cylinder" and ob.top_m <= 0.35 + 1e-9 else ob.type
    return {"index": int(index), "type": kind, "height_m": round(float(ob.top_m), 3)}


# ------------------------------------------------------------------------------------------ stools
def stool_visible(scenario: Scenario, index: int) -> bool:
    """True when obstacle ``index`` is hit by a pixel ray of either camera of the default rig in the
    head's initial view (robot at its start pose, neck level); the other obstacles are left out (no
    occlusion: a stool that is invisible alone is invisible in the room)."""
    from gaze_nav.sim.render import pixel_rays
    from gaze_nav.sim.scene import Scene
    from gaze_nav.sim.world import Simulator

    alone = Scenario(scenario.name, scenario.room_size_m, scenario.wall_height_m, scenario.robot_start,
                     scenario.goal, (scenario.obstacles[index],), scenario.room_center_m)
    simulator = Simulator(alone)
    scene = Scene.from_scenario(alone)
    for pose, camera in zip(simulator.camera_poses_odom(), (simulator.rig.left, simulator.rig.right),
                            strict=True):
        directions = pixel_rays(camera) @ np.asarray(pose)[:3, :3].T
        hits = scene.cast(np.asarray(pose)[:3, 3], directions)
        if np.any(hits.obstacle == 0):
            return True
    return False


# ------------------------------------------------------------------------------------------ generator
def _r(value: float, step: float = 0.001) -> float:
    """``value`` on a grid of ``step`` (mm by default), as a float that prints short."""
    return float(round(round(value / step) * step, 6))


def _draw_obstacle(rng: np.random.Generator, kind: str, x: float, y: float) -> Obstacle:
    yaw_deg = _r(rng.uniform(-180.0, 180.0), 0.1)
    yaw = math.radians(yaw_deg)
    if kind == "box":
        sx, sy, h = _r(rng.uniform(0.3, 0.8)), _r(rng.uniform(0.3, 0.8)), _r(rng.uniform(0.3, 1.2))
        return Obstacle("box", (x, y, h / 2.0), (sx, sy, h), yaw)
    if kind in ("cylinder", "stool"):
        radius = _r(rng.uniform(0.1, 0.3) if kind == "cylinder" else rng.uniform(0.15, 0.2))
        h = _r(rng.uniform(0.4, 1.2) if kind == "cylinder" else rng.uniform(0.25, 0.35))
        return Obstacle("cylinder", (x, y, h / 2.0), (2.0 * radius, 2.0 * radius, h), 0.0)
    if kind == "table":
        sx, sy, h = _r(rng.uniform(0.8, 1.6)), _r(rng.uniform(0.6, 0.9)), _r(rng.uniform(0.70, 0.76))
        return Obstacle("table", (x, y, h / 2.0), (sx, sy, h), yaw)
    from gaze_nav.sim.scenario import CHAIR_HEIGHT_M, CHAIR_SEAT_SIZE_M

    return Obstacle("chair", (x, y, CHAIR_HEIGHT_M / 2.0),
                    (CHAIR_SEAT_SIZE_M[0], CHAIR_SEAT_SIZE_M[1], CHAIR_HEIGHT_M), yaw)


def _bounding_radius(obstacle: Obstacle) -> float:
    return 0.5 * math.hypot(obstacle.size_m[0], obstacle.size_m[1])


def _draw_room(rng: np.random.Generator, seed: int) -> tuple[Scenario, list[int]]:
    """One candidate room and the indices of its stools."""
    side = _r(rng.uniform(*ROOM_SIDE_M), 0.1)
    distance = rng.uniform(GOAL_DISTANCE_M[0] + 0.005, GOAL_DISTANCE_M[1] - 0.005)
    bearing = math.radians(_r(rng.uniform(-180.0, 180.0), 0.1))
    goal = (_r(distance * math.cos(bearing)), _r(distance * math.sin(bearing)))
    centre = (_r(goal[0] / 2.0 + rng.uniform(-0.5, 0.5), 0.01), _r(goal[1] / 2.0 + rng.uniform(-0.5, 0.5), 0.01))
    start = np.zeros(2)
    goal_xy = np.asarray(goal)
    count = int(rng.integers(OBSTACLE_COUNT[0], OBSTACLE_COUNT[1] + 1))
    near = max(1, round(0.4 * count))
    kinds = list(TYPE_WEIGHTS)
    weights = np.array([TYPE_WEIGHTS[k] for k in kinds])
    half = side / 2.0
    empty = Scenario(room_name(seed), (side, side), 2.5, (0.0, 0.0, 0.0), goal, (), centre)
    placed: list[Obstacle] = []
    stools: list[int] = []
    for k in range(count):
        kind = kinds[int(rng.choice(len(kinds), p=weights / weights.sum()))]
        for _ in range(_MAX_PLACEMENT_TRIES):
            if kind == "stool":
                r = rng.uniform(1.2, 1.9)
                a = bearing + math.radians(rng.uniform(-25.0, 25.0))
                x, y = r * math.cos(a), r * math.sin(a)
            elif k < near:
                t, lateral = rng.uniform(0.25, 0.85), rng.uniform(-0.5, 0.5)
                x = t * goal[0] - lateral * math.sin(bearing)
                y = t * goal[1] + lateral * math.cos(bearing)
            else:
                x = centre[0] + rng.uniform(-half + 0.3, half - 0.3)
                y = centre[1] + rng.uniform(-half + 0.3, half - 0.3)
            obstacle = _draw_obstacle(rng, kind, _r(x), _r(y))
            xy = np.asarray(obstacle.center_m[:2])
            radius = _bounding_radius(obstacle)
            if _wall_distance(empty, xy[None, :])[0] < radius + 0.02:
                continue
            if _footprint_distance(obstacle, start[None, :])[0] < START_CLEARANCE_M:
                continue
            if _footprint_distance(obstacle, goal_xy[None, :])[0] < GOAL_CLEARANCE_M:
                continue
            if any(math.hypot(*(xy - np.asarray(o.center_m[:2]))) < radius + _bounding_radius(o) + 0.05
                   for o in placed):
                continue
            if kind == "stool":
                probe = Scenario(empty.name, empty.room_size_m, 2.5, empty.robot_start, goal, (obstacle,), centre)
                if stool_visible(probe, 0):
                    continue
                stools.append(len(placed))
            placed.append(obstacle)
            break
    return Scenario(room_name(seed), (side, side), 2.5, (0.0, 0.0, 0.0), goal, tuple(placed), centre), stools


def room_acceptable(scenario: Scenario, route: GroundTruthRoute) -> bool:
    """The generator's acceptance rules (module docstring) for a drawn room and its route."""
    start = np.asarray(scenario.robot_start[:2])
    distance = math.hypot(*(np.asarray(scenario.goal) - start))
    return (OBSTACLE_COUNT[0] <= len(scenario.obstacles) <= OBSTACLE_COUNT[1]
            and GOAL_DISTANCE_M[0] <= distance <= GOAL_DISTANCE_M[1]
            and scenario.inside_room(*scenario.goal, margin_m=GOAL_WALL_MARGIN_M)
            and route.nearest_obstacle_to_segment_m < NEAR_SEGMENT_M
            and route.start_free and route.solvable)


def generate_room(seed: int) -> Scenario:
    """Room ``seed`` (>= 0): a pure function of the seed (module docstring for the rules).

    Candidates are drawn from one random stream seeded by ``seed`` until one is acceptable
    (:func:`room_acceptable`); raises RuntimeError if none is within 200 draws (never seen).
    """
    if int(seed) < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    rng = np.random.default_rng([_SALT, int(seed)])
    for _ in range(_MAX_ROOM_ATTEMPTS):
        scenario, _stools = _draw_room(rng, int(seed))
        if room_acceptable(scenario, ground_truth_route(scenario)):
            return scenario
    raise RuntimeError(f"no acceptable room for seed {seed} in {_MAX_ROOM_ATTEMPTS} draws")
