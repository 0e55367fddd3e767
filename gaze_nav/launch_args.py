"""Launch arguments → node parameters: the plain-Python half of ``launch/gaze_nav.launch.py``.

Why a generated file: ``launch_ros`` passes dict parameters to a node in a temporary params file under
``/**``, and a plain ``-p name:=value`` is stored under ``/**`` too. rcl/rclpy apply the ``/**`` entries
first and the node's own block (``gaze_node: ros__parameters: ...`` of ``config/gaze_nav.yaml``) after
them, so such an override silently loses to the shipped file. Entries under the node's *own* name are
applied in command-line order, the later one winning; so the launch file gives every node
``--params-file <params_file> --params-file <overrides>``, where the overrides file (written here) keys
each value by the node's name. (``launch_ros`` places ``ros_arguments`` before the params files, so a
node-qualified ``-p <node>:<param>:=<value>`` there would lose to the file as well; on the command line,
after ``--params-file``, it wins: ``ros2 run gaze_nav gaze_node --ros-args --params-file gaze_nav.yaml
-p gaze_node:strategy:=random``.)

:func:`launch_plan` turns the launch configurations (strings) into :class:`LaunchPlan`: one
:class:`NodeLaunch` per node (executable, name, params files in order) and the goal publisher's
command. No ``launch`` import: the test suite runs it and starts rclpy nodes with exactly these files.
"""

from __future__ import annotations

import importlib.util
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

#: The graph's node executables (executable name = node name = YAML key), in start order.
NODES = ("kobian_bridge", "stereo_node", "occupancy_node", "planner_node", "gaze_node")

#: The relay of the per-node transform topics onto /tf (needs tf2_msgs).
TF_RELAY = "tf_relay"

#: Gaze strategies of gaze_node.
STRATEGIES = ("active", "target", "random", "info_gain")

#: Launch argument → (default, allowed values or None, description). An empty default keeps the
#: params file's value; ``scenario``'s and ``params_file``'s defaults are set by the launch file
#: (installed share paths).
ARGUMENTS: dict[str, tuple[str, tuple[str, ...] | None, str]] = {
    "strategy": ("", ("", *STRATEGIES),
                 "gaze_node strategy: active (the paper's), target, random or info_gain; empty: the params file's"),
    "walk": ("", ("", "true", "false"),
             "kobian_bridge walks the simulated robot along the planned path; empty: the params file's"),
    "scenario": ("", None, "scenario file (room, start, goal) of kobian_bridge and of the /goal_pose publisher"),
    "params_file": ("", None, "parameters file of all nodes (default: the installed config/gaze_nav.yaml)"),
    "tf": ("auto", ("auto", "true", "false"),
           "relay the transform topics onto /tf (tf2_msgs/TFMessage); auto: when tf2_msgs is installed"),
    "rviz": ("false", ("true", "false"), "start RViz2 with config/gaze_nav.rviz"),
}


class LaunchArgumentError(ValueError):
    """A launch argument with a value the graph cannot run with; the message names it."""


def tf2_msgs_available() -> bool:
    """Whether ``tf2_msgs`` (the /tf message package) can be imported here (a ROS install: yes; the
    PyPI wheels: no)."""
    return importlib.util.find_spec("tf2_msgs") is not None


TF_UNAVAILABLE = ("tf2_msgs is not installed (there is no PyPI wheel of it); on a ROS 2 install it comes "
                  "with ros-jazzy-tf2-msgs. The transforms are on /kobian_bridge/transforms and "
                  "/occupancy_node/transforms either way.")


def parse_bool(name: str, value: str) -> bool:
    """``true``/``false`` (any case) of launch argument ``name``; ``LaunchArgumentError`` otherwise."""
    text = str(value).strip().lower()
    if text in ("true", "1", "yes", "on"):
        return True
    if text in ("false", "0", "no", "off"):
        return False
    raise LaunchArgumentError(f"{name}:={value!r}: expected true or false")


def tf_enabled(value: str) -> bool:
    """The ``tf`` argument resolved: ``auto`` → :func:`tf2_msgs_available`; ``true`` without tf2_msgs
    raises ``LaunchArgumentError`` saying why."""
    if str(value).strip().lower() == "auto":
        return tf2_msgs_available()
    wanted = parse_bool("tf", value)
    if wanted and not tf2_msgs_available():
        raise LaunchArgumentError(f"tf:=true: {TF_UNAVAILABLE}")
    return wanted


