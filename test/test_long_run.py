"""Long run: the paper scenario for 10 minutes at the camera rate, memory and queues bounded.

Only with ``--long-run``. The five nodes run as separate processes (the bringup's command lines) with
the parameters file's camera rate (30 Hz: the bridge renders as fast as it can, the heaviest load) and
walking. Every ``SAMPLE_S`` the test reads each node's resident memory from ``/proc/<pid>/status`` and
its ``/diagnostics``. Asserted, after a warm-up (a quarter of the run, at most one minute):

- the resident memory of every node grows by less than 5 % (median of the last samples against the
  median of the first samples after the warm-up);
- the stereo node's queue of incomplete stereo sets (``pending_sets``) stays within its bound;
- the stereo node's dropped-set count does not grow faster than in the first minute (the warm-up);
- every node still works at the end (its activity counters grew in the last sample period) and no
  node exited.

``GAZE_NAV_LONG_RUN_S`` sets the duration [s] (default 600). The figures are printed (``-s``).
"""

from __future__ import annotations

import os
import statistics
import sys
import time

import pytest
from test_faults import ACTIVITY, NODES, NodeProcesses, Probe, graph_environment, graph_overrides, rss_kib

DURATION_S = float(os.environ.get("GAZE_NAV_LONG_RUN_S", "600"))
SAMPLE_S = 5.0
MAX_GROWTH = 0.05
#: The stereo node's StereoPairer queue_size (incomplete sets kept).
PAIRER_QUEUE = 10


@pytest.fixture
def long_run(request):
    if not request.config.getoption("--long-run"):
        pytest.skip("long run: pass --long-run (GAZE_NAV_LONG_RUN_S sets the duration, default 600 s)")


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def test_long_run_memory_and_queues_stay_bounded(long_run, tmp_path):
    domain_id = int(os.environ.get("ROS_DOMAIN_ID", "22"))
    processes = NodeProcesses(tmp_path / "logs", graph_overrides(camera_rate_hz=30.0), graph_environment(domain_id))
    probe = Probe(domain_id, name="long_run_probe")
    samples: list[tuple[float, dict[str, int | None]]] = []
    try:
        for name in NODES:
            processes.start(name)
        started = time.monotonic()
        warmup_s = min(60.0, DURATION_S / 4.0)
        while time.monotonic() - started < DURATION_S:
            probe.spin_for(SAMPLE_S)
            samples.append((time.monotonic() - started,
                            {name: rss_kib(processes.processes[name].pid) for name in NODES}))
            assert not processes.unexpected_exits(), processes.unexpected_exits()
        elapsed = time.monotonic() - started

        # memory: median of the first samples after the warm-up against the median of the last ones
        settled = [s for t, s in samples if t >= warmup_s]
        window = max(3, len(settled) // 5)
        growth = {}
        for name in NODES:
            first = _median([s[name] for s in settled[:window] if s[name]])
            last = _median([s[name] for s in settled[-window:] if s[name]])
            growth[name] = (first, last, (last - first) / first)

        # queues and drops, from the stereo node's diagnostics
        pending = [v for _, v in probe.series("stereo_node", "pending_sets")]
        dropped = probe.series("stereo_node", "pairs_dropped")
        processed = probe.series("stereo_node", "pairs_processed")
        t0 = dropped[0][0]

        def value_at(series, t):
            return next((v for tt, v in series if tt >= t), series[-1][1])

        first_rate = (value_at(dropped, t0 + warmup_s) - dropped[0][1]) / warmup_s
        rest_rate = (dropped[-1][1] - value_at(dropped, t0 + warmup_s)) / max(1.0, dropped[-1][0] - t0 - warmup_s)

        summary = {
            "duration_s": round(elapsed, 1),
            "rss_kib_first_last_growth": {n: (int(f), int(last), f"{g * 100:+.2f} %") for n, (f, last, g)
                                          in growth.items()},
            "pending_sets_max": max(pending) if pending else None,
            "pairs_processed": processed[-1][1] if processed else None,
            "pairs_dropped": dropped[-1][1],
            "dropped_per_s_first": round(first_rate, 3),
            "dropped_per_s_rest": round(rest_rate, 3),
            "bridge": {k: probe.value("kobian_bridge", k) for k in ("frames", "time_s", "frames_skipped",
                                                                    "reached_goal", "collided")},
            "rss_mib_every_30_s": {n: [round(s[n] / 1024, 1) for t, s in samples[::6] if s[n]] for n in NODES},
        }
        print(f"long run summary: {summary}", file=sys.stderr)

        for name, (first, last, g) in growth.items():
            assert g < MAX_GROWTH, f"{name}: resident memory grew {g * 100:.1f} % ({first} -> {last} KiB)"
        assert pending, "the stereo node does not report pending_sets"
        assert max(pending) <= PAIRER_QUEUE + 1, pending
        # 20 % margin plus one set per minute of slack for a rate near zero
        assert rest_rate <= 1.2 * first_rate + 1.0 / 60.0, summary
        last_period = time.monotonic() - 3 * SAMPLE_S
        for name in NODES:
            series = probe.series(name, ACTIVITY[name], last_period)
            assert len(series) >= 2 and series[-1][1] > series[0][1], f"{name} stopped working: {series}"
    finally:
        processes.stop()
        probe.close()
