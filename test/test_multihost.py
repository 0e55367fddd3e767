"""Across machines: the graph split over two "hosts" (network namespaces joined by a veth pair).

Host A runs ``kobian_bridge`` and ``stereo_node`` (the robot side: cameras, images, point clouds);
host B runs ``occupancy_node``, ``planner_node`` and ``gaze_node``. Discovery is unicast over the link
only (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` + ``ROS_STATIC_PEERS`` = the other end's address; no
multicast, and the namespaces have no route anywhere else). A probe on host A publishes the goal and
reads ``/diagnostics``. Asserted: the loop closes across the link (the clouds cross A → B, the maps,
paths and gaze decisions are made on B, and gaze targets arrive at the bridge on A, counted in its
``gaze_targets``), every node on B is seen from A, and the link carried the traffic.

The test creates and removes the namespaces (also on failure) and skips, naming the reason, without
``ip`` (iproute2) or without the privilege to create namespaces.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from test_faults import NODES, NodeProcesses, graph_environment, graph_overrides

from gaze_nav.tools import netns

HOST_OF = {"kobian_bridge": 0, "stereo_node": 0, "occupancy_node": 1, "planner_node": 1, "gaze_node": 1}
DOMAIN_ID = 23
TEST_DIR = Path(__file__).resolve().parent

#: Run inside host A: publish the goal, wait for gaze targets at the bridge, print what was seen (JSON).
PROBE = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, {test_dir!r})
    from test_faults import Probe
    probe = Probe({domain}, name="multihost_probe")
    nodes = {nodes!r}
    ok = probe.spin_until(lambda: probe.value("kobian_bridge", "gaze_targets") >= 2
                          and nodes <= {{r.node for r in probe.reports}}, {timeout})
    bridge = probe.latest("kobian_bridge")
    print(json.dumps({{"ok": ok, "bridge": dict(bridge.values) if bridge else None,
                       "nodes": sorted({{r.node for r in probe.reports}})}}), flush=True)
    probe.close()
""")


@pytest.fixture
def two_hosts():
    """Two network namespaces joined by a veth pair; skips without ``ip`` or without the privilege."""
    if not netns.ip_available():
        pytest.skip("iproute2 'ip' is not installed (apt-get install iproute2)")
    try:
        pair = netns.create(f"gn{os.getpid() % 100000}")
    except netns.NetnsError as error:
        pytest.skip(f"cannot create network namespaces here (needs root / CAP_SYS_ADMIN): {error}")
    try:
        yield pair
    finally:
        netns.remove(pair)
        assert not any(ns in subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
                       for ns in pair.namespaces)


def test_the_loop_closes_across_two_hosts(two_hosts, tmp_path):
    pair = two_hosts
    envs = {side: netns.host_environment(pair, side, graph_environment(DOMAIN_ID)) for side in (0, 1)}
    processes = NodeProcesses(
        tmp_path / "logs", graph_overrides(walk=False), envs[0],
        env_of={name: envs[side] for name, side in HOST_OF.items()},
        prefix_of={name: netns.exec_prefix(pair.namespaces[side]) for name, side in HOST_OF.items()},
    )
    before = netns.link_bytes(pair, 0)
    probe = None
    try:
        for name in NODES:
            processes.start(name)
        code = PROBE.format(test_dir=str(TEST_DIR), domain=DOMAIN_ID, timeout=60.0, nodes=set(NODES))
        probe = subprocess.Popen([*netns.exec_prefix(pair.namespaces[0]), sys.executable, "-c", code],
                                 env=envs[0], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out, err = probe.communicate(timeout=90.0)
        assert probe.returncode == 0, err[-2000:]
        seen = json.loads(out.strip().splitlines()[-1])
        logs = {name: processes.log_tail(name) for name in NODES}
        assert not processes.unexpected_exits(), (processes.unexpected_exits(), logs)
        assert seen["ok"], f"no gaze targets reached the bridge: {seen}\n{logs}"
        assert seen["bridge"]["gaze_targets"] >= 2
        assert set(NODES) <= set(seen["nodes"]), seen["nodes"]  # host B's nodes are seen from host A
        rx, tx = (now - then for now, then in zip(netns.link_bytes(pair, 0), before))
        # clouds A -> B (hundreds of kB each); maps, paths, gaze targets and diagnostics B -> A
        assert tx > 1_000_000 and rx > 100_000, (rx, tx)
        print(f"veth host A: sent {tx / 1e6:.1f} MB, received {rx / 1e6:.1f} MB; bridge {seen['bridge']}",
              file=sys.stderr)
    finally:
        if probe is not None and probe.poll() is None:
            probe.kill()
            probe.communicate()
        results = processes.stop()
        time.sleep(0.2)
        assert all(r.returncode is not None for r in results), results
