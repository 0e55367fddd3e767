"""The whole gaze_nav graph in this process, advanced in lockstep: same inputs, same numbers.

:class:`LockstepGraph` builds the five nodes (``kobian_bridge`` with the mock driver in
``lockstep: true`` mode, ``stereo_node``, ``occupancy_node``, ``planner_node``, ``gaze_node``) plus a
small probe node in one ``SingleThreadedExecutor`` of its own ``Context``, with the parameters file
(``config/gaze_nav.yaml``) and per-run overrides (scenario, strategy, seed, walking). The probe
publishes the scenario's goal once on ``/goal_pose`` (latched) and listens to ``/planner/path``,
``/gaze/path_entropy`` and ``/gaze/target``.

One :meth:`LockstepGraph.update` (one paper "iteration"):

1. advances the simulation by ``update_period_s`` in substeps of ``substep_s`` (the neck moves at its
   speed limit, the base walks along the current path, collision ground truth is kept); the camera
   rate is set to one frame per update, so exactly **one** stereo pair is rendered, at the end;
2. spins the executor until the chain has processed that pair, each stage on an explicit condition
   (node counters and received messages with the pair's stamp, never a sleep): the stereo node
   matched it, the occupancy node integrated it, the planner published the path planned on that grid
   (possibly empty, with its reason), the gaze node evaluated the map update (``/gaze/path_entropy``
   received) and, on decision updates, published ``/gaze/target`` and the bridge took it (with
   ``walk``: the bridge also took the new path). Only then does the next update step the simulation.

Determinism: the simulator's image noise and the random-gaze baseline are seeded by ``seed``; the
planner's wall-clock budget (``max_planning_time_s``) and its transform wait are raised to their
maxima so that machine load cannot change a search (its ``max_expansions`` still bounds it). Two runs
with the same settings give identical :class:`UpdateRecord` series.

A stage that does not complete within ``stage_timeout_s`` (wall time) raises :class:`LockstepError`
naming the stage and the node counters, instead of hanging.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gaze_nav.geometry import quat_to_matrix, yaw_of

__all__ = [
    "LockstepError",
    "LockstepGraph",
    "LockstepSettings",
    "UpdateRecord",
    "path_poses_from_msg",
]

#: Node order of construction (the bridge first: it owns the robot, the cameras and the transforms).
NODE_ORDER = ("kobian_bridge", "stereo_node", "occupancy_node", "planner_node", "gaze_node")

#: Parameter overrides that make a run independent of wall-clock time (see the module docstring).
DETERMINISM_OVERRIDES: Mapping[str, Mapping[str, Any]] = {
    "planner_node": {"max_planning_time_s": 10.0, "transform_wait_s": 10.0},
}


class LockstepError(RuntimeError):
    """A stage of the chain did not complete for an update; the message names it and the counters."""


@dataclass(frozen=True)
class LockstepSettings:
    """One lockstep run.

    Attributes:
        scenario: scenario file (None: the installed ``paper.yaml``).
        strategy: gaze strategy (``active``, ``target``, ``random``); None: the parameters file's.
        seed: seed of the simulator's image noise and of the random-gaze baseline.
        walk: the simulated robot walks along the planned path.
        update_period_s: simulated time per update [s] (one stereo pair per update).
        substep_s: simulation substep inside an update [s] (neck and base motion, collision checks).
        config: the parameters file (None: ``config/gaze_nav.yaml``, installed or source tree).
        overrides: extra per-node parameter overrides ``{node: {name: value}}`` (applied last).
        domain_id: ROS domain of the run's context (None: ``ROS_DOMAIN_ID``, else 0).
        stage_timeout_s: wall time a stage may take before :class:`LockstepError` [s].
    """

    scenario: Path | None = None
    strategy: str | None = None
    seed: int = 0
    walk: bool = False
    update_period_s: float = 0.5
    substep_s: float = 0.05
    config: Path | None = None
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    domain_id: int | None = None
    stage_timeout_s: float = 60.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.update_period_s) and self.update_period_s > 0.0):
            raise ValueError(f"update_period_s must be positive, got {self.update_period_s}")
        if not (math.isfinite(self.substep_s) and 0.0 < self.substep_s <= self.update_period_s):
            raise ValueError(f"substep_s must be in (0, update_period_s], got {self.substep_s}")
        if not 1.0 / self.update_period_s >= 0.1:
            raise ValueError("update_period_s must be at most 10 s (the bridge's camera rate is >= 0.1 Hz)")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")

    def node_overrides(self, scenario: Path) -> dict[str, dict[str, Any]]:
        """Per-node parameter overrides of this run (on top of the parameters file)."""
        out: dict[str, dict[str, Any]] = {name: {} for name in NODE_ORDER}
        out["kobian_bridge"].update(
            driver="mock",
            lockstep=True,
            scenario=str(scenario),
            walk=bool(self.walk),
            noise_seed=int(self.seed),
            camera_rate_hz=1.0 / self.update_period_s,
        )
        out["gaze_node"]["random_seed"] = int(self.seed)
        if self.strategy is not None:
            out["gaze_node"]["strategy"] = self.strategy
        for source in (DETERMINISM_OVERRIDES, self.overrides):
            for node, values in source.items():
                out.setdefault(node, {}).update(values)
        return out


@dataclass(frozen=True, eq=False)
class UpdateRecord:
    """What one update produced (all poses in odom).

    Attributes:
        index: 1-based update number (= the gaze node's map update number when nothing was dropped).
        stamp_ns: the stereo pair's (= map update's) stamp [ns].
        path_entropy_bits: ``/gaze/path_entropy`` of this map update [bit per cell], NaN if none.
        path_poses: (N, 3) x [m], y [m], yaw [rad] of the path planned on this map update (N = 0 for
            an empty path); None when the planner published nothing for it.
        plan_status: the planner's status (``reached``, ``no_path``, ...) or a reason nothing came.
        plan_reason: the planner's reason text.
        gaze_target: the ``/gaze/target`` decided on this update (x, y, z) [m], or None.
        gaze_source: what the target came from (``candidate``, ``goal``, ``random``, ...), or None.
        base_pose: ground-truth base (x, y, yaw) at the stamp.
        neck_angles: ground-truth neck (yaw, pitch) [rad] at the stamp.
        collided: the simulator's ground truth: the footprint has overlapped an obstacle so far.
        reached_goal: the simulator's ground truth: the base is within 0.3 m of the goal.
    """

    index: int
    stamp_ns: int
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

    def same_numbers(self, other: UpdateRecord) -> bool:
        """True when both records hold identical values (NaN equal to NaN)."""
        def same(a: Any, b: Any) -> bool:
            if a is None or b is None:
                return a is b
            return bool(np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float), equal_nan=True))

        return (self.index == other.index and self.stamp_ns == other.stamp_ns
                and same(self.path_entropy_bits, other.path_entropy_bits)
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
    """The five nodes and a probe in one executor, stepped update by update (see the module docstring).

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
        self.records: list[UpdateRecord] = []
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
                raise LockstepError(f"update {len(self.records) + 1}: {stage} did not happen within "
                                    f"{self.settings.stage_timeout_s:g} s; {self._describe()}")
            self.executor.spin_once(timeout_sec=0.05)

    def _check_alone(self) -> None:
        """:class:`LockstepError` when more maps were made than this run's bridge rendered frames: a
        second graph in the same ROS domain is mixing its messages into this run."""
        frames = self._count("kobian_bridge", "frames")
        clouds = self._count("occupancy_node", "clouds_integrated") + self._count("occupancy_node", "clouds_dropped")
        if self.nodes["gaze_node"].map_updates > clouds or clouds > frames:
            raise LockstepError(f"another gaze_nav graph runs in ROS domain {self.domain_id} ({frames} frames "
                                f"rendered, {clouds} clouds, {self.nodes['gaze_node'].map_updates} gaze map "
                                "updates): its messages mix into this run; use another domain")

    def _describe(self) -> str:
        keys = {
            "stereo_node": ("pairs_processed", "pairs_dropped", "rejected"),
            "occupancy_node": ("clouds_integrated", "clouds_dropped", "rejected"),
            "planner_node": ("grids", "plans", "plans_failed", "rejected", "last_reason"),
            "gaze_node": ("map_updates", "evaluations", "path_entropy_published", "decisions", "rejected"),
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
    def _substeps(self, period_ns: int, sub_ns: int) -> list[int]:
        """The substeps [ns] of one update: ``sub_ns`` each, except the last, which is long enough to
        cross the bridge's early-frame tolerance (a tenth of the frame period) in one go, so that the
        one frame of the update is rendered at its very end and not a substep before.

        The first update is a single step: nothing moves before the first map (no path, no target).
        """
        if not self.records:
            return [period_ns]
        tolerance_ns = period_ns // 10
        last = min(period_ns, (tolerance_ns // sub_ns + 1) * sub_ns)
        steps, rest = [], period_ns - last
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

    def _advance(self) -> int:
        """Advance the simulation by one update period; returns the stamp of the one pair rendered."""
        bridge = self.bridge
        frames = self._count("kobian_bridge", "frames")
        period_ns = round(self.settings.update_period_s * 1e9)
        sub_ns = round(self.settings.substep_s * 1e9)
        start_ns = self.simulator.time_ns
        for dt_ns in self._substeps(period_ns, sub_ns):
            sets = self._count("kobian_bridge", "transform_sets")
            stamp = bridge.step(dt_ns * 1e-9)
            if self._count("kobian_bridge", "transform_sets") > sets:
                self._spin_until(lambda s=stamp: self._transforms_delivered(s),
                                 "the robot's transforms reaching occupancy, planner and gaze")
        rendered = self._count("kobian_bridge", "frames") - frames
        if rendered != 1 or stamp != start_ns + period_ns:
            raise LockstepError(f"update {len(self.records) + 1}: the bridge rendered {rendered} stereo pairs "
                                f"(expected 1, at the end of the update, stamp {start_ns + period_ns})")
        return int(stamp)

    def update(self) -> UpdateRecord:
        """One update: advance the simulation, then wait for the whole chain (module docstring)."""
        index = len(self.records) + 1
        before = {
            "stereo": self._count("stereo_node", "pairs_processed") + self._count("stereo_node", "pairs_dropped"),
            "pairs": self._count("stereo_node", "pairs_processed"),
            "clouds": self._count("occupancy_node", "clouds_integrated"),
            "dropped": self._count("occupancy_node", "clouds_dropped"),
            "planner_rejected": self._count("planner_node", "rejected"),
            "evaluations": self._count("gaze_node", "evaluations"),
            "gaze_rejected_transform": self._count("gaze_node", "rejected.transform"),
            "entropy_published": self._count("gaze_node", "path_entropy_published"),
            "decisions": self._count("gaze_node", "decisions"),
            "paths": len(self.probe.paths),
            "entropies": len(self.probe.entropies),
            "targets": len(self.probe.targets),
        }
        stamp_ns = self._advance()

        def stereo_done() -> bool:
            return (self._count("stereo_node", "pairs_processed")
                    + self._count("stereo_node", "pairs_dropped")) > before["stereo"]

        self._spin_until(stereo_done, "stereo_node matching the pair")
        if self._count("stereo_node", "pairs_processed") > before["pairs"]:  # else: the pair was rejected
            self._spin_until(lambda: self._count("occupancy_node", "clouds_integrated") > before["clouds"]
                             or self._count("occupancy_node", "clouds_dropped") > before["dropped"],
                             "occupancy_node integrating the cloud")
        integrated = self._count("occupancy_node", "clouds_integrated") > before["clouds"]
        path_poses, status, reason = None, "no_map", "the cloud was not integrated"
        entropy, target, source = math.nan, None, None
        if integrated:
            def planned() -> bool:
                return self._path_for(stamp_ns, before["paths"]) is not None or (
                    self._count("planner_node", "rejected") > before["planner_rejected"])

            self._spin_until(planned, "planner_node publishing the path planned on the map")
            path_msg = self._path_for(stamp_ns, before["paths"])
            planner = self.nodes["planner_node"]
            if path_msg is not None:
                path_poses = path_poses_from_msg(path_msg)
                result = planner.last_result
                status = result.status.value if result is not None else "unknown"
                reason = result.reason if result is not None else ""
                self._spin_until(lambda: self._count("gaze_node", "evaluations") > before["evaluations"]
                                 or self._count("gaze_node", "rejected.transform")
                                 > before["gaze_rejected_transform"], "gaze_node evaluating the map update")
                published = self._count("gaze_node", "path_entropy_published") - before["entropy_published"]
                self._spin_until(lambda: len(self.probe.entropies) >= before["entropies"] + published,
                                 "/gaze/path_entropy arriving")
                if published:
                    entropy = float(self.probe.entropies[-1])
                decided = self._count("gaze_node", "decisions") - before["decisions"]
                if decided:
                    self._spin_until(lambda: self._target_for(stamp_ns, before["targets"]) is not None,
                                     "/gaze/target arriving")
                    self._spin_until(self._bridge_took_targets, "kobian_bridge taking the gaze target")
                    msg = self._target_for(stamp_ns, before["targets"])
                    target = (float(msg.point.x), float(msg.point.y), float(msg.point.z))
                    decision = self.nodes["gaze_node"].last_decision
                    source = None if decision is None else str(decision.source)
                if self.settings.walk:
                    self._spin_until(self._bridge_took_paths, "kobian_bridge taking the path")
            else:
                snap = self.counters("planner_node")
                status, reason = "rejected", str(snap.get("last_reason", "the planner rejected the map"))
        sim = self.simulator
        record = UpdateRecord(
            index=index, stamp_ns=stamp_ns, path_entropy_bits=entropy, path_poses=path_poses,
            plan_status=status, plan_reason=reason, gaze_target=target, gaze_source=source,
            base_pose=sim.base_pose, neck_angles=sim.neck_angles, collided=bool(sim.collided),
            reached_goal=bool(sim.reached_goal()),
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

    def run(self, updates: int, progress: Callable[[UpdateRecord], None] | None = None) -> list[UpdateRecord]:
        """Run ``updates`` more updates; returns all records so far. ``progress(record)`` after each."""
        for _ in range(updates):
            record = self.update()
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


def run_lockstep(settings: LockstepSettings, updates: int,
                 progress: Callable[[UpdateRecord], None] | None = None) -> tuple[list[UpdateRecord], Any]:
    """Build a graph, run ``updates`` updates, close it; returns the records and the scenario."""
    with LockstepGraph(settings) as graph:
        records = graph.run(updates, progress)
        return records, graph.scenario


def entropy_series(records: Sequence[UpdateRecord]) -> list[float]:
    """The path-entropy series of a run [bit per cell] (NaN where an update had none)."""
    return [r.path_entropy_bits for r in records]
