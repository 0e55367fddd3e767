"""The supervisor on dummy children, the bringup's pieces, the launch file, and the bringup on the real nodes."""

from __future__ import annotations

import ast
import importlib.util
import os
import py_compile
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml

from gaze_nav.tools.supervisor import Supervisor, group_members, process_alive

ROOT = Path(__file__).resolve().parents[1]
NODES = ("kobian_bridge", "stereo_node", "occupancy_node", "planner_node", "gaze_node")


def _python(code: str) -> list[str]:
    return [sys.executable, "-c", textwrap.dedent(code)]


#: Exits 0 on SIGINT (like an rclpy node).
POLITE = _python("""
    import time
    try:
        while True:
            time.sleep(0.05)
    except KeyboardInterrupt:
        pass
""")

#: Ignores SIGINT; dies on SIGTERM.
DEAF_TO_SIGINT = _python("""
    import signal, time
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        time.sleep(0.05)
""")

#: Ignores SIGINT and SIGTERM: only SIGKILL ends it.
STUBBORN = _python("""
    import signal, time
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    while True:
        time.sleep(0.05)
""")

#: Exits with status 3 on SIGINT.
FAILING = _python("""
    import sys, time
    try:
        while True:
            time.sleep(0.05)
    except KeyboardInterrupt:
        sys.exit(3)
""")

#: Starts a grandchild that ignores SIGINT, prints its pid, and exits 0 on SIGINT itself.
WITH_GRANDCHILD = _python("""
    import subprocess, sys, time
    code = "import signal, time\\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\\nwhile True: time.sleep(0.05)"
    grandchild = subprocess.Popen([sys.executable, "-c", code])
    print(grandchild.pid, flush=True)
    try:
        while True:
            time.sleep(0.05)
    except KeyboardInterrupt:
        pass
""")


def _wait_started(process: subprocess.Popen, seconds: float = 0.5) -> None:
    """Give the interpreter time to install its handlers (a SIGINT before that kills it by default)."""
    time.sleep(seconds)
    assert process.poll() is None


def _assert_gone(*pids: int) -> None:
    for pid in pids:
        assert not process_alive(pid), f"process {pid} is still alive"
        assert not group_members(pid), f"process group {pid} still has members {group_members(pid)}"


# ---------------------------------------------------------------------------------------- supervisor
def test_polite_children_stop_clean_on_sigint():
    sup = Supervisor(sigint_timeout_s=5.0)
    with sup:
        children = [sup.start(f"polite{i}", POLITE) for i in range(2)]
        _wait_started(children[-1], 0.8)
        assert sorted(sup.running()) == ["polite0", "polite1"]
        assert all(os.getpgid(p.pid) == p.pid for p in children)  # each in its own process group
        assert sup.poll() == []
    results = sup.stop()
    assert [r.signals_sent for r in results] == [("SIGINT",), ("SIGINT",)]
    assert [r.returncode for r in results] == [0, 0]
    assert sup.all_clean()
    _assert_gone(*(p.pid for p in children))


def test_one_at_a_time_stops_the_newest_first_each_after_the_one_before_ended(tmp_path):
    log = tmp_path / "stops.txt"
    slow = _python(f"""
        import sys, time
        try:
            while True:
                time.sleep(0.05)
        except KeyboardInterrupt:
            start = time.monotonic()
            time.sleep(0.3)  # a teardown
            with open({str(log)!r}, "a") as out:
                out.write(f"{{sys.argv[1]}} {{start}} {{time.monotonic()}}\\n")
    """)
    sup = Supervisor(sigint_timeout_s=5.0, one_at_a_time=True)
    children = [sup.start(f"node{i}", [*slow, f"node{i}"]) for i in range(3)]
    _wait_started(children[-1], 0.8)
    results = sup.stop()
    assert sup.all_clean() and [r.signals_sent for r in results] == [("SIGINT",)] * 3
    stops = [line.split() for line in log.read_text().splitlines()]
    assert [name for name, _, _ in stops] == ["node2", "node1", "node0"]
    for (_, _, ended), (_, started, _) in zip(stops, stops[1:]):
        assert float(started) >= float(ended)  # the next one was told to stop after this one ended
    _assert_gone(*(p.pid for p in children))


