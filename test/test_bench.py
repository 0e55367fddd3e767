"""Smoke tests of ``gaze-nav-bench``: it runs and reports every figure with its baseline.

Speed is not asserted (the bench is not a test): only that every figure of the issue is present, with
ours, the baseline measured in the same run, the ratio, the goal and met / not met -- or an explicit
``unavailable`` with its reason, never a silent skip.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gaze_nav.tools import bench, octomap_baseline

ROOT = Path(__file__).resolve().parents[1]


def _check_figure(name: str, figure: dict) -> None:
    """Every figure: ok with ours / baseline / ratio / goal / met, or unavailable with a reason."""
    assert figure["figure"] == name
    assert figure["status"] in ("ok", "unavailable"), f"{name}: {figure['status']}: {figure.get('reason')}"
    if figure["status"] == "unavailable":
        assert figure["reason"], f"{name} is unavailable without a reason"
        return
    assert figure["ours"]["median"] is not None and figure["ours"]["p90"] >= figure["ours"]["median"]
    assert figure["baseline"]["status"] == "ok" and figure["baseline"]["median"] > 0.0
    assert figure["ratio"] is not None and figure["ratio"] > 0.0
    assert figure["goal"] and isinstance(figure["met"], bool)


def test_quick_run_reports_every_figure(tmp_path: Path) -> None:
    """``gaze-nav-bench --quick --json FILE`` (short loop window and live runs) reports every figure,
    both variants of the loop and of the live runs, and prints a table row for each."""
    out = tmp_path / "bench.json"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONPATH=str(ROOT))
    done = subprocess.run(
        [sys.executable, "-m", "gaze_nav.tools.bench", "--quick", "--loop-s", "2", "--live-s", "30",
         "--repeats", "5", "--json", str(out)],
        capture_output=True, text=True, timeout=400, env=env, cwd=ROOT)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    report = json.loads(out.read_text())
    assert report["figures_requested"] == list(bench.FIGURES)
    assert set(report["figures"]) == set(bench.FIGURES)
    for name in bench.FIGURES:
        _check_figure(name, report["figures"][name])
        assert name in done.stdout
    loop = report["figures"]["loop_30hz"]
    if loop["status"] == "ok":
        assert set(loop["variants"]) == {"processes", "in_process"}
        for variant in loop["variants"].values():
            # warm-up 2 s + 2 s window + 1.5 s grace at 30 Hz
            assert variant["pairs_published"] == 165
            assert 0 <= variant["dropped_pairs"] <= variant["pairs_published"]
            assert variant["maps"] == variant["ours"]["n"] and variant["decisions"] == variant["gaze"]["n"]
        assert "loop_30hz[processes]" in done.stdout and "loop_30hz[in_process]" in done.stdout
    for name in ("mock_camera", "walk_ratio"):
        figure = report["figures"][name]
        assert set(figure["variants"]) == {"processes", "in_process"}
        for variant in figure["variants"].values():
            assert variant["camera_hz"] > 0.0 and variant["maps"] >= 1 and variant["first_path_duration_s"] > 0.0
        assert f"{name}[processes]" in done.stdout and f"{name}[in_process]" in done.stdout


def test_missing_compiler_is_reported_not_skipped(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Without a C++ compiler the OctoMap baseline is ``unavailable`` with the reason, ours is still
    measured, and the table says so."""
    def no_compiler() -> str:
        raise octomap_baseline.BaselineUnavailableError("no C++ compiler found (set CXX, or install g++)")

    monkeypatch.setattr(octomap_baseline, "find_compiler", no_compiler)
    settings = bench.Settings(integration_repeats=3)
    report = bench.run(["integration_vs_octomap"], settings, quick=True)
    figure = report["figures"]["integration_vs_octomap"]
    assert figure["status"] == "unavailable"
    assert "no C++ compiler" in figure["reason"]
    assert figure["baseline"]["status"] == "unavailable" and figure["ratio"] is None and figure["met"] is None
    assert figure["ours"]["n"] == 3
    table = bench.format_table(report)
    assert "unavailable" in table and "no C++ compiler" in table


