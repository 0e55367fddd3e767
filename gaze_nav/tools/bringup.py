"""``gaze-nav-bringup``: the whole gaze_nav graph from one command.

Starts ``kobian_bridge``, ``stereo_node``, ``occupancy_node``, ``planner_node`` and ``gaze_node``, each
as its own process (``<exe> --ros-args --params-file <config> -p <node>:<param>:=<value>``) under a
:class:`~gaze_nav.tools.supervisor.Supervisor`, or with ``--in-process`` all in this process, each in
its own single-threaded executor and thread (:class:`~gaze_nav.ros.runner.IsolatedExecutors`); plus
``tf_relay`` (the transform topics on ``/tf``) where ``tf2_msgs`` can be imported (``--tf``/``--no-tf``).
Publishes the scenario's goal on ``/goal_pose`` (latched), optionally records into an MCAP bag
(``--record DIR``: zstd chunks written at least every second; ``gaze-nav-bag-reindex DIR`` repairs a
recording cut short), and prints a status line while it runs. Ctrl-C (or the end of ``--duration``)
stops everything; the exit status is 0 only when every node exited cleanly.

Examples::

    gaze-nav-bringup --walk --duration 60 --record run1
    gaze-nav-bringup --walk --record run2 --record-exclude '/stereo/(points|disparity)'
    gaze-nav-bringup --scenario my_room.yaml --strategy random --in-process
    gaze-nav-bringup --goal-only --scenario my_room.yaml    # only the /goal_pose publisher, quiet
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import os
import re
import shutil
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from gaze_nav.executables import NODE_EXECUTABLES
from gaze_nav.launch_args import TF_RELAY, TF_UNAVAILABLE, tf2_msgs_available
from gaze_nav.tools.supervisor import Supervisor, forward_signals

PACKAGE = "gaze_nav"

#: Start order: the bridge (robot, cameras, transforms) first, the consumers after it.
NODE_ORDER = ("kobian_bridge", "stereo_node", "occupancy_node", "planner_node", "gaze_node")

#: Node name → (module, class) for ``--in-process``.
NODE_CLASSES = {
    "kobian_bridge": ("gaze_nav.nodes.kobian_bridge", "KobianBridge"),
    "stereo_node": ("gaze_nav.nodes.stereo_node", "StereoNode"),
    "occupancy_node": ("gaze_nav.nodes.occupancy_node", "OccupancyNode"),
    "planner_node": ("gaze_nav.nodes.planner_node", "PlannerNode"),
    "gaze_node": ("gaze_nav.nodes.gaze_node", "GazeNode"),
    TF_RELAY: ("gaze_nav.nodes.tf_relay", "TfRelay"),
}

#: The heavy topics (~95 % of an uncompressed recording) and what reads them: ``gaze-nav-figures``
#: needs none of them but ``/stereo/left/image_rect`` (Fig. 7), so
#: ``--record-exclude '/stereo/(points|disparity|right/image_rect)'`` keeps every figure.
HEAVY_TOPICS = ("/stereo/points", "/stereo/disparity", "/stereo/left/image_rect", "/stereo/right/image_rect")

#: Name of the bringup's own node (goal publisher, status, recorder).
BRINGUP_NODE = "gaze_nav_bringup"

#: Exit status for a bad command line / configuration (argparse's).
USAGE_ERROR = 2


class BringupError(ValueError):
    """A configuration the bringup cannot run with; the message says what to fix."""


# ------------------------------------------------------------------------------------------- files
def _share_file(*parts: str) -> Path:
    """``share/gaze_nav/<parts>``: through the ament index, else under this interpreter's prefix, else
    the source tree's copy (the last is returned even when missing, for the error message)."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(PACKAGE)))
    except Exception:
        pass
    candidates.append(Path(sys.prefix) / "share" / PACKAGE)
    for share in candidates:
        if share.joinpath(*parts).is_file():
            return share.joinpath(*parts)
    return Path(__file__).resolve().parents[2].joinpath(*parts)


def default_config_path() -> Path:
    """The installed ``share/gaze_nav/config/gaze_nav.yaml``, else the source tree's ``config/gaze_nav.yaml``."""
    return _share_file("config", "gaze_nav.yaml")