def test_stop_escalates_within_the_bounded_wait():
    sup = Supervisor(sigint_timeout_s=0.5, sigterm_timeout_s=0.5, kill_timeout_s=2.0)
    deaf = sup.start("deaf", DEAF_TO_SIGINT)
    stubborn = sup.start("stubborn", STUBBORN)
    polite = sup.start("polite", POLITE)
    _wait_started(polite, 0.8)
    started = time.monotonic()
    results = {r.name: r for r in sup.stop()}
    elapsed = time.monotonic() - started
    assert elapsed < 0.5 + 0.5 + 2.0 + 0.5, elapsed
    assert results["polite"].clean
    assert results["deaf"].signals_sent == ("SIGINT", "SIGTERM")
    assert results["deaf"].returncode == -signal.SIGTERM and not results["deaf"].clean
    assert results["stubborn"].signals_sent == ("SIGINT", "SIGTERM", "SIGKILL")
    assert results["stubborn"].returncode == -signal.SIGKILL
    assert "killed by SIGKILL" in results["stubborn"].describe()
    assert not sup.all_clean()
    _assert_gone(deaf.pid, stubborn.pid, polite.pid)
    assert sup.stop() is sup.results  # idempotent


def test_nonzero_exit_is_unclean_and_early_exit_is_reported():
    sup = Supervisor(sigint_timeout_s=3.0)
    failing = sup.start("failing", FAILING)
    quitter = sup.start("quitter", _python("import sys; sys.exit(0)"))
    _wait_started(failing, 0.8)
    assert sup.poll() == [("quitter", 0)]
    assert sup.poll() == []  # reported once
    results = {r.name: r for r in sup.stop()}
    assert results["failing"].returncode == 3 and not results["failing"].clean
    assert results["quitter"].exited_early and results["quitter"].signals_sent == ()
    assert "exited before stop" in results["quitter"].describe()
    assert not sup.all_clean()
    _assert_gone(failing.pid, quitter.pid)


