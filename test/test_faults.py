"""Faults: nodes SIGKILLed and restarted, the camera stream paused, the clock jumping backwards.

Two kinds of test:

- **In process** (fast): occupancy, planner and gaze node in one executor, fed transforms and clouds by
  the test; the stamps jump 10 s back (a bag that loops, a simulator that restarts). The transform
  histories must reset and every node must process the new-time data, instead of failing forever.
- **Separate processes** (the bringup's command lines, :func:`gaze_nav.tools.bringup.node_command`),
  the paper scenario with walking: each node is SIGKILLed once at a seeded random time and started
  again with the same command line (the bringup's supervisor stops the whole graph when a child dies
  and has no restart, so the test restarts it itself), and the bridge is stopped (SIGSTOP) for 2 s:
  the camera stream stops and resumes. While the graph is silent, fresh subscribers must still get the
  latest map and path (transient local). Asserted from ``/diagnostics`` (the bridge reports the mock's
  ground truth ``collided`` and ``reached_goal``): every restarted node works again (its own counters
  grow), nothing else dies, the robot never collides and reaches the goal.

The default version kills the four downstream nodes and pauses the camera; ``--long-run`` also kills the
bridge (the simulated robot restarts from its start pose and its clock from zero, so the walk starts
over). ``GAZE_NAV_FAULT_SEED`` changes the seed. The harness (:class:`NodeProcesses`, :class:`Probe`) is
reused by the multi-host and long-run tests.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import pytest

from gaze_nav.tools.bringup import child_environment, node_command
from gaze_nav.tools.supervisor import ChildResult, Supervisor

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "gaze_nav.yaml"
PAPER = ROOT / "config" / "scenarios" / "paper.yaml"
NODES = ("kobian_bridge", "stereo_node", "occupancy_node", "planner_node", "gaze_node")

#: Camera rate of the process tests [Hz]. The mock advances simulated time by one frame period per
#: timer tick and renders one stereo pair per tick (~0.1 s here), so at 5 Hz simulated time keeps pace
#: with wall time on a loaded two-core machine (at 30 Hz it runs about 3x slower than wall time).
CAMERA_RATE_HZ = 5.0

#: The diagnostics counters that prove each node works: their sum grows only when the node did its job
#: (the planner's: every search, successful or not — whether the walk succeeds is asserted separately).
ACTIVITY = {
    "kobian_bridge": ("frames",),
    "stereo_node": ("pairs_processed",),
    "occupancy_node": ("clouds_integrated",),
    "planner_node": ("plans", "plans_failed"),
    "gaze_node": ("evaluations",),
}


# ------------------------------------------------------------------------------------------ harness
def _parse(value: str) -> Any:
    """A diagnostics KeyValue value as int, float or bool where it is one, else the string."""
    for convert in (int, float):
        try:
            return convert(value)
        except ValueError:
            pass
    return {"True": True, "False": False}.get(value, value)


@dataclass(frozen=True)
class Report:
    """One ``DiagnosticStatus`` as received: wall time [s, monotonic], node name, level, values."""

    t: float
    node: str
    level: int
    message: str
    values: Mapping[str, Any]


class Probe:
    """The test's own node (own Context in ``domain_id``): publishes the goal, records ``/diagnostics``.

    Everything runs on the caller's thread: :meth:`spin_until` / :meth:`spin_for` process callbacks.
    """

    def __init__(self, domain_id: int, goal_xy_m: tuple[float, float] | None = (3.0, 2.0),
                 name: str = "fault_probe") -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        from gaze_nav.ros.qos import LATCHED_QOS

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.reports: list[Report] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 100)
        if goal_xy_m is not None:
            goal = PoseStamped()
            goal.header.frame_id = "odom"
            goal.pose.position.x, goal.pose.position.y = goal_xy_m
            goal.pose.orientation.w = 1.0
            self.goal_pub = self.node.create_publisher(PoseStamped, "/goal_pose", LATCHED_QOS)
            self.goal_pub.publish(goal)

    def _on_diagnostics(self, msg: Any) -> None:
        now = time.monotonic()
        for status in msg.status:
            node = status.hardware_id or status.name.split(":")[0]
            values = {kv.key: _parse(kv.value) for kv in status.values}
            self.reports.append(Report(now, node, int.from_bytes(status.level, "little")
                                       if isinstance(status.level, bytes) else int(status.level),
                                       status.message, values))

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def latest(self, node: str, since: float = 0.0) -> Report | None:
        """The newest report of ``node`` received after ``since`` (monotonic), or None."""
        for report in reversed(self.reports):
            if report.node == node and report.t > since:
                return report
        return None

    def value(self, node: str, key: str, since: float = 0.0, default: Any = 0) -> Any:
        report = self.latest(node, since)
        return default if report is None else report.values.get(key, default)

    def series(self, node: str, keys: str | Sequence[str], since: float = 0.0) -> list[tuple[float, Any]]:
        """``(t, value)`` in every report of ``node`` after ``since`` that has ``keys`` (the sum of several)."""
        keys = (keys,) if isinstance(keys, str) else tuple(keys)
        return [(r.t, r.values[keys[0]] if len(keys) == 1 else sum(r.values[k] for k in keys))
                for r in self.reports if r.node == node and r.t > since and all(k in r.values for k in keys)]

    def fresh_latched(self, topics: Mapping[str, Any], timeout_s: float) -> dict[str, tuple[Any, float]]:
        """Subscribe each ``topic: type`` anew (transient local) and wait: ``topic -> (msg, seconds)``."""
        from gaze_nav.ros.qos import LATCHED_QOS

        started = time.monotonic()
        received: dict[str, tuple[Any, float]] = {}
        subscriptions = []
        for topic, msg_type in topics.items():
            def callback(msg: Any, topic: str = topic) -> None:
                received.setdefault(topic, (msg, time.monotonic() - started))
            subscriptions.append(self.node.create_subscription(msg_type, topic, callback, LATCHED_QOS))
        self.spin_until(lambda: len(received) == len(topics), timeout_s)
        for subscription in subscriptions:
            self.node.destroy_subscription(subscription)
        return received

    def close(self) -> None:
        import rclpy

        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)
        self.context.destroy()


def graph_overrides(walk: bool = True, camera_rate_hz: float = CAMERA_RATE_HZ,
                    scenario: Path = PAPER) -> dict[str, dict[str, Any]]:
    """Per-node overrides of the process tests (on top of ``config/gaze_nav.yaml``)."""
    overrides: dict[str, dict[str, Any]] = {name: {} for name in NODES}
    overrides["kobian_bridge"].update(scenario=str(scenario), walk=walk, camera_rate_hz=camera_rate_hz)
    return overrides


def graph_environment(domain_id: int, **extra: str) -> dict[str, str]:
    """The nodes' environment: the bringup's, this checkout's sources first, the test's domain."""
    env = child_environment({**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.update(extra)
    return env


class NodeProcesses:
    """The graph's nodes as child processes of a :class:`Supervisor`, each startable again after a kill.

    Args:
        log_dir: each instance writes ``<node>.<generation>.log`` here.
        overrides: per-node parameter overrides (``-p node:name:=value``).
        env: environment of every node, or per node (``{node: env}``) via ``env_of``.
        prefix_of: per-node argv prefix (e.g. ``["ip", "netns", "exec", "a"]``), default none.
    """

    def __init__(self, log_dir: Path, overrides: Mapping[str, Mapping[str, Any]], env: Mapping[str, str],
                 env_of: Mapping[str, Mapping[str, str]] | None = None,
                 prefix_of: Mapping[str, Sequence[str]] | None = None) -> None:
        self.log_dir = log_dir
        self.overrides = overrides
        self.env = env
        self.env_of = env_of or {}
        self.prefix_of = prefix_of or {}
        self.supervisor = Supervisor(sigint_timeout_s=5.0, sigterm_timeout_s=2.0)
        self.processes: dict[str, subprocess.Popen] = {}
        self.generation: dict[str, int] = {}
        self.killed: set[int] = set()
        self._logs: list[IO[str]] = []
        log_dir.mkdir(parents=True, exist_ok=True)

    def argv(self, name: str) -> list[str]:
        return [*self.prefix_of.get(name, ()), *node_command(name, CONFIG, self.overrides.get(name, {}))]

    def start(self, name: str) -> subprocess.Popen:
        generation = self.generation.get(name, -1) + 1
        self.generation[name] = generation
        log = open(self.log_dir / f"{name}.{generation}.log", "w", encoding="utf-8")
        self._logs.append(log)
        process = self.supervisor.start(f"{name}.{generation}", self.argv(name),
                                        env=self.env_of.get(name, self.env), stdout=log, stderr=log)
        self.processes[name] = process
        return process

    def signal(self, name: str, sig: signal.Signals) -> None:
        """Send ``sig`` to the current instance's process group."""
        os.killpg(self.processes[name].pid, sig)

    def kill(self, name: str) -> None:
        """SIGKILL the current instance of ``name`` and reap it."""
        process = self.processes[name]
        self.killed.add(process.pid)
        self.signal(name, signal.SIGKILL)
        process.wait(timeout=10.0)

    def unexpected_exits(self) -> list[str]:
        """Instances that exited without being killed by the test (``name (status)``)."""
        return [f"{name} (status {code})" for name, code in self.supervisor.poll()
                if self.supervisor.pids[name] not in self.killed]

    def log_tail(self, name: str, lines: int = 15) -> str:
        path = self.log_dir / f"{name}.{self.generation.get(name, 0)}.log"
        text = path.read_text(errors="replace").splitlines() if path.exists() else []
        return "\n".join(text[-lines:])

    def stop(self) -> list[ChildResult]:
        for name, process in self.processes.items():  # a paused instance must be able to stop
            if process.poll() is None:
                try:
                    self.signal(name, signal.SIGCONT)
                except ProcessLookupError:
                    pass
        try:
            return self.supervisor.stop()
        finally:
            for log in self._logs:
                log.close()


