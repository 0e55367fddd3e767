"""``gaze-nav-bringup --in-process``, run as a user runs it, long enough to fail.

All five nodes share one interpreter, each in its own executor and thread: a callback that raises (such as
rclpy's race on a timer cancelled while another thread has it ready, which a multi-threaded executor ran
into) stops the bringup with "a node callback raised" and a non-zero exit status, and a search that holds
the interpreter starves the camera. The run walks the
paper's room for a minute and must stay clean, with one map per iteration (``iteration_period_s``,
1 s of camera time) and a gaze target every ``gaze_period`` iterations.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DURATION_S = 65.0


def _last_status(output: str) -> dict[str, float]:
    """The counters of the bringup's last status line (``maps 7 | paths 6 | gaze targets 2 | ...``)."""
    lines = [line for line in output.splitlines() if re.match(r"\[\s*[\d.]+ s\] maps ", line)]
    assert lines, f"no status line in the output:\n{output[-3000:]}"
    elapsed = float(re.match(r"\[\s*([\d.]+) s\]", lines[-1]).group(1))
    counts = {key: float(value) for key, value in re.findall(r"(maps|paths|gaze targets) (\d+)", lines[-1])}
    recovery = re.search(r"of them recovery (\d+)", lines[-1])
    return {"elapsed_s": elapsed, **counts, "recovery": float(recovery.group(1)) if recovery else 0.0}


def test_in_process_walk_runs_a_minute_without_a_callback_error() -> None:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    done = subprocess.run(
        [sys.executable, "-m", "gaze_nav.tools.bringup", "--in-process", "--walk",
         "--duration", str(DURATION_S), "--status-period", "5"],
        capture_output=True, text=True, timeout=DURATION_S + 90.0, env=env, cwd=ROOT)
    output = done.stdout + done.stderr
    assert "a node callback raised" not in output, output[-4000:]
    assert "Traceback" not in output, output[-4000:]
    assert done.returncode == 0, output[-4000:]
    assert "all nodes exited cleanly" in output
    status = _last_status(done.stdout)
    # one map per second of camera time (the mock's clock follows the wall clock), minus start-up
    assert 0.7 * status["elapsed_s"] <= status["maps"] <= status["elapsed_s"] + 2, status
    assert status["paths"] >= status["maps"] - 2, status
    # gaze on iterations 3, 7, 11, ...: one target per four maps (the strategy's, or the recovery's on an iteration
    # without a walkable path), and the recovery's looks on the other such iterations (the held path at the start)
    scheduled = (status["maps"] - 3) // 4 + 1
    assert scheduled - 2 <= status["gaze targets"] <= scheduled + status["recovery"] + 2, status