def test_a_grandchild_is_stopped_with_its_group():
    sup = Supervisor(sigint_timeout_s=0.5, sigterm_timeout_s=2.0)
    child = sup.start("parent", WITH_GRANDCHILD, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    grandchild = int(child.stdout.readline())
    _wait_started(child, 0.5)
    assert process_alive(grandchild) and os.getpgid(grandchild) == child.pid
    (result,) = sup.stop()
    child.stdout.close()
    assert result.returncode == 0  # the child itself was polite ...
    assert result.leftover == 1 and "SIGTERM" in result.signals_sent  # ... but left its child behind
    assert not result.clean
    _assert_gone(child.pid, grandchild)


def test_second_signal_cuts_the_wait_short():
    sup = Supervisor(sigint_timeout_s=30.0, sigterm_timeout_s=30.0)
    stubborn = sup.start("deaf", DEAF_TO_SIGINT)
    _wait_started(stubborn, 0.8)
    sup.request_stop("SIGINT")
    assert sup.stop_requested.is_set() and sup.received_signal == "SIGINT"
    sup.request_stop("SIGINT")  # a second Ctrl-C: no 30 s wait
    started = time.monotonic()
    (result,) = sup.stop()
    assert time.monotonic() - started < 5.0
    assert result.signals_sent == ("SIGINT", "SIGTERM")
    _assert_gone(stubborn.pid)


def test_forwarded_signal_requests_a_stop_instead_of_raising():
    sup = Supervisor()
    with sup.forward_signals():
        os.kill(os.getpid(), signal.SIGINT)
        deadline = time.monotonic() + 2.0
        while not sup.stop_requested.is_set() and time.monotonic() < deadline:
            time.sleep(0.01)
    assert sup.received_signal == "SIGINT"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_children_stop_clean_on_sigint_when_the_supervisor_runs_with_sigint_ignored():
    """A bringup started in the background of a script (``cmd &``) inherits SIGINT ignored; its children must
    not, or the stop's SIGINT would not reach them and every stop would escalate to SIGTERM."""
    parent = subprocess.Popen(_python(f"""
        import signal, time
        from gaze_nav.tools.supervisor import Supervisor
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        sup = Supervisor(sigint_timeout_s=5.0, sigterm_timeout_s=5.0)
        with sup:
            child = sup.start("polite", {POLITE!r})
            time.sleep(0.8)
        result, = sup.stop()
        print(",".join(result.signals_sent), result.returncode, sup.all_clean(), flush=True)
    """), stdout=subprocess.PIPE, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    out, _ = parent.communicate(timeout=60)
    assert parent.returncode == 0
    assert out.split() == [b"SIGINT", b"0", b"True"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux only")
def test_children_die_with_a_killed_supervisor():
    """The supervising process is SIGKILLed (no chance to stop anything): its child still goes."""
    parent = subprocess.Popen(_python(f"""
        import sys, time
        from gaze_nav.tools.supervisor import Supervisor
        sup = Supervisor()
        child = sup.start("stubborn", {DEAF_TO_SIGINT!r})
        print(child.pid, flush=True)
        time.sleep(60)
    """), stdout=subprocess.PIPE, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    child = int(parent.stdout.readline())
    assert process_alive(child)
    parent.kill()
    parent.wait()
    parent.stdout.close()
    deadline = time.monotonic() + 5.0
    while process_alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    _assert_gone(child)


# ------------------------------------------------------------------------------------- bringup pieces
from gaze_nav.tools import bringup  # noqa: E402 - after the supervisor tests, which need no ROS


def test_node_command_uses_the_console_script_or_this_interpreter(monkeypatch, tmp_path):
    config = tmp_path / "gaze_nav.yaml"
    overrides = {"walk": True, "scenario": str(tmp_path / "room.yaml")}
    monkeypatch.setattr(bringup.shutil, "which", lambda name: f"/prefix/bin/{name}")
    argv = bringup.node_command("kobian_bridge", config, overrides)
    assert argv == ["/prefix/bin/kobian_bridge", "--ros-args", "--params-file", str(config),
                    "-p", "kobian_bridge:walk:=true", "-p", f"kobian_bridge:scenario:={tmp_path / 'room.yaml'}"]
    monkeypatch.setattr(bringup.shutil, "which", lambda name: None)
    argv = bringup.node_command("gaze_node", config, {"strategy": "random"})
    assert argv[:2] == [sys.executable, "-c"] and "from gaze_nav.nodes.gaze_node import main" in argv[2]
    assert argv[3:] == ["--ros-args", "--params-file", str(config), "-p", "gaze_node:strategy:=random"]


def test_parameter_values_keep_their_type():
    assert bringup.format_parameter(True) == "true"
    assert bringup.format_parameter("random") == "random"
    assert bringup.format_parameter("/a/b c.yaml") == "/a/b c.yaml"
    assert yaml.safe_load(bringup.format_parameter("true")) == "true"  # a string that looks like a bool
    assert yaml.safe_load(bringup.format_parameter("12")) == "12"
    assert bringup.format_parameter(2.5) == "2.5"
    assert yaml.safe_load(bringup.format_parameter([1.0, 2.0])) == [1.0, 2.0]


def test_node_qualified_override_beats_the_params_file(tmp_path):
    """A plain ``-p strategy:=random`` would lose to the file's ``gaze_node:`` block; ours must not."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    config = tmp_path / "params.yaml"
    config.write_text("gaze_node:\n  ros__parameters:\n    strategy: active\n")
    argv = bringup.node_command("gaze_node", config, {"strategy": "random"})
    context = Context()
    rclpy.init(args=argv[argv.index("--ros-args"):], context=context)
    try:
        node = Node("gaze_node", context=context)
        assert node.declare_parameter("strategy", "x").value == "random"
        other = Node("planner_node", context=context)  # the override is for gaze_node only
        assert other.declare_parameter("strategy", "x").value == "x"
        node.destroy_node()
        other.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_goal_of_the_scenario(tmp_path):
    paper = ROOT / "config" / "scenarios" / "paper.yaml"
    if paper.is_file():
        assert bringup.read_goal(paper) == tuple(float(v) for v in yaml.safe_load(paper.read_text())["goal"].values())
    room = tmp_path / "room.yaml"
    room.write_text("name: x\ngoal: {x: 1.5, y: -2}\n")
    assert bringup.read_goal_yaml(room) == (1.5, -2.0)
    room.write_text("name: x\ngoal: [1, 2]\n")
    with pytest.raises(bringup.BringupError, match=r"goal: expected a mapping \{x: <m>, y: <m>\}"):
        bringup.read_goal_yaml(room)
    with pytest.raises(bringup.BringupError, match="cannot read scenario"):
        bringup.read_goal_yaml(tmp_path / "missing.yaml")


def test_command_line_errors_exit_2_naming_the_problem(tmp_path, capsys):
    assert bringup.main(["--scenario", str(tmp_path / "nope.yaml")]) == bringup.USAGE_ERROR
    assert "scenario file" in capsys.readouterr().err
    (tmp_path / "bag").mkdir()
    assert bringup.main(["--record", str(tmp_path / "bag")]) == bringup.USAGE_ERROR
    assert "exists already" in capsys.readouterr().err
    assert bringup.main(["--duration", "-1"]) == bringup.USAGE_ERROR
    with pytest.raises(SystemExit):
        bringup.main(["--strategy", "sideways"])


def test_overrides_and_environment(tmp_path):
    overrides = bringup.node_overrides("target", True, tmp_path / "s.yaml")
    assert overrides["gaze_node"] == {"strategy": "target"}
    assert overrides["kobian_bridge"] == {"scenario": str(tmp_path / "s.yaml"), "walk": True}
    assert bringup.node_overrides(None, False, tmp_path / "s.yaml")["gaze_node"] == {}
    env = bringup.child_environment({"PATH": "/bin"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["PATH"] == "/bin"
    assert bringup.child_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})["ROS_AUTOMATIC_DISCOVERY_RANGE"] \
        == "SUBNET"
    status = bringup.Status()
    status.count("maps")
    status.set_entropy(0.25)
    assert status.line(3.0, "5/5") == "[   3.0 s] maps 1 | paths 0 | gaze targets 0 | path entropy 0.250 | nodes 5/5"
    # the recovery's targets, from gaze_node's diagnostics (other nodes' entries and other keys ignored)
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    def entry(node: str, **values: str) -> DiagnosticStatus:
        return DiagnosticStatus(name=f"{node}: x", hardware_id=node,
                                values=[KeyValue(key=k.replace("_", "."), value=v) for k, v in values.items()])

    status.count("gaze targets")
    status.count("gaze targets")
    status.take_diagnostics(DiagnosticArray(status=[entry("planner_node", targets_recovery="7"),
                                                    entry("gaze_node", decisions="2", targets_recovery="1")]))
    assert status.line(4.0, "5/5") == ("[   4.0 s] maps 1 | paths 0 | gaze targets 2 | path entropy 0.250 | nodes 5/5"
                                       " | of them recovery 1")
    assert STATUS_LINE.match(status.line(4.0, "5/5"))


def test_record_rates_and_tf_option(monkeypatch, capsys):
    assert bringup.parse_record_rates(["/stereo/.*image_rect=2", "/a=0.5"]) == {"/stereo/.*image_rect": 2.0,
                                                                                "/a": 0.5}
    for bad in ("/a", "/a=0", "/a=-1", "=2", "/a=x", "([=2"):
        with pytest.raises(bringup.BringupError, match="--record-rate"):
            bringup.parse_record_rates([bad])
    monkeypatch.setattr(bringup, "tf2_msgs_available", lambda: False)
    assert bringup.main(["--tf"]) == bringup.USAGE_ERROR  # asked for explicitly: says why not
    assert "--tf: tf2_msgs is not installed (there is no PyPI wheel of it)" in capsys.readouterr().err
    cfg = bringup.resolve(bringup.build_parser().parse_args([]))
    assert cfg.tf is False and bringup.graph_nodes(cfg) == bringup.NODE_ORDER  # default: silently off
    monkeypatch.setattr(bringup, "tf2_msgs_available", lambda: True)
    cfg = bringup.resolve(bringup.build_parser().parse_args([]))
    assert cfg.tf is True and bringup.graph_nodes(cfg) == (*bringup.NODE_ORDER, "tf_relay")
    assert bringup.resolve(bringup.build_parser().parse_args(["--no-tf"])).tf is False
    assert bringup.resolve(bringup.build_parser().parse_args(["--goal-only"])).tf is False
    assert cfg.record_compression == "zstd"
    assert bringup.resolve(bringup.build_parser().parse_args(["--record-compression", "none"])).record_compression \
        == ""


def test_node_processes_get_gaze_nav_dds_profile_unless_told_otherwise(tmp_path):
    from gaze_nav.ros.qos import FASTDDS_PROFILE_ENV, FASTDDS_PROFILE_XML

    cfg = bringup.BringupConfig(config=tmp_path / "c.yaml", scenario=tmp_path / "s.yaml", goal_xy_m=(3.0, 2.0))
    env = {"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
    with bringup._dds_profile(cfg, env) as said:
        profile = Path(env[FASTDDS_PROFILE_ENV])
        assert profile.read_text() == FASTDDS_PROFILE_XML and "4 MiB shared-memory segments" in said
    assert not profile.exists()  # the run's own temporary file
    for env, expected in (({FASTDDS_PROFILE_ENV: "/mine.xml"}, "the profile of FASTRTPS_DEFAULT_PROFILES_FILE"),
                          ({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}, "rmw_cyclonedds_cpp, its defaults")):
        before = dict(env)
        with bringup._dds_profile(cfg, env) as said:
            assert env == before and said.startswith(expected), said
    cfg = bringup.resolve(bringup.build_parser().parse_args(["--default-dds"]))
    env = {}
    with bringup._dds_profile(cfg, env) as said:
        assert env == {} and said == "Fast DDS's defaults (--default-dds)"


def test_goal_only_prints_nothing_and_publishes_the_goal(tmp_path):
    """Beside ``ros2 launch``: no status line, no 'nodes 0/0', no summary; exit 0 after its duration."""
    process = _bringup("--goal-only", "--duration", "2")
    output, _ = process.communicate(timeout=60)
    assert process.returncode == 0, output
    assert output == "", output


def test_bringup_node_latches_the_goal(ros, tmp_path):
    from geometry_msgs.msg import PointStamped, PoseStamped
    from std_msgs.msg import Float32

    from gaze_nav.ros.qos import LATCHED_QOS, RELIABLE_QOS

    cfg = bringup.BringupConfig(config=tmp_path / "c.yaml", scenario=tmp_path / "s.yaml", goal_xy_m=(3.0, 2.0))
    node = bringup._make_bringup_node(cfg, context=ros.context)
    ros.nodes.append(node)
    ros.executor.add_node(node)
    ros.spin_for(0.2)
    goals = ros.collect("/goal_pose", PoseStamped, LATCHED_QOS)  # joins after the publish
    assert ros.spin_until(lambda: goals, timeout_s=5.0)
    (goal,) = goals
    assert goal.header.frame_id == "odom"
    assert (goal.pose.position.x, goal.pose.position.y, goal.pose.orientation.w) == (3.0, 2.0, 1.0)
    target_pub = ros.publisher("/gaze/target", PointStamped, RELIABLE_QOS)
    entropy_pub = ros.publisher("/gaze/path_entropy", Float32, RELIABLE_QOS)
    ros.spin_for(0.3)
    target_pub.publish(PointStamped())
    entropy_pub.publish(Float32(data=0.5))
    assert ros.spin_until(lambda: node.status.counts["gaze targets"] == 1 and node.status.path_entropy == 0.5)


# --------------------------------------------------------------------------------------------- launch
LAUNCH = ROOT / "launch" / "gaze_nav.launch.py"


def test_launch_file_compiles_and_declares_the_mapped_arguments(tmp_path):
    from gaze_nav.launch_args import ARGUMENTS
    from gaze_nav.launch_args import NODES as LAUNCH_NODES

    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / "launch.pyc"), doraise=True)
    tree = ast.parse(LAUNCH.read_text())
    strings = {node.value for node in ast.walk(tree) if isinstance(node, ast.Constant) and isinstance(node.value, str)}
    assert {"gaze_nav.yaml", "gaze_nav.rviz", "paper.yaml", "scenario", "params_file"} <= strings
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    assert LAUNCH_NODES == NODES
    assert {"strategy", "scenario", "walk", "params_file", "tf", "rviz"} == set(ARGUMENTS)


def _stand_in_launch(monkeypatch):
    """``launch``/``launch_ros`` are not installable here: the launch file against recording stand-ins."""
    import types

    class Action:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    modules = {
        "launch": ["LaunchDescription"],
        "launch.actions": ["DeclareLaunchArgument", "ExecuteProcess", "OpaqueFunction", "SetEnvironmentVariable"],
        "launch.substitutions": ["EnvironmentVariable", "PathJoinSubstitution"],
        "launch_ros.actions": ["Node"], "launch_ros.substitutions": ["FindPackageShare"], "launch_ros": [],
    }
    for module_name, names in modules.items():
        module = types.ModuleType(module_name)
        for name in names:
            setattr(module, name, type(name, (Action,), {}))
        monkeypatch.setitem(sys.modules, module_name, module)
    spec = importlib.util.spec_from_file_location("gaze_nav_launch", LAUNCH)
    launch_module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_module)
    return launch_module


def test_launch_description_with_stand_in_launch_modules(monkeypatch, tmp_path):
    import types

    launch_module = _stand_in_launch(monkeypatch)
    (actions,) = launch_module.generate_launch_description().args
    declared = {a.args[0]: a.kwargs for a in actions if type(a).__name__ == "DeclareLaunchArgument"}
    assert set(declared) == {"strategy", "scenario", "walk", "params_file", "tf", "rviz"}
    assert declared["strategy"]["choices"] == ["", "active", "target", "random", "info_gain"]
    assert declared["walk"]["default_value"] == ""  # empty: the params file's value
    (opaque,) = [a for a in actions if type(a).__name__ == "OpaqueFunction"]
    # what launch does once the arguments are resolved: ros2 launch ... walk:=true strategy:=random
    config = str(ROOT / "config" / "gaze_nav.yaml")
    scenario = str(ROOT / "config" / "scenarios" / "corridor.yaml")
    context = types.SimpleNamespace(launch_configurations={
        "walk": "true", "strategy": "random", "scenario": scenario, "params_file": config, "tf": "false",
        "rviz": "true"})
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    built = opaque.kwargs["function"](context)
    nodes = [a for a in built if type(a).__name__ == "Node" and a.kwargs["package"] == "gaze_nav"]
    assert [n.kwargs["executable"] for n in nodes] == list(NODES)
    assert all(n.kwargs["name"] == n.kwargs["executable"] for n in nodes)
    by_name = {n.kwargs["name"]: n.kwargs["parameters"] for n in nodes}
    first, overrides = by_name["kobian_bridge"]
    assert first == config
    assert yaml.safe_load(Path(overrides).read_text()) == {
        "kobian_bridge": {"ros__parameters": {"walk": True, "scenario": scenario}},
        "gaze_node": {"ros__parameters": {"strategy": "random"}}}
    assert by_name["gaze_node"] == [config, overrides]
    assert by_name["stereo_node"] == [config]
    (goal,) = [a for a in built if type(a).__name__ == "ExecuteProcess"]
    assert goal.kwargs["cmd"] == ["gaze-nav-bringup", "--goal-only", "--config", config, "--scenario", scenario]
    assert [a.kwargs["executable"] for a in built if type(a).__name__ == "Node" and a.kwargs["package"] == "rviz2"] \
        == ["rviz2"]


def test_rviz_config_shows_the_graph():
    config = yaml.safe_load((ROOT / "config" / "gaze_nav.rviz").read_text())
    manager = config["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == "odom"
    displays = {d["Class"].split("/")[-1] + ":" + str(d.get("Topic", {}).get("Value", "")): d
                for d in manager["Displays"]}
    for key in ("Grid:", "TF:", "Map:/occupancy/grid", "Map:/occupancy/entropy", "PointCloud2:/occupancy/voxels",
                "Path:/planner/path", "GridCells:/planner/explored", "PointStamped:/gaze/target",
                "MarkerArray:/gaze/candidates", "Image:/stereo/left/image_rect"):
        assert key in displays, key
    for latched in ("Map:/occupancy/grid", "Map:/occupancy/entropy", "PointCloud2:/occupancy/voxels",
                    "Path:/planner/path"):
        assert displays[latched]["Topic"]["Durability Policy"] == "Transient Local", latched
    assert displays["Image:/stereo/left/image_rect"]["Topic"]["Reliability Policy"] == "Best Effort"


# ------------------------------------------------------------------------------- bringup, real nodes
_MISSING = [n for n in NODES if importlib.util.find_spec(f"gaze_nav.nodes.{n}") is None]
needs_nodes = pytest.mark.skipif(bool(_MISSING), reason=f"node modules missing: {_MISSING}")


#: The bringup's status line, e.g. ``[   3.0 s] maps 1 | paths 0 | ...``.
STATUS_LINE = re.compile(r"^\[\s*\d+\.\d s\] maps \d+ \| paths \d+ \| gaze targets \d+ \| path entropy ")


def _bringup_env() -> dict[str, str]:
    """This checkout's sources first (the console scripts may belong to an older install)."""
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONUNBUFFERED": "1"}


def _bringup(*args: str, **kwargs) -> subprocess.Popen:
    argv = [sys.executable, "-m", "gaze_nav.tools.bringup", "--config", str(ROOT / "config" / "gaze_nav.yaml"),
            "--status-period", "1", *args]
    return subprocess.Popen(argv, env=_bringup_env(), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, **kwargs)


def _started_pids(output: str) -> dict[str, int]:
    return {m[1]: int(m[2]) for m in re.finditer(r"^started (\w+) \(pid (\d+)\)", output, re.MULTILINE)}


@needs_nodes
def test_bringup_runs_records_and_stops_cleanly_after_duration(tmp_path):
    from rosbags.rosbag2 import Reader

    from gaze_nav.tools.bag_reader import header_stamp_ns

    bag, logs = tmp_path / "bag", tmp_path / "logs"
    process = _bringup("--duration", "10", "--strategy", "random", "--record", str(bag), "--log-dir", str(logs))
    try:
        output, _ = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    pids = _started_pids(output)
    assert set(pids) == set(NODES), output
    _assert_gone(*pids.values())
    assert process.returncode == 0, output
    assert "stopping: duration of 10 s reached" in output and "all nodes exited cleanly" in output
    assert "DDS between the node processes: " in output
    assert any(STATUS_LINE.match(line) for line in output.splitlines()), output
    assert "strategy random" in (logs / "gaze_node.log").read_text()  # the override reached the node
    with Reader(bag) as reader:
        topics = {c.topic: c for c in reader.connections}
        # every node's publishers were discovered and recorded, the goal with its latched QoS; the stereo
        # products are left out by default, the cameras thinned to 10 Hz with both eyes on the same stamps
        for topic in ("/kobian_bridge/transforms", "/stereo/left/image_rect", "/occupancy/grid", "/planner/path",
                      "/gaze/target", "/goal_pose"):
            assert topic in topics, (topic, sorted(topics))
        assert "/stereo/points" not in topics and "/stereo/disparity" not in topics
        assert topics["/goal_pose"].msgcount == 1
        stamps = {side: [header_stamp_ns(data)
                         for _, _, data in reader.messages([topics[f"/stereo/{side}/image_rect"]])]
                  for side in ("left", "right")}
    # the same pairs in both eyes, but at the recording's two ends (it can start, as it can stop, between the
    # two images of a pair) ...
    both = sorted(set(stamps["left"]) | set(stamps["right"]))
    assert stamps["left"] and set(stamps["left"]) ^ set(stamps["right"]) <= {both[0], both[-1]}
    # ... and one per 0.1 s bin of stamps
    assert len(stamps["left"]) == len({stamp // 100_000_000 for stamp in stamps["left"]})


@needs_nodes
def test_in_process_bringup_stops_cleanly_on_sigint():
    process = _bringup("--in-process", "--duration", "60")
    lines = []
    try:
        for line in process.stdout:  # wait for the first status line: the graph is up
            lines.append(line)
            if STATUS_LINE.match(line):
                break
        assert any("created gaze_node in process" in line for line in lines), "".join(lines)
        process.send_signal(signal.SIGINT)
        rest, _ = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    output = "".join(lines) + rest
    assert process.returncode == 0, output
    assert "stopping: SIGINT received" in output and "all nodes exited cleanly" in output


@needs_nodes
def test_killed_bringup_leaves_no_node_behind():
    process = _bringup("--duration", "60")
    output = ""
    try:
        while len(_started_pids(output)) < len(NODES):
            line = process.stdout.readline()
            assert line, output
            output += line
        pids = _started_pids(output)
        time.sleep(2.0)
    finally:
        process.kill()  # no chance to stop its children: the death signal does
        process.communicate(timeout=10)
    deadline = time.monotonic() + 15.0
    while any(process_alive(pid) for pid in pids.values()) and time.monotonic() < deadline:
        time.sleep(0.1)
    _assert_gone(*pids.values())