def rss_kib(pid: int) -> int | None:
    """Resident set size [KiB] of ``pid`` (``VmRSS`` in ``/proc/<pid>/status``), None if gone."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


# ------------------------------------------------------------------------------------ clock jump
S = 1_000_000_000
CAMERA_HEIGHT_M = 1.25


def _clock_jump_graph(ros: Any) -> dict[str, Any]:
    from geometry_msgs.msg import PoseStamped, TransformStamped
    from nav_msgs.msg import Path as PathMsg
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import Float32

    from gaze_nav.nodes.gaze_node import GazeNode
    from gaze_nav.nodes.occupancy_node import OccupancyNode
    from gaze_nav.nodes.planner_node import PlannerNode
    from gaze_nav.ros.qos import CLOUD_QOS, LATCHED_QOS, RELIABLE_QOS, TRANSFORM_QOS

    nodes = {
        "occupancy": ros.node(OccupancyNode, diagnostics_period_s=0.0),
        # a standing graph: the paper's planner (no known-space gate), so every map has its path
        "planner": ros.node(PlannerNode, diagnostics_period_s=0.0, parameter_overrides={"known_radius_m": 0.0}),
        "gaze": ros.node(GazeNode, diagnostics_period_s=0.0, parameter_overrides={"wait_for_plan": False}),
    }
    io = {
        **nodes,
        "transforms": ros.publisher("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS),
        "clouds": ros.publisher("/stereo/points", PointCloud2, CLOUD_QOS),
        "goal": ros.publisher("/goal_pose", PoseStamped, LATCHED_QOS),
        "grid_frames": ros.collect("/occupancy_node/transforms", TransformStamped, LATCHED_QOS),
        "paths": ros.collect("/planner/path", PathMsg, LATCHED_QOS),
        "entropy": ros.collect("/gaze/path_entropy", Float32, RELIABLE_QOS),
    }
    assert ros.spin_until(lambda: io["transforms"].get_subscription_count() >= 3
                          and io["clouds"].get_subscription_count() >= 1
                          and nodes["occupancy"].grid_pub.get_subscription_count() >= 1
                          and io["goal"].get_subscription_count() >= 2, timeout_s=10.0)
    goal = PoseStamped()
    goal.header.frame_id = "odom"
    goal.pose.position.x, goal.pose.position.y, goal.pose.orientation.w = 3.0, 2.0, 1.0
    io["goal"].publish(goal)
    return io


def _feed(ros: Any, io: dict[str, Any], stamp_ns: int, robot_x_m: float) -> None:
    """One camera frame: the robot's transforms at ``stamp_ns`` (robot at ``(robot_x_m, 0)``), then a
    cloud of a wall 2.5 m ahead of it, in the left optical frame; spins until it is integrated."""
    from std_msgs.msg import Header

    from gaze_nav.conversions.pointcloud import make_xyz_cloud
    from gaze_nav.conversions.time import ns_to_stamp
    from gaze_nav.conversions.transforms import matrix_to_transform
    from gaze_nav.geometry import OPTICAL_FROM_BODY, invert, make_transform, transform_points

    stamp = ns_to_stamp(stamp_ns)
    received = io["occupancy"].listener.received
    t_odom_base = make_transform(np.eye(3), (robot_x_m, 0.0, 0.0))
    t_base_camera = make_transform(OPTICAL_FROM_BODY, (0.0, 0.0, CAMERA_HEIGHT_M))
    io["transforms"].publish(matrix_to_transform(t_odom_base, "odom", "base_footprint", stamp))
    io["transforms"].publish(matrix_to_transform(t_base_camera, "base_footprint", "camera_left_optical_frame",
                                                 stamp))
    ys, zs = np.meshgrid(np.arange(-0.6, 0.6, 0.05), np.arange(0.1, 1.5, 0.05))
    wall = np.stack([np.full(ys.size, robot_x_m + 2.5), ys.ravel(), zs.ravel()], axis=1)
    points = transform_points(invert(t_odom_base @ t_base_camera), wall).astype(np.float32)
    occupancy = io["occupancy"]
    seen = occupancy.health.snapshot().get("clouds_integrated", 0) + occupancy.health.snapshot().get(
        "clouds_dropped", 0)
    assert ros.spin_until(lambda: occupancy.listener.received >= received + 2)  # the transforms first
    io["clouds"].publish(make_xyz_cloud(Header(stamp=stamp, frame_id="camera_left_optical_frame"), points))
    assert ros.spin_until(lambda: occupancy.health.snapshot().get("clouds_integrated", 0)
                          + occupancy.health.snapshot().get("clouds_dropped", 0) > seen, timeout_s=10.0)


def test_clock_jump_backwards_resets_histories_and_the_graph_keeps_working(ros):
    """A bag loops: stamps go 10 s back and the robot is elsewhere. The histories reset, and the
    occupancy, planner and gaze nodes process the new-time data with the new-time poses."""
    from gaze_nav.conversions.time import stamp_to_ns

    io = _clock_jump_graph(ros)
    occupancy, planner, gaze = io["occupancy"], io["planner"], io["gaze"]
    first = [20 * S + k * S for k in range(6)]  # 1 s apart: each cloud closes an iteration (1 s)
    for stamp in first:
        _feed(ros, io, stamp, robot_x_m=0.0)
    assert ros.spin_until(lambda: any(stamp_to_ns(p.header.stamp) == first[-1] for p in io["paths"]), 10.0)
    before = {name: node.health.snapshot() for name, node in (("occupancy", occupancy), ("planner", planner),
                                                              ("gaze", gaze))}
    assert before["occupancy"]["clouds_integrated"] == len(first)

    # the clock jumps back 10 s (to before the first pass) and the robot is 1 m further on
    second = [stamp - 10 * S for stamp in first]
    for stamp in second:
        _feed(ros, io, stamp, robot_x_m=1.0)
    assert ros.spin_until(lambda: any(stamp_to_ns(p.header.stamp) == second[-1] for p in io["paths"]), 10.0)

    after = occupancy.health.snapshot()
    assert after["clouds_integrated"] == len(first) + len(second), after  # every new-time cloud integrated
    assert after.get("rejected.no_pose", 0) == 0, after
    assert occupancy.history.resets >= 1 and planner.history.resets >= 1 and gaze.history.resets >= 1
    # the new-time map update is anchored at the new pose: odom -> gaze_grid at x = 1 m
    grid_frames = {stamp_to_ns(t.header.stamp): t for t in io["grid_frames"]}
    assert second[-1] in grid_frames
    assert grid_frames[second[-1]].transform.translation.x == pytest.approx(1.0, abs=1e-6)
    # the planner planned on the new-time grid from the new-time robot pose
    path = next(p for p in reversed(io["paths"]) if stamp_to_ns(p.header.stamp) == second[-1])
    assert path.poses, planner.health.snapshot()
    assert path.poses[0].pose.position.x == pytest.approx(1.0, abs=0.15)
    assert planner.health.snapshot()["plans"] > before["planner"]["plans"]
    # and the gaze node evaluated every new-time map update it received (the latched voxels keep only
    # the newest, so two updates published between two of its callbacks count as one)
    def evaluated_all() -> bool:
        snapshot = gaze.health.snapshot()
        return snapshot["iterations"] > before["gaze"]["iterations"] + 1 and (
            snapshot["evaluations"] == snapshot["iterations"])

    assert ros.spin_until(evaluated_all, 10.0), gaze.health.snapshot()
    assert gaze.health.snapshot().get("rejected.transform", 0) == before["gaze"].get("rejected.transform", 0)
    assert len(io["entropy"]) > before["gaze"]["path_entropy_published"]


# -------------------------------------------------------------------------------- process faults
def _activity(probe: Probe, name: str, since: float) -> int:
    """The latest activity count of ``name`` reported after ``since`` (0 without a report)."""
    series = probe.series(name, ACTIVITY[name], since)
    return int(series[-1][1]) if series else 0


def _progressed(probe: Probe, name: str, since: float) -> bool:
    """True once the activity counter of ``name`` grew between two reports received after ``since``."""
    values = [v for _, v in probe.series(name, ACTIVITY[name], since)]
    return len(values) >= 2 and values[-1] > values[0]


def _wait_recovered(probe: Probe, processes: NodeProcesses, name: str, since: float, timeout_s: float) -> float:
    """Seconds from ``since`` until the instance started after ``since`` reports activity (> 0)."""
    ok = probe.spin_until(lambda: _activity(probe, name, since) > 0 or bool(processes.unexpected_exits()),
                          timeout_s)
    assert ok and _activity(probe, name, since) > 0, (
        f"{name} did not recover within {timeout_s} s; last report "
        f"{probe.latest(name, since)}\n{processes.log_tail(name)}")
    first = next(t for t, v in probe.series(name, ACTIVITY[name], since) if v > 0)
    return first - since


def _assert_no_collision(probe: Probe) -> None:
    collided = [r for r in probe.reports if r.node == "kobian_bridge" and r.values.get("collided") is True]
    assert not collided, f"collision reported at {collided[0].values}"


@dataclass
class FaultRun:
    """What the fault scenario saw.

    Attributes:
        recovery_s: per fault, seconds from the kill (or the resume) until the node worked again.
        failure: the first recovery assertion that failed (None: every fault was recovered from).
        reached_goal_after_s: wall seconds from the start until the bridge reported the goal reached.
        collisions: bridge reports with ``collided`` true.
        last_bridge: the bridge's last diagnostics values; ``planner``: the planner's last message.
    """

    recovery_s: dict[str, float]
    failure: str | None = None
    reached_goal_after_s: float | None = None
    collisions: int = 0
    last_bridge: Mapping[str, Any] | None = None
    planner: str = ""


def _run_fault_scenario(tmp_path: Path, kill_bridge: bool, budget_s: float) -> FaultRun:
    """The paper scenario with walking, each node killed once and the camera paused, then the walk to
    the goal within ``budget_s`` (wall time from the start)."""
    from nav_msgs.msg import OccupancyGrid
    from nav_msgs.msg import Path as PathMsg
    from sensor_msgs.msg import PointCloud2

    from gaze_nav.conversions.time import stamp_to_ns

    domain_id = int(os.environ.get("ROS_DOMAIN_ID", "22"))
    seed = int(os.environ.get("GAZE_NAV_FAULT_SEED", "10"))
    rng = random.Random(seed)
    processes = NodeProcesses(tmp_path / "logs", graph_overrides(), graph_environment(domain_id))
    probe = Probe(domain_id)
    started = time.monotonic()
    recovery: dict[str, float] = {}
    run = FaultRun(recovery)
    try:
        for name in NODES:
            processes.start(name)
        # the loop runs: the bridge walks a planned path and takes gaze targets
        assert probe.spin_until(lambda: probe.value("kobian_bridge", "paths") >= 1
                                and probe.value("kobian_bridge", "gaze_targets") >= 1, 90.0), (
            f"the loop did not close: {[probe.latest(n) for n in NODES]}")
        faults = ["stereo_node", "occupancy_node", "planner_node", "gaze_node", "camera_pause"]
        rng.shuffle(faults)
        if kill_bridge:
            faults.insert(0, "kobian_bridge")  # first: the walk starts over from the start pose
        for fault in faults:
            probe.spin_for(rng.uniform(1.0, 4.0))  # the seeded random moment
            assert not processes.unexpected_exits(), processes.unexpected_exits()
            _assert_no_collision(probe)
            t_fault = time.monotonic()
            if fault == "camera_pause":
                recovery[fault] = _camera_pause(probe, processes)
                continue
            processes.kill(fault)
            processes.start(fault)
            recovery[fault] = _wait_recovered(probe, processes, fault, t_fault, 45.0)
            t = time.monotonic()  # and the loop after it: maps, plans and gaze evaluations go on
            for downstream in ("occupancy_node", "planner_node", "gaze_node"):
                assert probe.spin_until(lambda n=downstream, t=t: _progressed(probe, n, t), 30.0), (
                    f"after the restart of {fault}, {downstream} stopped: {probe.latest(downstream)}")

        # late joiners get the latest map and path at once (transient local)
        fresh = probe.fresh_latched({"/occupancy/grid": OccupancyGrid, "/planner/path": PathMsg,
                                     "/occupancy/voxels": PointCloud2}, timeout_s=5.0)
        assert set(fresh) == {"/occupancy/grid", "/planner/path", "/occupancy/voxels"}, sorted(fresh)
        assert stamp_to_ns(fresh["/occupancy/grid"][0].header.stamp) > 0

        # the walk still ends at the goal, without a collision
        remaining = budget_s - (time.monotonic() - started)
        if probe.spin_until(lambda: probe.value("kobian_bridge", "reached_goal", default=False) is True
                            or bool(processes.unexpected_exits()), max(remaining, 1.0)):
            run.reached_goal_after_s = time.monotonic() - started
        assert not processes.unexpected_exits(), processes.unexpected_exits()
    except AssertionError as error:
        run.failure = str(error)
    finally:
        run.collisions = sum(1 for r in probe.reports if r.node == "kobian_bridge" and r.values.get("collided"))
        bridge, planner = probe.latest("kobian_bridge"), probe.latest("planner_node")
        run.last_bridge = bridge and dict(bridge.values)
        run.planner = planner.message if planner else ""
        results = processes.stop()
        probe.close()
        print(f"fault run (seed {seed}): {run}", file=sys.stderr)
    alive = [r for r in results if r.returncode is None]
    assert not alive, alive
    return run


def _camera_pause(probe: Probe, processes: NodeProcesses, pause_s: float = 2.0) -> float:
    """Stop the bridge (cameras, robot) for ``pause_s``; while it is silent fresh subscribers must get the
    latest grid and path; returns the seconds from the resume until the map is updated again."""
    from nav_msgs.msg import OccupancyGrid
    from nav_msgs.msg import Path as PathMsg

    processes.signal("kobian_bridge", signal.SIGSTOP)
    paused = time.monotonic()
    try:
        probe.spin_for(0.5)  # what was in flight has arrived
        fresh = probe.fresh_latched({"/occupancy/grid": OccupancyGrid, "/planner/path": PathMsg},
                                    timeout_s=pause_s - 0.7)
        assert set(fresh) == {"/occupancy/grid", "/planner/path"}, (
            f"late joiners got only {sorted(fresh)} while the camera was stopped")
        probe.spin_for(max(0.0, pause_s - (time.monotonic() - paused)))
        integrated_paused = probe.value("occupancy_node", "clouds_integrated")
    finally:
        processes.signal("kobian_bridge", signal.SIGCONT)
    resumed = time.monotonic()
    assert probe.spin_until(lambda: probe.value("occupancy_node", "clouds_integrated", resumed)
                            > integrated_paused, 30.0), "the map was not updated after the camera resumed"
    first = next(t for t, v in probe.series("occupancy_node", "clouds_integrated", resumed)
                 if v > integrated_paused)
    return first - resumed


@pytest.fixture(scope="module")
def fault_run(request, tmp_path_factory) -> FaultRun:
    """One fault scenario for the tests below (``--long-run``: the bridge is killed too)."""
    if not CONFIG.is_file() or not PAPER.is_file():
        pytest.skip("config/gaze_nav.yaml or the paper scenario is missing")
    long_run = request.config.getoption("--long-run")
    return _run_fault_scenario(tmp_path_factory.mktemp("faults"), kill_bridge=long_run,
                               budget_s=300.0 if long_run else 240.0)


def test_every_killed_node_restarts_and_the_loop_goes_on(fault_run, request):
    assert fault_run.failure is None, fault_run.failure
    expected = {"stereo_node", "occupancy_node", "planner_node", "gaze_node", "camera_pause"}
    if request.config.getoption("--long-run"):
        expected.add("kobian_bridge")
    assert set(fault_run.recovery_s) == expected, fault_run.recovery_s


def test_after_the_faults_the_robot_reaches_the_goal_without_collision(fault_run):
    assert fault_run.failure is None, fault_run.failure
    assert fault_run.collisions == 0, fault_run.last_bridge
    assert fault_run.reached_goal_after_s is not None, (
        f"goal not reached: bridge {fault_run.last_bridge}; planner: {fault_run.planner}")
