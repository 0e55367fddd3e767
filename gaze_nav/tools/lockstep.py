"""The whole gaze_nav graph in this process, advanced in lockstep: same inputs, same numbers.

:class:`LockstepGraph` builds the five nodes (``kobian_bridge`` with the mock driver in
``lockstep: true`` mode, ``stereo_node``, ``occupancy_node``, ``planner_node``, ``gaze_node``) plus a
small probe node in one ``SingleThreadedExecutor`` of its own ``Context``, with the parameters file
(``config/gaze_nav.yaml``) and per-run overrides (scenario, strategy, seed, walking). The probe
publishes the scenario's goal once on ``/goal_pose`` (latched) and listens to ``/planner/path``,
``/gaze/path_entropy`` and ``/gaze/target``.

One :meth:`LockstepGraph.iteration` is one paper iteration, the occupancy node's (its
``iteration_period_s`` is set to the run's ``iteration_period_s``, the bridge's ``camera_rate_hz`` to the
run's ``camera_rate_hz``; their product, an integer, is the number of stereo pairs an iteration
integrates):

1. advances the simulation by one iteration, in substeps of at most ``substep_s`` (the neck moves at its
   speed limit, the base walks along the current path, collision ground truth is kept); the bridge
   renders a stereo pair every ``1 / camera_rate_hz``, and each pair is processed by the stereo node and
   integrated by the occupancy node before the simulation goes on (explicit conditions, never a sleep).
   The last pair of the iteration reaches the occupancy node's iteration boundary and closes the
   iteration: the map (grid, entropy, voxels and its transform) is published, stamped with that pair's
   stamp. The first iteration is a single step and a single pair: nothing moves before the first map
   (no path, no target), and the occupancy node publishes its first cloud at once;
2. spins the executor until the chain has processed that map, each stage on an explicit condition on
   the messages (node counters only to know that a stage rejected its input): the planner's
   ``/planner/path`` with ``header.stamp`` equal to the map's stamp (a new path, the previous one
   restamped, or an empty one), the gaze node's evaluation of the iteration (``/gaze/path_entropy``
   received) and, on decision iterations, ``/gaze/target`` and the bridge taking it (with ``walk``: the
   bridge also took the new path; and a recovery's turn request answered by the planner's turn-in-place path). Only then
does the next iteration step the simulation.

Determinism: the simulator's image noise and the random-gaze baseline are seeded by ``seed``; the
planner's CPU-time budget (``max_planning_time_s``) and its transform wait are raised to their
maxima so that machine load cannot change a search (its ``max_expansions`` still bounds it). Two runs
with the same settings give identical :class:`IterationRecord` series.

A stage that does not complete within ``stage_timeout_s`` (wall time) raises :class:`LockstepError`
naming the stage and the node counters, instead of hanging.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gaze_nav.geometry import quat_to_matrix, yaw_of

__all__ = [
    "LockstepError",
    "LockstepGraph",
    "LockstepSettings",
    "IterationRecord",
    "path_poses_from_msg",
]

#: Node order of construction (the bridge first: it owns the robot, the cameras and the transforms).
NODE_ORDER = ("kobian_bridge", "stereo_node", "occupancy_node", "planner_node", "gaze_node")

#: Parameter overrides that make a run independent of wall-clock time (see the module docstring).
DETERMINISM_OVERRIDES: Mapping[str, Mapping[str, Any]] = {
    "planner_node": {"max_planning_time_s": 10.0, "transform_wait_s": 10.0},
}


class LockstepError(RuntimeError):
    """A stage of the chain did not complete for an iteration; the message names it and the counters."""


@dataclass(frozen=True)
class LockstepSettings:
    """One lockstep run.

    Attributes:
        scenario: scenario file (None: the installed ``paper.yaml``).
        strategy: gaze strategy (``active``, ``target``, ``random``, ``info_gain``); None: the parameters file's.
        seed: seed of the simulator's image noise and of the random-gaze baseline.
        walk: the simulated robot walks along the planned path.
        iteration_period_s: simulated time per iteration [s] (the occupancy node's ``iteration_period_s``).
        camera_rate_hz: the bridge's stereo rate [Hz]; ``iteration_period_s * camera_rate_hz`` pairs per
            iteration (an integer).
        substep_s: longest simulation substep [s] (neck and base motion, collision checks); a camera frame
            period is never exceeded.
        config: the parameters file (None: ``config/gaze_nav.yaml``, installed or source tree).
        overrides: extra per-node parameter overrides ``{node: {name: value}}`` (applied last). A standing run
            (``walk`` false) plans the paper's way, with the planner's known-space gate off (``known_radius_m``
            0) unless overridden here.
        domain_id: ROS domain of the run's context (None: ``ROS_DOMAIN_ID``, else 0).
        stage_timeout_s: wall time a stage may take before :class:`LockstepError` [s].
    """

    scenario: Path | None = None
    strategy: str | None = None
    seed: int = 0
    walk: bool = False
    iteration_period_s: float = 1.0
    camera_rate_hz: float = 5.0
    substep_s: float = 0.05
    config: Path | None = None
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    domain_id: int | None = None
    stage_timeout_s: float = 60.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.iteration_period_s) and self.iteration_period_s > 0.0):
            raise ValueError(f"iteration_period_s must be positive, got {self.iteration_period_s}")
        if not (math.isfinite(self.camera_rate_hz) and 0.1 <= self.camera_rate_hz <= 120.0):
            raise ValueError(f"camera_rate_hz must be in [0.1, 120] (the bridge's range), got {self.camera_rate_hz}")
        pairs = self.iteration_period_s * self.camera_rate_hz
        if round(pairs) < 1 or abs(pairs - round(pairs)) > 1e-6:
            raise ValueError(f"iteration_period_s x camera_rate_hz must be a whole number of stereo pairs >= 1, "
                             f"got {self.iteration_period_s:g} s x {self.camera_rate_hz:g} Hz = {pairs:g}")
        if not (math.isfinite(self.substep_s) and self.substep_s > 0.0):
            raise ValueError(f"substep_s must be positive, got {self.substep_s}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")

    @property
    def pairs_per_iteration(self) -> int:
        """Stereo pairs rendered and integrated per iteration (after the first, which has one)."""
        return round(self.iteration_period_s * self.camera_rate_hz)

    def node_overrides(self, scenario: Path) -> dict[str, dict[str, Any]]:
        """Per-node parameter overrides of this run (on top of the parameters file)."""
        out: dict[str, dict[str, Any]] = {name: {} for name in NODE_ORDER}
        out["kobian_bridge"].update(
            driver="mock",
            lockstep=True,
            scenario=str(scenario),
            walk=bool(self.walk),
            noise_seed=int(self.seed),
            camera_rate_hz=float(self.camera_rate_hz),
        )
        out["occupancy_node"]["iteration_period_s"] = float(self.iteration_period_s)
        out["gaze_node"]["random_seed"] = int(self.seed)
        if not self.walk:  # a robot that does not walk has nothing to gate: the paper's standing experiment
            out["planner_node"]["known_radius_m"] = 0.0
        if self.strategy is not None:
            out["gaze_node"]["strategy"] = self.strategy
        for source in (DETERMINISM_OVERRIDES, self.overrides):
            for node, values in source.items():
                out.setdefault(node, {}).update(values)
        return out


@dataclass(frozen=True, eq=False)
class IterationRecord:
    """What one iteration produced (all poses in odom).

    Attributes:
        index: 1-based iteration number (= the occupancy and gaze nodes' iteration numbers).
        stamp_ns: the map's stamp [ns] = the stamp of the iteration's last stereo pair.
        pairs: stereo pairs integrated into the map during this iteration.
        path_entropy_bits: ``/gaze/path_entropy`` of this iteration [bit per cell], NaN if none.
        path_poses: (N, 3) x [m], y [m], yaw [rad] of the path planned on this iteration's map (N = 0 for
            an empty path); None when the planner published nothing for it.
        plan_status: the planner's status (``reached``, ``no_path``, ... from its diagnostics) or a reason
            nothing came.
        plan_reason: the planner's reason text.
        gaze_target: the ``/gaze/target`` decided on this iteration (x, y, z) [m], or None.
        gaze_source: what the target came from (``candidate``, ``goal``, ``random``, ...), or None.
        base_pose: ground-truth base (x, y, yaw) at the stamp.
        neck_angles: ground-truth neck (yaw, pitch) [rad] at the stamp.
        collided: the simulator's ground truth: the footprint has overlapped an obstacle so far.
        reached_goal: the simulator's ground truth: the base is within 0.3 m of the goal.
        swept_entropy_bits: the gaze node's mean cell entropy over the path's swept footprint this iteration
            [bit per cell] (``GazeNode.last_swept_entropy_bits``), NaN if none.
        decision_time_s: wall time of the gaze node's decision on this iteration [s] (a strategy's
            decision, not a recovery's), None if none; wall time, so not part of :meth:`same_numbers`.
    """

    index: int
    stamp_ns: int
    pairs: int
    path_entropy_bits: float
    path_poses: np.ndarray | None
    plan_status: str
    plan_reason: str
    gaze_target: tuple[float, float, float] | None
    gaze_source: str | None
    base_pose: tuple[float, float, float]
    neck_angles: tuple[float, float]
    collided: bool
    reached_goal: bool
    swept_entropy_bits: float = math.nan
    decision_time_s: float | None = None

    def same_numbers(self, other: IterationRecord) -> bool:
        """True when both records hold identical values (NaN equal to NaN)."""
        def same(a: Any, b: Any) -> bool:
            if a is None or b is None:
                return a is b
            return bool(np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float), equal_nan=True))

        return (self.index == other.index and self.stamp_ns == other.stamp_ns and self.pairs == other.pairs
                and same(self.path_entropy_bits, other.path_entropy_bits)
                and same(self.swept_entropy_bits, other.swept_entropy_bits)
                and same(self.path_poses, other.path_poses) and self.plan_status == other.plan_status
                and same(self.gaze_target, other.gaze_target) and self.gaze_source == other.gaze_source
                and same(self.base_pose, other.base_pose) and same(self.neck_angles, other.neck_angles)
                and self.collided == other.collided and self.reached_goal == other.reached_goal)


def path_poses_from_msg(msg: Any) -> np.ndarray:
    """(N, 3) x, y, yaw of a ``nav_msgs/Path``'s poses (in its frame)."""
    rows = []
    for stamped in msg.poses:
        p, q = stamped.pose.position, stamped.pose.orientation
        rows.append((p.x, p.y, yaw_of(quat_to_matrix(q.x, q.y, q.z, q.w))))
    return np.asarray(rows, dtype=float).reshape(-1, 3)


def default_config_path() -> Path:
    """``config/gaze_nav.yaml``: installed ``share/gaze_nav``, else the source tree's (as the bringup)."""
    from gaze_nav.tools.bringup import default_config_path as bringup_default

    return bringup_default()


def _ros_parameters(values: Mapping[str, Any]) -> list[Any]:
    from rclpy.parameter import Parameter

    return [Parameter(name, value=list(v) if isinstance(v, tuple) else v) for name, v in values.items()]


class _Probe:
    """The runner's own node: the goal publisher and what it listens to (messages kept in order)."""

    def __init__(self, context: Any, goal_xy_m: tuple[float, float], odom_frame: str) -> None:
        from geometry_msgs.msg import PointStamped, PoseStamped
        from nav_msgs.msg import Path as PathMsg
        from rclpy.node import Node
        from std_msgs.msg import Float32

        from gaze_nav.ros.qos import LATCHED_QOS, RELIABLE_QOS

        self.node = Node("gaze_nav_lockstep", context=context)
        self.paths: list[Any] = []
        self.entropies: list[float] = []
        self.targets: list[Any] = []
        self.node.create_subscription(PathMsg, "/planner/path", self.paths.append, LATCHED_QOS)
        self.node.create_subscription(Float32, "/gaze/path_entropy", lambda m: self.entropies.append(m.data),
                                      RELIABLE_QOS)
        self.node.create_subscription(PointStamped, "/gaze/target", self.targets.append, RELIABLE_QOS)
        self.goal_pub = self.node.create_publisher(PoseStamped, "/goal_pose", LATCHED_QOS)
        goal = PoseStamped()
        goal.header.frame_id = odom_frame  # stamp 0: a fixed goal, valid at any time
        goal.pose.position.x, goal.pose.position.y = float(goal_xy_m[0]), float(goal_xy_m[1])
        goal.pose.orientation.w = 1.0
        self.goal = goal


class LockstepGraph:
    """The five nodes and a probe in one executor, stepped iteration by iteration (see the module docstring).

    Use as a context manager (or call :meth:`close`)::

        with LockstepGraph(LockstepSettings(strategy="active", seed=3)) as graph:
            records = graph.run(20)
    """

    def __init__(self, settings: LockstepSettings | None = None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from gaze_nav.sim.scenario import default_scenario_path, load_scenario
        from gaze_nav.tools.bringup import load_node_class, odom_frame_of

        self.settings = settings = settings or LockstepSettings()
        scenario_path = Path(settings.scenario or default_scenario_path()).resolve()
        self.scenario = load_scenario(scenario_path)
        config = Path(settings.config or default_config_path()).resolve()
        if not config.is_file():
            raise FileNotFoundError(f"parameters file {config} does not exist")
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        domain_id = settings.domain_id
        if domain_id is None:
            domain_id = int(os.environ.get("ROS_DOMAIN_ID", "0"))
        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(args=["--ros-args", "--params-file", str(config)], context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: dict[str, Any] = {}
        self._closed = False
        self.records: list[IterationRecord] = []
        try:
            overrides = settings.node_overrides(scenario_path)
            for name in NODE_ORDER:
                node = load_node_class(name)(context=self.context,
                                             parameter_overrides=_ros_parameters(overrides[name]))
                self.nodes[name] = node
                self.executor.add_node(node)
            self.probe = _Probe(self.context, self.scenario.goal, odom_frame_of(config))
            self.executor.add_node(self.probe.node)
            self._connect()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------------------ accessors
    @property
    def bridge(self) -> Any:
        """The ``kobian_bridge`` node."""
        return self.nodes["kobian_bridge"]

    @property
    def simulator(self) -> Any:
        """The mock driver's :class:`gaze_nav.sim.world.Simulator` (ground truth)."""
        return self.bridge.driver.simulator

    def counters(self, name: str) -> dict[str, Any]:
        """The ``/diagnostics`` counters and values of node ``name`` (its ``Health.snapshot()``)."""
        return self.nodes[name].health.snapshot()

    def _count(self, name: str, key: str) -> int:
        return int(self.counters(name).get(key, 0))

    def _count_prefix(self, name: str, prefix: str) -> int:
        return sum(int(v) for k, v in self.counters(name).items() if k.startswith(prefix) and isinstance(v, int))

    # ------------------------------------------------------------------------------ spinning
    def _spin_until(self, predicate: Callable[[], bool], stage: str) -> None:
        """Process callbacks until ``predicate()`` holds; :class:`LockstepError` after the stage timeout."""
        deadline = time.monotonic() + self.settings.stage_timeout_s
        while not predicate():
            self._check_alone()
            if time.monotonic() > deadline:
                raise LockstepError(f"iteration {len(self.records) + 1}: {stage} did not happen within "
                                    f"{self.settings.stage_timeout_s:g} s; {self._describe()}")
            self.executor.spin_once(timeout_sec=0.05)

    def _check_alone(self) -> None:
        """:class:`LockstepError` when more maps were made than this run's bridge rendered frames: a
        second graph in the same ROS domain is mixing its messages into this run."""
        frames = self._count("kobian_bridge", "frames")
        clouds = self._count("occupancy_node", "clouds_integrated") + self._count("occupancy_node", "clouds_dropped")
        maps, gazed = self._count("occupancy_node", "iterations"), self.nodes["gaze_node"].iterations
        if gazed > maps or maps > clouds or clouds > frames:
            raise LockstepError(f"another gaze_nav graph runs in ROS domain {self.domain_id} ({frames} frames "
                                f"rendered, {clouds} clouds, {maps} maps, {gazed} gaze iterations): its "
                                "messages mix into this run; use another domain")

    def _describe(self) -> str:
        keys = {
            "stereo_node": ("pairs_processed", "pairs_dropped", "rejected"),
            "occupancy_node": ("clouds_integrated", "clouds_dropped", "clouds_pending", "iterations", "rejected"),
            "planner_node": ("grids", "plans", "plans_failed", "rejected", "last_reason"),
            "gaze_node": ("iterations", "evaluations", "path_entropy_published", "decisions", "rejected"),
            "kobian_bridge": ("frames", "gaze_targets", "paths", "rejected"),
        }
        parts = []
        for name, names in keys.items():
            snap = self.counters(name)
            parts.append(f"{name}: " + ", ".join(f"{k}={snap.get(k, 0)}" for k in names))
        parts.append(f"probe: paths={len(self.probe.paths)}, entropies={len(self.probe.entropies)}, "
                     f"targets={len(self.probe.targets)}")
        return "; ".join(parts)

    def _connect(self) -> None:
        """Wait until every subscription of the chain is matched, then until the goal has arrived."""
        wanted = {  # topic -> subscribers expected (the probe included where it listens)
            "/stereo/left/image_rect": 1, "/stereo/right/image_rect": 1,
            "/stereo/left/camera_info": 1, "/stereo/right/camera_info": 1,
            "/kobian_bridge/transforms": 3, "/stereo/points": 1, "/occupancy/voxels": 1,
            "/occupancy/grid": 1, "/occupancy_node/transforms": 2,
            "/planner/path": 3 if self.settings.walk else 2, "/gaze/target": 2, "/gaze/path_entropy": 1,
            "/goal_pose": 2,
        }
        publishers = {
            "/stereo/points": [self.nodes["stereo_node"].points_pub],
            "/occupancy/voxels": [self.nodes["occupancy_node"].voxels_pub],
            "/occupancy/grid": [self.nodes["occupancy_node"].grid_pub],
            "/occupancy_node/transforms": [self.nodes["occupancy_node"].transform_pub],
            "/planner/path": [self.nodes["planner_node"].path_pub],
            "/gaze/target": [self.nodes["gaze_node"].target_pub],
            "/gaze/path_entropy": [self.nodes["gaze_node"].entropy_pub],
            "/goal_pose": [self.probe.goal_pub],
        }

        def matched() -> bool:
            for topic, count in wanted.items():
                if self.probe.node.count_subscribers(topic) < count:
                    return False
                if any(pub.get_subscription_count() < count for pub in publishers.get(topic, ())):
                    return False
            return True

        self._spin_until(matched, "discovery (every subscription of the chain matched)")
        for topic in ("/occupancy/voxels", "/planner/path", "/kobian_bridge/transforms"):
            if self.probe.node.count_publishers(topic) > 1:
                raise LockstepError(f"another node publishes {topic} in ROS domain {self.domain_id}: a second "
                                    "gaze_nav graph would mix its messages into this run; use another domain")
        self.probe.goal_pub.publish(self.probe.goal)
        self._spin_until(lambda: self._count("planner_node", "goals") >= 1
                         and self._count("gaze_node", "goals") >= 1, "goal received by planner and gaze")

    # ------------------------------------------------------------------------------ stepping
    def _frame_substeps(self, frame_ns: int, sub_ns: int) -> list[int]:
        """The substeps [ns] of one camera frame period: ``sub_ns`` each, except the last, which is long
        enough to cross the bridge's early-frame tolerance (a tenth of the frame period) in one go, so
        that the frame is rendered at the very end of the period and not a substep before."""
        tolerance_ns = frame_ns // 10
        last = min(frame_ns, (tolerance_ns // sub_ns + 1) * sub_ns)
        steps, rest = [], frame_ns - last
        while rest > 0:
            steps.append(min(sub_ns, rest))
            rest -= steps[-1]
        return [*steps, last]

    def _transforms_delivered(self, stamp_ns: int) -> bool:
        """True when every consumer's transform history holds the bridge's transforms at ``stamp_ns``.

        Waiting for this after every substep keeps the consumers as up to date as a real-time run
        would: a burst of queued transforms behind a cloud would otherwise make the occupancy node
        see the cloud before the poses of its stamp.
        """
        cfg = self.bridge.config
        edges = ((cfg.odom_frame, cfg.base_frame), (cfg.base_frame, cfg.left_frame),
                 (cfg.base_frame, cfg.right_frame))
        for name in ("occupancy_node", "planner_node", "gaze_node"):
            history = self.nodes[name].history
            for parent, child in edges:
                latest = history.latest_stamp_ns(parent, child)
                if latest is None or latest < stamp_ns:
                    return False
        return True

    def _pair_done(self, before: Mapping[str, int]) -> bool:
        """The stereo node matched (or dropped) the pair, and the occupancy node integrated (or dropped)
        its cloud."""
        stereo = self._count("stereo_node", "pairs_processed") + self._count("stereo_node", "pairs_dropped")
        if stereo <= before["stereo"]:
            return False
        if self._count("stereo_node", "pairs_processed") <= before["pairs"]:
            return True  # rejected by the stereo node: no cloud
        return (self._count("occupancy_node", "clouds_integrated") + self._count("occupancy_node", "clouds_dropped")
                > before["clouds"])

    def _pair_counts(self) -> dict[str, int]:
        return {"stereo": self._count("stereo_node", "pairs_processed") + self._count("stereo_node", "pairs_dropped"),
                "pairs": self._count("stereo_node", "pairs_processed"),
                "clouds": self._count("occupancy_node", "clouds_integrated")
                + self._count("occupancy_node", "clouds_dropped")}

    def _advance(self) -> tuple[int, int, bool]:
        """Advance the simulation by one iteration, each rendered pair processed by stereo and occupancy
        before the next substep; returns the last pair's stamp, the clouds integrated, and whether that
        last pair closed the iteration (the occupancy node published a map stamped with it)."""
        index = len(self.records) + 1
        bridge = self.bridge
        frame_ns = self.bridge.config.frame_period_ns
        if self.records:
            pairs = self.settings.pairs_per_iteration
            frame_steps = self._frame_substeps(frame_ns, round(self.settings.substep_s * 1e9))
        else:  # one step of an iteration period, one pair at its end
            pairs, frame_steps = 1, [frame_ns * self.settings.pairs_per_iteration]
        start_ns = self.simulator.time_ns
        integrated0 = self._count("occupancy_node", "clouds_integrated")
        maps0 = self._count("occupancy_node", "iterations")
        stamp, rendered, closed_by = start_ns, 0, None
        for _ in range(pairs):
            for dt_ns in frame_steps:
                sets, frames = self._count("kobian_bridge", "transform_sets"), self._count("kobian_bridge", "frames")
                before = self._pair_counts()
                stamp = bridge.step(dt_ns * 1e-9)
                if self._count("kobian_bridge", "transform_sets") > sets:
                    self._spin_until(lambda s=stamp: self._transforms_delivered(s),
                                     "the robot's transforms reaching occupancy, planner and gaze")
                if self._count("kobian_bridge", "frames") > frames:
                    rendered += 1
                    self._spin_until(lambda b=before: self._pair_done(b),
                                     f"stereo and occupancy processing pair {rendered} (stamp {stamp})")
                    if self._count("occupancy_node", "iterations") > maps0 and closed_by is None:
                        closed_by = rendered
        expected = start_ns + pairs * sum(frame_steps)
        if rendered != pairs or stamp != expected:
            raise LockstepError(f"iteration {index}: the bridge rendered {rendered} stereo pairs ending at {stamp} "
                                f"(expected {pairs}, the last at {expected})")
        maps = self._count("occupancy_node", "iterations") - maps0
        if maps > 1 or (maps == 1 and closed_by != pairs):
            raise LockstepError(f"iteration {index}: the occupancy node closed {maps} iterations, the first at "
                                f"pair {closed_by} of {pairs}: its iteration_period_s does not match the run's "
                                f"{self.settings.iteration_period_s:g} s")
        return int(stamp), self._count("occupancy_node", "clouds_integrated") - integrated0, maps == 1

    def iteration(self) -> IterationRecord:
        """One iteration: advance the simulation, then wait for the whole chain (module docstring)."""
        from gaze_nav.conversions.time import stamp_to_ns

        index = len(self.records) + 1
        before = {
            "planner_rejected": self._count("planner_node", "rejected"),
            "evaluations": self._count("gaze_node", "evaluations"),
            "gaze_dropped": self._count("gaze_node", "rejected.map_transform"),
            "entropy_published": self._count("gaze_node", "path_entropy_published"),
            "decisions": self._count("gaze_node", "decisions"),
            "turns": self._count("planner_node", "turns_in_place"),
            "paths": len(self.probe.paths),
            "entropies": len(self.probe.entropies),
            "targets": len(self.probe.targets),
        }
        stamp_ns, pairs, mapped = self._advance()
        path_poses, status, reason = None, "no_map", "the iteration's last cloud was not integrated"
        entropy, target, source, swept, decision_time = math.nan, None, None, math.nan, None
        if mapped:
            def planned() -> bool:
                return self._path_for(stamp_ns, before["paths"]) is not None or (
                    self._count("planner_node", "rejected") > before["planner_rejected"])

            self._spin_until(planned, "planner_node publishing the path planned on the map")
            path_msg = self._path_for(stamp_ns, before["paths"])
            if path_msg is not None:
                path_poses = path_poses_from_msg(path_msg)
                snap = self.counters("planner_node")  # diagnostics only: the status of the last plan
                status, reason = str(snap.get("last_status", "unknown")), str(snap.get("last_reason", ""))
                self._spin_until(lambda: self._count("gaze_node", "evaluations") > before["evaluations"]
                                 or self._count("gaze_node", "rejected.map_transform") > before["gaze_dropped"],
                                 "gaze_node evaluating the iteration")
                published = self._count("gaze_node", "path_entropy_published") - before["entropy_published"]
                self._spin_until(lambda: len(self.probe.entropies) >= before["entropies"] + published,
                                 "/gaze/path_entropy arriving")
                if published:
                    entropy = float(self.probe.entropies[-1])
                gaze = self.nodes["gaze_node"]
                if self._count("gaze_node", "evaluations") > before["evaluations"]:
                    swept = float(gaze.last_swept_entropy_bits)
                decided = self._count("gaze_node", "decisions") - before["decisions"]
                if decided:
                    self._spin_until(lambda: self._target_for(stamp_ns, before["targets"]) is not None,
                                     "/gaze/target arriving")
                    self._spin_until(self._bridge_took_targets, "kobian_bridge taking the gaze target")
                    msg = self._target_for(stamp_ns, before["targets"])
                    target = (float(msg.point.x), float(msg.point.y), float(msg.point.z))
                    decision = gaze.last_decision
                    source = None if decision is None else str(decision.source)
                    decision_time = gaze.last_decision_time_s
                # a recovery turn request (no path, the way blocked beyond the neck): the planner answers it
                # with a turn-in-place path of the same stamp before the simulation goes on
                self._spin_until(lambda: self._count("planner_node", "turn_requests")
                                 >= self._count("gaze_node", "turn_requests"), "planner_node taking the turn request")
                turned = self._count("planner_node", "turns_in_place") - before["turns"]
                self._spin_until(lambda: sum(stamp_to_ns(m.header.stamp) == stamp_ns
                                             for m in self.probe.paths[before["paths"]:]) >= 1 + turned,
                                 "the turn-in-place path arriving")
                if self.settings.walk:
                    self._spin_until(self._bridge_took_paths, "kobian_bridge taking the path")
            else:
                snap = self.counters("planner_node")
                status, reason = "rejected", str(snap.get("last_reason", "the planner rejected the map"))
        sim = self.simulator
        record = IterationRecord(
            index=index, stamp_ns=stamp_ns, pairs=pairs, path_entropy_bits=entropy, path_poses=path_poses,
            plan_status=status, plan_reason=reason, gaze_target=target, gaze_source=source,
            base_pose=sim.base_pose, neck_angles=sim.neck_angles, collided=bool(sim.collided),
            reached_goal=bool(sim.reached_goal()), swept_entropy_bits=swept, decision_time_s=decision_time,
        )
        self.records.append(record)
        return record

    def _path_for(self, stamp_ns: int, start: int) -> Any | None:
        from gaze_nav.conversions.time import stamp_to_ns

        for msg in reversed(self.probe.paths[start:]):
            if stamp_to_ns(msg.header.stamp) == stamp_ns:
                return msg
        return None

    def _target_for(self, stamp_ns: int, start: int) -> Any | None:
        from gaze_nav.conversions.time import stamp_to_ns

        for msg in reversed(self.probe.targets[start:]):
            if stamp_to_ns(msg.header.stamp) == stamp_ns:
                return msg
        return None

    def _bridge_took_targets(self) -> bool:
        taken = self._count("kobian_bridge", "gaze_targets") + self._count_prefix("kobian_bridge",
                                                                                  "rejected.gaze_")
        return taken >= self._count("gaze_node", "decisions")

    def _bridge_took_paths(self) -> bool:
        taken = self._count("kobian_bridge", "paths") + self._count_prefix("kobian_bridge", "rejected.path_")
        return taken >= len(self.probe.paths)

    def run(self, iterations: int,
            progress: Callable[[IterationRecord], None] | None = None) -> list[IterationRecord]:
        """Run ``iterations`` more iterations; returns all records so far. ``progress(record)`` after each."""
        for _ in range(iterations):
            record = self.iteration()
            if progress is not None:
                progress(record)
        return list(self.records)

    # ------------------------------------------------------------------------------ teardown
    def close(self) -> None:
        """Destroy nodes → executor → shutdown the context (idempotent)."""
        import rclpy

        if self._closed:
            return
        self._closed = True
        probe = getattr(self, "probe", None)
        built = list(self.nodes.values()) + ([probe.node] if probe is not None else [])
        for node in reversed(built):
            try:
                self.executor.remove_node(node)
            except Exception:
                pass
            node.destroy_node()
        self.nodes.clear()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
        self.context.destroy()

    def __enter__(self) -> LockstepGraph:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def run_lockstep(settings: LockstepSettings, iterations: int,
                 progress: Callable[[IterationRecord], None] | None = None
                 ) -> tuple[list[IterationRecord], Any]:
    """Build a graph, run ``iterations`` iterations, close it; returns the records and the scenario."""
    with LockstepGraph(settings) as graph:
        records = graph.run(iterations, progress)
        return records, graph.scenario