def default_scenario_file() -> Path:
    """The scenario used without ``--scenario`` (the simulator's default: ``paper.yaml``)."""
    try:
        from gaze_nav.sim.scenario import default_scenario_path
    except ImportError:
        return _share_file("config", "scenarios", "paper.yaml")
    return default_scenario_path()


def read_goal(path: Path) -> tuple[float, float]:
    """The walk goal ``(x, y)`` [m] in odom of the scenario file at ``path``.

    Uses ``gaze_nav.sim.scenario.load_scenario`` (full validation) when it is available, else reads the
    YAML's ``goal: {x, y}`` itself. Raises :class:`BringupError` naming the file and the problem.
    """
    try:
        from gaze_nav.sim.scenario import load_scenario
    except ImportError:
        return read_goal_yaml(path)
    try:
        goal = load_scenario(path).goal
    except ValueError as error:  # ScenarioError
        raise BringupError(str(error)) from None
    return float(goal[0]), float(goal[1])


def read_goal_yaml(path: Path) -> tuple[float, float]:
    """Only the ``goal: {x, y}`` [m] of a scenario YAML (the fallback of :func:`read_goal`)."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as error:
        raise BringupError(f"{path}: cannot read scenario ({error})") from None
    goal = data.get("goal") if isinstance(data, Mapping) else None
    try:
        x, y = float(goal["x"]), float(goal["y"])
    except (TypeError, KeyError, ValueError):
        raise BringupError(f"{path}: goal: expected a mapping {{x: <m>, y: <m>}}, got {goal!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise BringupError(f"{path}: goal: ({x}, {y}) is not finite")
    return x, y


def odom_frame_of(config: Path) -> str:
    """The shared ``odom_frame`` of the parameters file (``/**``), default ``odom``."""
    try:
        data = yaml.safe_load(config.read_text(encoding="utf-8")) or {}
        return str(data["/**"]["ros__parameters"]["odom_frame"])
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return "odom"


#: What ``--record`` leaves out by default (``--record-all`` keeps it): the stereo products, which a
#: replay of the images recomputes and which make up most of a bag.
DEFAULT_RECORD_EXCLUDE = ("/stereo/points", "/stereo/disparity")
#: ... and the camera streams it thins by default, both eyes on the same stamps: 10 of the 30 pairs a
#: second (every figure, a stereo replay at 10 Hz; a 60 s walk stays near 100 MB).
DEFAULT_RECORD_RATES = {"/stereo/(left|right)/(image_rect|image_raw|camera_info)": 10.0}


# ---------------------------------------------------------------------------------------- commands
@dataclass(frozen=True)
class BringupConfig:
    """What to run: resolved files, per-node parameter overrides and the run's options."""

    config: Path
    scenario: Path
    goal_xy_m: tuple[float, float]
    odom_frame: str = "odom"
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    duration_s: float | None = None
    record: Path | None = None
    record_exclude: tuple[str, ...] = ()
    record_compression: str = "zstd"
    record_rates: Mapping[str, float] = field(default_factory=dict)
    tf: bool = False
    status_period_s: float | None = 2.0
    log_dir: Path | None = None
    stop_timeout_s: float = 5.0
    dds_profile: bool = True


def node_overrides(strategy: str | None, walk: bool, scenario: Path) -> dict[str, dict[str, Any]]:
    """Per-node parameter overrides of the command line (on top of the parameters file)."""
    overrides: dict[str, dict[str, Any]] = {name: {} for name in NODE_ORDER}
    overrides["kobian_bridge"]["scenario"] = str(scenario)
    if walk:
        overrides["kobian_bridge"]["walk"] = True
    if strategy is not None:
        overrides["gaze_node"]["strategy"] = strategy
    return overrides


def format_parameter(value: Any) -> str:
    """A parameter value as a ``-p name:=value`` argument (YAML syntax)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        try:
            plain = yaml.safe_load(value) == value
        except yaml.YAMLError:
            plain = False
        return value if plain else yaml.safe_dump(value).strip().removesuffix("...").strip()
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


def node_command(name: str, config: Path, overrides: Mapping[str, Any]) -> list[str]:
    """The command line of node ``name``: its console script if on ``PATH``, else this interpreter.

    Overrides are passed as ``-p <node>:<param>:=<value>``: rcl gives a params file's node-specific block
    precedence over a plain ``-p <param>:=<value>``, so only the node-qualified form wins over the file.
    """
    executable = shutil.which(name)
    if executable is not None:
        argv = [executable]
    else:  # not installed as a console script: run the module's main() with this interpreter
        module = NODE_EXECUTABLES[name].split(":")[0]
        argv = [sys.executable, "-c", f"import sys; from {module} import main; sys.exit(main())"]
    argv += ["--ros-args", "--params-file", str(config)]
    for key, value in overrides.items():  # node-qualified: a plain -p loses to the file's node block
        argv += ["-p", f"{name}:{key}:={format_parameter(value)}"]
    return argv


def child_environment(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment for the nodes: ``base`` (default ``os.environ``) with DDS kept on this machine
    (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless set) and unbuffered Python output."""
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


# ------------------------------------------------------------------------------------- bringup node
def _make_bringup_node(cfg: BringupConfig, **kwargs: Any) -> Any:
    """The bringup's node: the latched ``/goal_pose`` and the status counters (see :class:`Status`)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, PoseStamped
    from nav_msgs.msg import OccupancyGrid
    from nav_msgs.msg import Path as PathMsg
    from rclpy.node import Node
    from std_msgs.msg import Float32

    from gaze_nav.ros.qos import DEFAULT_QOS, LATCHED_QOS, RELIABLE_QOS

    node = Node(BRINGUP_NODE, **kwargs)
    goal = PoseStamped()
    goal.header.frame_id = cfg.odom_frame  # stamp 0: a fixed goal, valid at any time
    goal.pose.position.x, goal.pose.position.y = cfg.goal_xy_m
    goal.pose.orientation.w = 1.0
    node.goal_publisher = node.create_publisher(PoseStamped, "/goal_pose", LATCHED_QOS)
    node.goal_publisher.publish(goal)
    status = Status()
    node.status = status
    node.create_subscription(OccupancyGrid, "/occupancy/grid", lambda _m: status.count("maps"), LATCHED_QOS)
    node.create_subscription(PathMsg, "/planner/path", lambda _m: status.count("paths"), LATCHED_QOS)
    node.create_subscription(PointStamped, "/gaze/target", lambda _m: status.count("gaze targets"),
                             RELIABLE_QOS)
    node.create_subscription(Float32, "/gaze/path_entropy", lambda m: status.set_entropy(m.data), RELIABLE_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", status.take_diagnostics, DEFAULT_QOS)
    return node


class Status:
    """Counters shown on the status line (updated from callbacks, read from the main loop). Of the gaze targets,
    those of the recovery (gaze_node's ``targets.recovery`` on ``/diagnostics``: the looks on iterations without
    a path, or with a held one) are shown apart: the strategy's own come on its schedule (iterations 3, 7, ...).
    """

    KEYS = ("maps", "paths", "gaze targets")

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.counts = dict.fromkeys(self.KEYS, 0)
        self.path_entropy: float | None = None
        self.recovery_targets = 0

    def count(self, key: str) -> None:
        with self._lock:
            self.counts[key] += 1

    def set_entropy(self, value: float) -> None:
        with self._lock:
            self.path_entropy = float(value)

    def take_diagnostics(self, msg: Any) -> None:
        """gaze_node's count of recovery targets, from a ``DiagnosticArray``."""
        from gaze_nav.ros.diagnostics import diagnostic_values

        for name, values in diagnostic_values(msg).items():
            count = values.get("targets.recovery", "")
            if name.split(":")[0] == "gaze_node" and count.isdigit():
                with self._lock:
                    self.recovery_targets = int(count)

    def line(self, elapsed_s: float, running: str) -> str:
        """E.g. ``[  12.0 s] maps 7 | paths 6 | gaze targets 4 | path entropy 0.231 | nodes 5/5 | of them recovery
        2`` (the last field only once the recovery has looked; the fields before it keep their order)."""
        with self._lock:
            parts = [f"{key} {value}" for key, value in self.counts.items()]
            entropy = "-" if self.path_entropy is None else f"{self.path_entropy:.3f}"
            recovery = [f"of them recovery {self.recovery_targets}"] if self.recovery_targets else []
        return f"[{elapsed_s:6.1f} s] " + " | ".join([*parts, f"path entropy {entropy}", f"nodes {running}",
                                                      *recovery])


# ------------------------------------------------------------------------------------------- running
class _Run:
    """The loop shared by both modes: spin, print the status, stop on a signal / the duration / a failure."""

    def __init__(self, cfg: BringupConfig) -> None:
        self.cfg = cfg
        self.stop = threading.Event()
        self.reason = ""
        self.failed = False

    def request_stop(self, reason: str, failed: bool = False) -> None:
        if not self.stop.is_set():
            self.reason = reason
        self.failed = self.failed or failed
        self.stop.set()

    def spin(self, executor: Any, status: Status, running: Any, check: Any = None) -> None:
        """Spin ``executor`` until a stop; ``running()`` → ``"k/n"``; ``check()`` may request a stop.

        Prints the status line every ``status_period_s`` (never when it is None)."""
        started = time.monotonic()
        deadline = None if self.cfg.duration_s is None else started + self.cfg.duration_s
        period = self.cfg.status_period_s
        next_status = math.inf if period is None else started + period
        while not self.stop.is_set():
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                self.request_stop(f"duration of {self.cfg.duration_s:g} s reached")
                break
            try:
                executor.spin_once(timeout_sec=0.1)
            except Exception:
                traceback.print_exc()
                self.request_stop("a node callback raised", failed=True)
                break
            if check is not None:
                check()
            if now >= next_status:
                print(status.line(now - started, running()), flush=True)
                next_status += period


@contextlib.contextmanager
def _ros(args: Sequence[str]) -> Iterator[Any]:
    """``rclpy.init`` without rclpy's signal handlers (ours decide how to stop), ``try_shutdown`` after."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=list(args), signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield rclpy
    finally:
        rclpy.try_shutdown()


@contextlib.contextmanager
def _recorder(cfg: BringupConfig, node: Any) -> Iterator[Any]:
    if cfg.record is None:
        yield None
        return
    from gaze_nav.tools.recording import BagRecorder

    recorder = BagRecorder(node, cfg.record, exclude=cfg.record_exclude, compression=cfg.record_compression,
                           max_rates=cfg.record_rates)
    try:
        yield recorder
    finally:
        recorder.close()
        size_mb = sum(f.stat().st_size for f in cfg.record.iterdir() if f.is_file()) / 1e6
        print(f"recorded {recorder.message_count} messages on {len(recorder.counts)} topics to {cfg.record} "
              f"({size_mb:.1f} MB)", flush=True)


def graph_nodes(cfg: BringupConfig) -> tuple[str, ...]:
    """The nodes to start: :data:`NODE_ORDER`, then ``tf_relay`` when ``cfg.tf``."""
    return NODE_ORDER + ((TF_RELAY,) if cfg.tf else ())


@contextlib.contextmanager
def _dds_profile(cfg: BringupConfig, env: dict[str, str]) -> Iterator[str]:
    """``env`` pointed at gaze_nav's Fast DDS profile for the run (:func:`gaze_nav.ros.qos.use_fastdds_profile`,
    the file in a temporary directory while inside); yields what the nodes use, in words."""
    from gaze_nav.ros.qos import use_fastdds_profile

    with tempfile.TemporaryDirectory(prefix="gaze_nav_dds_") as tmp:
        yield use_fastdds_profile(env, Path(tmp), None if cfg.dds_profile else "--default-dds")


def run_processes(cfg: BringupConfig, nodes: Sequence[str] | None = None) -> int:
    """Run ``nodes`` (default :func:`graph_nodes`) as child processes until stopped; returns the exit
    status (0: all clean). With no node at all (``--goal-only``) it prints nothing but errors."""
    nodes = graph_nodes(cfg) if nodes is None else tuple(nodes)
    quiet = not nodes
    from rclpy.executors import SingleThreadedExecutor

    env = child_environment()
    run = _Run(cfg)
    supervisor = Supervisor(sigint_timeout_s=cfg.stop_timeout_s, one_at_a_time=True)  # DDS teardowns apart
    logs: list[Any] = []

    def check_children() -> None:
        for name, returncode in supervisor.poll():
            run.request_stop(f"{name} exited with status {returncode}", failed=True)

    def on_signal(signame: str) -> None:
        supervisor.request_stop(signame)  # a second signal while stopping cuts the waits short
        run.request_stop(f"{signame} received")

    with forward_signals(on_signal), _dds_profile(cfg, env) as dds:
        if nodes:
            print(f"DDS between the node processes: {dds}", flush=True)
        try:
            for name in nodes:  # started from the main thread (the death signal is per thread)
                argv = node_command(name, cfg.config, cfg.overrides.get(name, {}))
                output = None
                if cfg.log_dir is not None:
                    cfg.log_dir.mkdir(parents=True, exist_ok=True)
                    output = open(cfg.log_dir / f"{name}.log", "w", encoding="utf-8")
                    logs.append(output)
                process = supervisor.start(name, argv, env=env, stdout=output, stderr=output)
                print(f"started {name} (pid {process.pid}): {' '.join(argv)}", flush=True)
            with _ros([]):
                node = _make_bringup_node(cfg)
                executor = SingleThreadedExecutor()
                executor.add_node(node)
                try:
                    with _recorder(cfg, node):
                        run.spin(executor, node.status,
                                 lambda: f"{len(supervisor.running())}/{len(nodes)}", check_children)
                        if not quiet:
                            print(f"stopping: {run.reason}", flush=True)
                finally:
                    executor.shutdown()
                    node.destroy_node()
        finally:
            results = supervisor.stop()
            for output in logs:
                output.close()
    for result in results:
        print(("  ok    " if result.clean else "  FAIL  ") + result.describe(), flush=True)
    clean = supervisor.all_clean() and not run.failed
    if not quiet or not clean:
        print("all nodes exited cleanly" if clean else "not all nodes exited cleanly", flush=True)
    return 0 if clean else 1


def load_node_class(name: str) -> type:
    """The Node subclass of node ``name`` (see :data:`NODE_CLASSES`); ``BringupError`` if missing."""
    module_name, class_name = NODE_CLASSES[name]
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise BringupError(f"{name}: cannot import {module_name} ({error})") from None
    try:
        return getattr(module, class_name)
    except AttributeError:
        raise BringupError(f"{name}: {module_name} has no class {class_name}") from None


def run_in_process(cfg: BringupConfig, nodes: Sequence[str] = NODE_ORDER) -> int:
    """Run ``nodes`` in this process, each in its own single-threaded executor and thread
    (:class:`~gaze_nav.ros.runner.IsolatedExecutors`); returns the exit status."""
    from rclpy.parameter import Parameter

    from gaze_nav.ros.runner import IsolatedExecutors

    classes = {name: load_node_class(name) for name in nodes}
    run = _Run(cfg)
    with forward_signals(lambda signame: run.request_stop(f"{signame} received")), \
            _ros(["--ros-args", "--params-file", str(cfg.config)]):
        built: list[Any] = []
        executors = None
        try:
            for name in nodes:
                overrides = [Parameter(key, value=value) for key, value in cfg.overrides.get(name, {}).items()]
                built.append(classes[name](parameter_overrides=overrides))
                print(f"created {name} in process", flush=True)
            bringup = _make_bringup_node(cfg)
            built.append(bringup)
            executors = IsolatedExecutors(built)
            with _recorder(cfg, bringup):
                run.spin(executors, bringup.status, lambda: f"{len(built) - 1}/{len(nodes)}")
                print(f"stopping: {run.reason}", flush=True)
        except ValueError as error:  # a node rejected its configuration
            print(f"error: {error}", file=sys.stderr, flush=True)
            run.failed = True
        finally:
            if executors is not None:
                executors.stop()
            else:
                for node in reversed(built):
                    node.destroy_node()
    print("all nodes exited cleanly" if not run.failed else "not all nodes exited cleanly", flush=True)
    return 1 if run.failed else 0


def run_goal_only(cfg: BringupConfig) -> int:
    """Only publish ``/goal_pose`` (latched) until stopped, e.g. beside ``ros2 launch``; no status line."""
    from dataclasses import replace

    return run_processes(replace(cfg, status_period_s=None), nodes=())


# --------------------------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gaze-nav-bringup",
        description="Run the gaze_nav graph (simulated KOBIAN by default) until Ctrl-C or --duration.",
    )
    parser.add_argument("--config", type=Path, default=None,
                        help="parameters file (default: the installed share/gaze_nav/config/gaze_nav.yaml)")
    parser.add_argument("--scenario", type=Path, default=None,
                        help="scenario file: room, robot start, goal (default: config/scenarios/paper.yaml)")
    parser.add_argument("--texture", choices=("ideal", "realistic"), default=None,
                        help="render the room with this texture (default: the scenario's own; 'realistic': "
                             "plain walls, grainy floor, the cameras' imperfections)")
    parser.add_argument("--strategy", choices=("active", "target", "random", "info_gain"), default=None,
                        help="gaze strategy (gaze_node 'strategy'; default: the parameters file's)")
    parser.add_argument("--walk", action="store_true", help="the simulated robot walks along the planned path")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S seconds (default: run until Ctrl-C)")
    parser.add_argument("--record", type=Path, default=None, metavar="DIR",
                        help="record into a new rosbag2 (MCAP, zstd chunks) bag directory DIR: every topic "
                             f"but {' and '.join(DEFAULT_RECORD_EXCLUDE)}, the camera topics at "
                             f"{next(iter(DEFAULT_RECORD_RATES.values())):g} Hz (--record-all: everything); a "
                             "recording cut short is repaired with gaze-nav-bag-reindex DIR")
    parser.add_argument("--record-all", action="store_true",
                        help="--record keeps every message of every topic (about 5 MB/s with 30 Hz cameras)")
    parser.add_argument("--record-exclude", action="append", default=[], metavar="REGEX",
                        help="do not record topics matching REGEX (repeatable, whole name). The heavy ones: "
                             f"{', '.join(HEAVY_TOPICS)}; gaze-nav-figures needs only /stereo/left/image_rect "
                             "of them, so '/stereo/(points|disparity|right/image_rect)' keeps every figure")
    parser.add_argument("--record-rate", action="append", default=[], metavar="REGEX=HZ",
                        help="record topics matching REGEX at most HZ times a second, one message per 1/HZ of "
                             "header stamps (repeatable), e.g. '/stereo/.*image_rect=2' (gaze-nav-figures picks "
                             "images within 0.5 s of a map)")
    parser.add_argument("--record-compression", choices=("zstd", "lz4", "none"), default="zstd",
                        help="chunk compression of the bag (default zstd; rosbag2 and the mcap tools read all)")
    tf_help = ("relay the transform topics onto /tf (tf2_msgs/TFMessage) with the tf_relay node, for tf2 tools "
               "and RViz (default: on where tf2_msgs can be imported)")
    if not tf2_msgs_available():
        tf_help += f"; unavailable here: {TF_UNAVAILABLE}"
    parser.add_argument("--tf", action=argparse.BooleanOptionalAction, default=None, help=tf_help)
    parser.add_argument("--in-process", action="store_true",
                        help="all nodes in this process, each in its own single-threaded executor and thread "
                             "(no IPC)")
    parser.add_argument("--goal-only", action="store_true",
                        help="start no node, only publish the scenario's /goal_pose (e.g. beside ros2 launch)")
    parser.add_argument("--log-dir", type=Path, default=None,
                        help="write each node's output to DIR/<node>.log instead of this terminal")
    parser.add_argument("--status-period", type=float, default=2.0, metavar="S", help="status line period [s]")
    parser.add_argument("--default-dds", action="store_true",
                        help="node processes with Fast DDS's default transports, not gaze_nav's profile (a 4 MiB "
                             "shared-memory segment, so that the ~650 kB clouds go through shared memory "
                             "instead of UDP fragments); a FASTRTPS_DEFAULT_PROFILES_FILE of the environment "
                             "is used in either case")
    parser.add_argument("--stop-timeout", type=float, default=5.0, metavar="S",
                        help="wait this long after SIGINT before escalating to SIGTERM, then SIGKILL [s]")
    return parser


def parse_record_rates(items: Sequence[str]) -> dict[str, float]:
    """``["REGEX=HZ", ...]`` → ``{REGEX: HZ}``; ``BringupError`` for a malformed item or rate <= 0."""
    rates: dict[str, float] = {}
    for item in items:
        pattern, sep, value = item.rpartition("=")
        try:
            rate = float(value) if sep and pattern else math.nan
        except ValueError:
            rate = math.nan
        if not (rate > 0 and math.isfinite(rate)):
            raise BringupError(f"--record-rate {item!r}: expected REGEX=HZ with HZ > 0")
        try:
            re.compile(pattern)
        except re.error as error:
            raise BringupError(f"--record-rate {item!r}: bad regular expression ({error})") from None
        rates[pattern] = rate
    return rates


def resolve(args: argparse.Namespace) -> BringupConfig:
    """Command line → :class:`BringupConfig` (files checked, goal read); ``BringupError`` on a problem."""
    config = (args.config or default_config_path()).resolve()
    if not config.is_file():
        raise BringupError(f"parameters file {config} does not exist")
    scenario = (args.scenario or default_scenario_file()).resolve()
    if not scenario.is_file():
        raise BringupError(f"scenario file {scenario} does not exist")
    if args.texture is not None:  # the bridge reads a copy of the scenario with that texture
        from gaze_nav.sim.scenario import with_texture

        scenario = with_texture(scenario, args.texture, Path(tempfile.gettempdir()) / "gaze_nav_scenarios")
    if args.duration is not None and not (args.duration > 0):
        raise BringupError(f"--duration must be positive, got {args.duration}")
    if args.status_period <= 0:
        raise BringupError(f"--status-period must be positive, got {args.status_period}")
    if args.record is not None and args.record.exists():
        raise BringupError(f"--record {args.record} exists already; rosbag2 writes a new directory")
    rates = {**({} if args.record_all else DEFAULT_RECORD_RATES), **parse_record_rates(args.record_rate)}
    exclude = (() if args.record_all else DEFAULT_RECORD_EXCLUDE) + tuple(args.record_exclude)
    tf = tf2_msgs_available() if args.tf is None else args.tf
    if tf and not tf2_msgs_available():
        raise BringupError(f"--tf: {TF_UNAVAILABLE}")
    return BringupConfig(
        config=config,
        scenario=scenario,
        goal_xy_m=read_goal(scenario),
        odom_frame=odom_frame_of(config),
        overrides=node_overrides(args.strategy, args.walk, scenario),
        duration_s=args.duration,
        record=args.record,
        record_exclude=exclude,
        record_rates=rates,
        record_compression="" if args.record_compression == "none" else args.record_compression,
        tf=tf and not args.goal_only,
        status_period_s=args.status_period,
        log_dir=args.log_dir,
        stop_timeout_s=args.stop_timeout,
        dds_profile=not args.default_dds,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """``gaze-nav-bringup``; returns the exit status (0: every node exited cleanly)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # DDS stays on this machine
    try:
        cfg = resolve(args)
        if args.goal_only:
            return run_goal_only(cfg)
        print(f"gaze_nav bringup: config {cfg.config}, scenario {cfg.scenario}, goal "
              f"({cfg.goal_xy_m[0]:.2f}, {cfg.goal_xy_m[1]:.2f}) m in {cfg.odom_frame}", flush=True)
        if args.in_process:
            return run_in_process(cfg)
        return run_processes(cfg)
    except BringupError as error:
        print(f"gaze-nav-bringup: error: {error}", file=sys.stderr, flush=True)
        return USAGE_ERROR


if __name__ == "__main__":
    sys.exit(main())