def test_octomap_scan_file_round_trip(tmp_path: Path) -> None:
    """The scan file the C++ program reads: header, pose (translation + quaternion) and float32 points."""
    points = np.array([[1.0, 2.0, 3.0], [-0.5, 0.25, 4.0]], dtype=np.float32)
    pose = np.eye(4)
    pose[:3, 3] = (0.5, -1.0, 1.25)
    path = tmp_path / "scans.gnpc"
    octomap_baseline.write_scans(path, [(points, pose)])
    data = path.read_bytes()
    assert data[:4] == b"GNPC"
    assert np.frombuffer(data[4:12], "<u4").tolist() == [1, 1]
    header = np.frombuffer(data[12:68], "<f8")
    assert header.tolist() == [0.5, -1.0, 1.25, 0.0, 0.0, 0.0, 1.0]
    assert int(np.frombuffer(data[68:76], "<u8")[0]) == 2
    np.testing.assert_array_equal(np.frombuffer(data[76:], "<f4").reshape(-1, 3), points)


def test_loop_children_get_the_fastdds_profile_unless_the_caller_names_one(monkeypatch: pytest.MonkeyPatch,
                                                                           tmp_path: Path) -> None:
    """The loop's nodes run with the shared-memory profile (a segment of SHM_SEGMENT_BYTES, no other
    transport than shared memory and UDPv4); a profile the caller exported wins; no profile, no variable."""
    import xml.etree.ElementTree as ElementTree

    from gaze_nav.ros.qos import FASTDDS_PROFILE_ENV, SHM_SEGMENT_BYTES, use_fastdds_profile, write_fastdds_profile

    path = write_fastdds_profile(tmp_path)
    ns = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ElementTree.parse(path).getroot()
    descriptors = {d.findtext("p:transport_id", namespaces=ns): d
                   for d in root.iterfind(".//p:transport_descriptor", ns)}
    assert {d.findtext("p:type", namespaces=ns) for d in descriptors.values()} == {"SHM", "UDPv4"}
    assert descriptors["gaze_nav_shm"].findtext("p:segment_size", namespaces=ns) == str(SHM_SEGMENT_BYTES)
    participant = root.find("p:participant", ns)
    assert participant.get("is_default_profile") == "true"
    assert participant.findtext("p:rtps/p:useBuiltinTransports", namespaces=ns) == "false"
    assert [t.text for t in participant.iterfind("p:rtps/p:userTransports/p:transport_id", ns)] == [
        "gaze_nav_shm", "gaze_nav_udp"]

    monkeypatch.delenv(FASTDDS_PROFILE_ENV, raising=False)
    env = bench._child_env()
    use_fastdds_profile(env, tmp_path)
    assert env[FASTDDS_PROFILE_ENV] == str(path)
    env = bench._child_env()
    use_fastdds_profile(env, tmp_path, "--default-dds")
    assert FASTDDS_PROFILE_ENV not in env
    monkeypatch.setenv(FASTDDS_PROFILE_ENV, "/elsewhere.xml")
    env = bench._child_env()
    use_fastdds_profile(env, tmp_path)
    assert env[FASTDDS_PROFILE_ENV] == "/elsewhere.xml"


def test_the_machine_line_names_the_clock_and_the_python_calibration() -> None:
    # the calibration is CPU time of a fixed loop: a longer loop takes longer
    assert 0.0 < bench.python_loop_ms(10_000, rounds=1) < bench.python_loop_ms(1_000_000, rounds=1)
    machine = bench.machine_info()
    assert machine["python_loop_ms"] > 0.0 and machine["cores"] >= 1
    report = {"quick": False, "machine": {**machine, "cpu": "Some CPU", "cpu_mhz": 1996.2, "python_loop_ms": 113.2,
                                          "load_average_1m": 0.5},
              "figures_requested": [], "figures": {}}
    header = bench.format_table(report).splitlines()[0]
    assert header.startswith("gaze-nav-bench: Some CPU at 2.0 GHz, ")
    assert ", a Python loop of 1,000,000 additions in 113 ms, " in header
    report["machine"].update(cpu_mhz=None, python_loop_ms=None)  # no clock in /proc/cpuinfo, an older report
    header = bench.format_table(report).splitlines()[0]
    assert " GHz" not in header and "Python loop" not in header and header.startswith("gaze-nav-bench: Some CPU, ")