def node_parameters(strategy: str = "", walk: str = "", scenario: str = "") -> dict[str, dict[str, Any]]:
    """Launch arguments (strings, empty = keep the params file's) → node name → parameter overrides.

    >>> node_parameters(strategy="random", walk="true", scenario="/s/corridor.yaml")
    {'kobian_bridge': {'walk': True, 'scenario': '/s/corridor.yaml'}, 'gaze_node': {'strategy': 'random'}}
    """
    overrides: dict[str, dict[str, Any]] = {}
    if walk != "":
        overrides.setdefault("kobian_bridge", {})["walk"] = parse_bool("walk", walk)
    if scenario != "":
        overrides.setdefault("kobian_bridge", {})["scenario"] = str(scenario)
    if strategy != "":
        if strategy not in STRATEGIES:
            raise LaunchArgumentError(f"strategy:={strategy!r}: expected one of {', '.join(STRATEGIES)}")
        overrides.setdefault("gaze_node", {})["strategy"] = strategy
    return overrides


def overrides_document(overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The params-file document of ``overrides``, keyed by each node's name (never ``/**``)."""
    return {node: {"ros__parameters": dict(values)} for node, values in overrides.items() if values}


def write_overrides_file(overrides: Mapping[str, Mapping[str, Any]], directory: str | Path | None = None) -> Path:
    """Write :func:`overrides_document` to a new YAML file in ``directory`` (default: a new temporary
    directory) and return its path."""
    directory = Path(tempfile.mkdtemp(prefix="gaze_nav_launch_")) if directory is None else Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix="overrides_", suffix=".yaml", dir=directory)
    with open(handle, "w", encoding="utf-8") as stream:
        yaml.safe_dump(overrides_document(overrides), stream, default_flow_style=False)
    return Path(name)


@dataclass(frozen=True)
class NodeLaunch:
    """One node to start: ``executable`` (of package gaze_nav), node ``name`` and its params files
    in order (later files win for the same node)."""

    executable: str
    name: str
    params_files: tuple[str, ...]

    def ros_arguments(self) -> list[str]:
        """``--ros-args --params-file F ...``: what ``launch_ros`` passes for ``parameters=[F, ...]``."""
        argv = ["--ros-args"]
        for path in self.params_files:
            argv += ["--params-file", path]
        return argv


@dataclass(frozen=True)
class LaunchPlan:
    """What the launch file starts (see :func:`launch_plan`)."""

    nodes: tuple[NodeLaunch, ...]
    goal_command: tuple[str, ...]
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    overrides_file: str | None = None
    tf: bool = False
    rviz: bool = False


def launch_plan(configurations: Mapping[str, str], directory: str | Path | None = None) -> LaunchPlan:
    """Launch configurations (``context.launch_configurations``: name → string) → :class:`LaunchPlan`.

    ``params_file`` and ``scenario`` must be set (the launch file's defaults are the installed
    files). The overrides file is written into ``directory`` (default: a new temporary directory) only
    when there is an override. Raises :class:`LaunchArgumentError` for a bad value.
    """
    values = {name: str(configurations.get(name, default)) for name, (default, _, _) in ARGUMENTS.items()}
    for name, (_, allowed, _) in ARGUMENTS.items():
        if allowed is not None and values[name].lower() not in allowed:
            raise LaunchArgumentError(f"{name}:={values[name]!r}: expected one of "
                                      f"{', '.join(repr(a) for a in allowed)}")
    params_file = values["params_file"]
    if not params_file:
        raise LaunchArgumentError("params_file is empty: give a parameters file (e.g. config/gaze_nav.yaml)")
    overrides = node_parameters(values["strategy"], values["walk"].lower(), values["scenario"])
    overrides_file = str(write_overrides_file(overrides, directory)) if overrides else None
    nodes = []
    for name in NODES:
        files = (params_file,) + ((overrides_file,) if overrides_file and name in overrides else ())
        nodes.append(NodeLaunch(name, name, files))
    tf = tf_enabled(values["tf"])
    if tf:
        nodes.append(NodeLaunch(TF_RELAY, TF_RELAY, (params_file,)))
    goal = ["gaze-nav-bringup", "--goal-only", "--config", params_file]
    if values["scenario"]:
        goal += ["--scenario", values["scenario"]]
    return LaunchPlan(nodes=tuple(nodes), goal_command=tuple(goal), overrides=overrides,
                      overrides_file=overrides_file, tf=tf, rviz=parse_bool("rviz", values["rviz"]))


__all__ = [
    "ARGUMENTS", "LaunchArgumentError", "LaunchPlan", "NODES", "NodeLaunch", "STRATEGIES", "TF_RELAY",
    "TF_UNAVAILABLE", "launch_plan", "node_parameters", "overrides_document", "parse_bool", "tf2_msgs_available",
    "tf_enabled", "write_overrides_file",
]
