"""``gaze-nav-bench``: every stage against its best baseline in the same run, and the loop against 30 Hz.

Numbers on a shared machine are noisy, so every figure is a ratio against a baseline measured in the
same run (interleaved with ours where both run in this process). Inputs are fixed: stereo pairs rendered
once by the simulator (:mod:`gaze_nav.tools.bench_inputs`, cached), then replayed, so rendering is
never counted. Figures (median and p90 over the repetitions):

``integration_vs_octomap``
    one recorded 320 x 240 stereo cloud into the 61 x 61 x 5 grid (``EgocentricOccupancyGrid.integrate``)
    vs OctoMap (C++, ``insertPointCloud`` with discretized insertion, 0.15 m, same max range, same
    clouds and poses in the same order; :mod:`gaze_nav.tools.octomap_baseline`). Goal: ours >= 3x faster.
``stereo_node_overhead``
    Image + CameraInfo messages in -> PointCloud2 out through ``StereoNode.add`` (pairing, conversion,
    the core, the cloud message, publish), in-process, vs raw ``cv2.StereoBM.compute`` +
    ``cv2.reprojectImageTo3D`` on the same pair. Goal: <= 1.5x.
``executor_overhead``
    the CPU per second of a ``gaze_node`` process taking the robot's 90 transforms a second (30 Hz, three
    per frame) on the executor gaze_nav's nodes spin on (rclpy's events executor,
    :mod:`gaze_nav.ros.executors`) vs rclpy's ``SingleThreadedExecutor``, rounds alternating
    (:mod:`gaze_nav.tools.bench_executor`). Goal: < 1x.
``plan_vs_frame``
    replans (costmap from the top view + search) on *mapped* rooms: the maps of a replay after 1 to
    300 frames and of the three shipped scenarios, each with its scenario's goal
    (:func:`gaze_nav.tools.plan_cases.mapped_plan_cases`), vs the camera frame period 1/30 s.
    Goal: p90 of plan time / frame period <= 0.3.
``loop_30hz``
    stereo, occupancy, planner and gaze nodes as separate processes (and, variant ``in_process``, in one
    child process, an executor and thread each); the bench itself replays the recorded pairs at
    30 Hz as the bridge would (images, camera infos, ``/kobian_bridge/transforms``, the goal), with the
    nodes' own iteration clock (``iteration_period_s``, the default gaze schedule). It measures, for the
    last pair of each iteration (the map's stamp), image stamp -> ``/planner/path`` and, on gaze
    iterations, -> ``/gaze/target`` (arrival wall time minus the wall time the pair with that stamp was
    published), and dropped pairs (pairs published minus clouds the occupancy node integrated, from its
    ``/diagnostics`` counters after the run). Goal: 0 dropped, p50 <= 33 ms, p99 <= 66 ms. The node
    processes run with the Fast DDS profile :data:`gaze_nav.ros.qos.FASTDDS_PROFILE_XML` (clouds through
    shared memory; ``--default-dds``: Fast DDS's defaults, the clouds as UDP fragments). The recorded head
    sweep stands still, so the planner plans the standing way (``known_radius_m`` 0, as the standing
    experiment: a held path would be an empty one).
``mock_camera``
    the whole graph as a user runs it (``gaze-nav-bringup --walk`` on the paper's room, processes and
    ``--in-process``): stereo pairs per second the mock publishes, counted by the bench's own
    subscriber in another process, vs the camera's 30 Hz. Goal: >= 30 Hz. The same runs give the map
    -> path latency (one map per iteration) measured from outside: each map's first path (a second path
    with a map's stamp, the turn in place the gaze recovery asks for after a stop, is counted apart).
``walk_ratio``
    the same live runs: time from the first ``/planner/path`` to the robot within 0.3 m of the goal
    (``/odom``), divided by the duration of that first path. Goal: <= 1.5.
``scale``
    640 x 480 pairs (128 disparities, the same depth range) and a 121 x 121 x 10 grid at 0.075 m
    (0.15 m layers, the same volume): stereo + integration back to back in-process, sustained rate vs
    the camera's 30 Hz. Goal: >= 15 Hz.

A figure whose module or baseline is missing is reported as ``unavailable`` with the reason (stdout
table and JSON), never skipped silently. ``--profile`` adds the top functions (cProfile, a separate
untimed pass) of each in-process figure; the loop reports each node's own stage timings from
``/diagnostics``. The bench is not a test: it asserts nothing about speed.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import importlib
import json
import math
import os
import platform
import pstats
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gaze_nav.tools.bench_inputs import Recording, RecordingSpec, cache_dir, record
from gaze_nav.tools.supervisor import Supervisor

FIGURES = ("integration_vs_octomap", "stereo_node_overhead", "executor_overhead", "plan_vs_frame", "loop_30hz",
           "mock_camera", "walk_ratio", "scale")
#: The camera rate of the paper (KOBIAN's cameras) [Hz].
CAMERA_RATE_HZ = 30.0
FRAME_PERIOD_MS = 1000.0 / CAMERA_RATE_HZ
#: Nodes of the loop (the bridge is replaced by the bench's replay).
LOOP_NODES = ("stereo_node", "occupancy_node", "planner_node", "gaze_node")
#: Scale figure: image size, grid and disparities.
SCALE_SIZE = (640, 480)
SCALE_GRID = {"size_cells": (121, 121, 10), "resolution_xy_m": 0.075, "resolution_z_m": 0.15}
SCALE_DISPARITIES = 128
#: integration_vs_octomap alternates ours and OctoMap in chunks of this many insertions.
INTEGRATION_CHUNK = 10

SPEC_320 = RecordingSpec()
SPEC_640 = RecordingSpec(n_frames=30, width=SCALE_SIZE[0], height=SCALE_SIZE[1], sweep_yaw_deg=10.0,
                         sweep_pitch_deg=5.0)


class FigureUnavailableError(RuntimeError):
    """A figure cannot be measured here (a module or the baseline is missing); the message says why."""


@dataclass(frozen=True)
class Settings:
    """Repetitions and durations of one bench run."""

    integration_repeats: int = 200
    stereo_repeats: int = 200
    plan_repeats: int = 50
    scale_pairs: int = 90
    loop_s: float = 60.0
    loop_warmup_s: float = 3.0
    loop_grace_s: float = 2.0
    loop_variants: tuple[str, ...] = ("processes", "in_process")
    loop_dds_profile: bool = True
    executor_rounds: int = 3
    live_timeout_s: float = 120.0
    profile: bool = False
    keep_logs: Path | None = None

    @classmethod
    def quick(cls) -> Settings:
        """The ``--quick`` smoke preset."""
        return cls(integration_repeats=30, stereo_repeats=30, plan_repeats=10, scale_pairs=15, loop_s=10.0,
                   loop_warmup_s=2.0, loop_grace_s=1.5, live_timeout_s=30.0, executor_rounds=1)


@dataclass
class Bench:
    """Shared state of one run: settings, node parameters and the (lazily) recorded inputs."""

    settings: Settings
    params_file: Path
    params: dict[str, dict[str, Any]]
    cache: Path
    _recordings: dict[RecordingSpec, Recording] = field(default_factory=dict)
    live: dict[str, dict[str, Any]] | None = None

    def recording(self, spec: RecordingSpec) -> Recording:
        """The recorded pairs of ``spec`` (rendered once, cached).

        Raises FigureUnavailableError without the simulator."""
        if spec not in self._recordings:
            _require("gaze_nav.sim.render", "gaze_nav.sim.scene", "gaze_nav.core.kobian")
            self._recordings[spec] = record(spec, self.cache)
        return self._recordings[spec]

    def node_params(self, node: str) -> dict[str, Any]:
        """Parameters of ``node`` from the params file (``/**`` merged under the node's block)."""
        merged = dict(self.params.get("/**", {}))
        merged.update(self.params.get(node, {}))
        return merged


# ----------------------------------------------------------------------------------------- helpers
def _require(*modules: str) -> list[Any]:
    """Import ``modules``; a missing one raises FigureUnavailableError("<module> missing")."""
    loaded = []
    for name in modules:
        try:
            loaded.append(importlib.import_module(name))
        except ModuleNotFoundError as error:
            missing = error.name or name
            raise FigureUnavailableError(f"{missing} missing" if missing.startswith("gaze_nav") else
                                    f"{name} cannot be imported: {error}") from error
    return loaded


def summarize(values: Sequence[float] | np.ndarray, unit: str) -> dict[str, Any]:
    """Median, p90, p99, mean, min, max and count of ``values`` [unit]."""
    array = np.asarray(values, dtype=float)
    if array.size == 0:
        return {"n": 0, "unit": unit, "median": None, "p90": None, "p99": None}
    return {
        "n": int(array.size), "unit": unit, "median": float(np.median(array)),
        "p90": float(np.percentile(array, 90)), "p99": float(np.percentile(array, 99)),
        "mean": float(array.mean()), "min": float(array.min()), "max": float(array.max()),
    }


def _config_from(cls: type, values: dict[str, Any], **changes: Any) -> Any:
    """A frozen config dataclass from the matching keys of ``values`` (others at their defaults)."""
    names = {f.name for f in fields(cls)}
    kwargs = {k: (tuple(v) if isinstance(v, list) else v) for k, v in values.items() if k in names}
    kwargs.update(changes)
    return cls(**kwargs)


def _profile(fn: Callable[[int], Any], repeats: int, top: int = 12) -> list[str]:
    """Top ``top`` functions by own time over ``repeats`` calls of ``fn(i)`` (a separate, untimed pass)."""
    profiler = cProfile.Profile()
    profiler.enable()
    for i in range(repeats):
        fn(i)
    profiler.disable()
    stats = pstats.Stats(profiler)
    rows = []
    for (filename, line, name), (_cc, calls, tottime, cumtime, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        rows.append((tottime, cumtime, calls, f"{name} ({Path(filename).name}:{line})"))
    rows.sort(reverse=True)
    return [f"{1e3 * tt / repeats:8.3f} ms/call own, {1e3 * ct / repeats:8.3f} ms/call cum, "
            f"{calls / repeats:7.1f} calls  {where}" for tt, ct, calls, where in rows[:top]]


def _figure(name: str, ours: dict[str, Any], baseline: dict[str, Any], ratio: float | None,
            ratio_definition: str, goal: str, met: bool | None, **extra: Any) -> dict[str, Any]:
    """One figure's result record."""
    result = {"figure": name, "status": "ok", "reason": None, "ours": ours, "baseline": baseline,
              "ratio": ratio, "ratio_definition": ratio_definition, "goal": goal, "met": met}
    result.update(extra)
    return result


def _stereo_clouds(recording: Recording, stereo_cfg: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """(points in the left optical frame, T_odom_left) of every recorded pair, via the stereo core."""
    from gaze_nav.core.stereo import StereoProcessor

    processor = StereoProcessor(stereo_cfg)
    clouds = []
    for i in range(len(recording)):
        result = processor.process(recording.left[i], recording.right[i], recording.left_model,
                                   recording.right_model)
        clouds.append((result.points_m, recording.t_odom_left(i)))
    return clouds


# ----------------------------------------------------------------------------------------- figures
def figure_integration(bench: Bench) -> dict[str, Any]:
    """``integration_vs_octomap``: ours vs OctoMap on the same recorded clouds."""
    (stereo_mod, occupancy_mod) = _require("gaze_nav.core.stereo", "gaze_nav.core.occupancy")
    from gaze_nav.tools import octomap_baseline

    settings = bench.settings
    recording = bench.recording(SPEC_320)
    stereo_cfg = _config_from(stereo_mod.StereoConfig, bench.node_params("stereo_node"))
    occ_cfg = _config_from(occupancy_mod.OccupancyConfig, bench.node_params("occupancy_node"))
    clouds = _stereo_clouds(recording, stereo_cfg)
    warmup = min(3, len(clouds))
    repeats = settings.integration_repeats

    grid = occupancy_mod.EgocentricOccupancyGrid(occ_cfg)
    for i in range(warmup):
        grid.integrate(*clouds[i % len(clouds)])
    points_per_cloud = float(np.mean([len(c[0]) for c in clouds]))
    details = {"clouds": len(clouds), "points_per_cloud_mean": points_per_cloud,
               "image_size": [recording.spec.width, recording.spec.height], "warmup": warmup,
               "max_range_m": occ_cfg.max_range_m, "interleaved_chunk": INTEGRATION_CHUNK}
    label = (f"OctoMap OcTree.insertPointCloud (C++, cmeel-octomap), {occ_cfg.resolution_xy_m} m, max range "
             f"{occ_cfg.max_range_m} m, discretize=true")
    label_ours = (f"EgocentricOccupancyGrid.integrate, {'x'.join(map(str, occ_cfg.size_cells))} cells of "
                  f"{occ_cfg.resolution_xy_m} x {occ_cfg.resolution_xy_m} x {occ_cfg.resolution_z_m} m")
    times: list[float] = []
    next_index = warmup

    def ours_chunk(n: int) -> None:
        nonlocal next_index
        for _ in range(n):
            points, pose = clouds[next_index % len(clouds)]
            next_index += 1
            start = time.perf_counter()
            grid.integrate(points, pose)
            times.append(1e3 * (time.perf_counter() - start))

    # Interleaved in chunks (ours, then OctoMap on its own growing tree) so load drifts hit both alike.
    octomap_times: list[np.ndarray] = []
    unavailable = None
    try:
        with octomap_baseline.OctomapSession(clouds, occ_cfg.resolution_xy_m, occ_cfg.max_range_m, warmup,
                                             bench.cache) as session:
            done = 0
            while done < repeats:
                n = min(INTEGRATION_CHUNK, repeats - done)
                ours_chunk(n)
                octomap_times.append(session.insert(n))
                done += n
            octomap_stats = session.stats()
    except octomap_baseline.BaselineUnavailableError as error:
        unavailable = str(error)
        ours_chunk(repeats - len(times))
    ours = summarize(times, "ms")
    ours["label"] = label_ours
    profile = None
    if settings.profile:
        grid_p = occupancy_mod.EgocentricOccupancyGrid(occ_cfg)
        profile = _profile(lambda i: grid_p.integrate(*clouds[i % len(clouds)]), min(repeats, 30))
    if unavailable is not None:
        result = _figure("integration_vs_octomap", ours,
                         {"status": "unavailable", "reason": unavailable, "label": label}, None,
                         "OctoMap median / ours median (speed-up)", ">= 3x faster", None, details=details)
        result.update(status="unavailable", reason=f"OctoMap baseline: {unavailable}")
        if profile:
            result["profile"] = profile
        return result
    baseline = summarize(np.concatenate(octomap_times), "ms")
    baseline.update(status="ok", label=label, leaf_nodes=int(octomap_stats.get("leaf_nodes", 0)),
                    memory_bytes=int(octomap_stats.get("memory_bytes", 0)))
    speedup = baseline["median"] / ours["median"]
    result = _figure("integration_vs_octomap", ours, baseline, speedup,
                     "OctoMap median / ours median (speed-up)", ">= 3x faster", speedup >= 3.0,
                     details=details)
    if profile:
        result["profile"] = profile
    return result


def figure_stereo(bench: Bench) -> dict[str, Any]:
    """``stereo_node_overhead``: the node's message path vs raw OpenCV on the same pair."""
    import cv2

    (stereo_mod,) = _require("gaze_nav.core.stereo")
    (node_mod,) = _require("gaze_nav.nodes.stereo_node")
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from std_msgs.msg import Header

    from gaze_nav.conversions.camera_info import model_to_camera_info
    from gaze_nav.conversions.image import array_to_image
    from gaze_nav.conversions.time import ns_to_stamp

    settings = bench.settings
    recording = bench.recording(SPEC_320)
    params = bench.node_params("stereo_node")
    cfg = _config_from(stereo_mod.StereoConfig, params)
    repeats = settings.stereo_repeats
    n = len(recording)

    # Raw OpenCV: the same matcher settings, compute + float disparity + reprojectImageTo3D.
    matcher = stereo_mod.make_matcher(cfg)
    q = stereo_mod.reprojection_matrix(recording.left_model, recording.right_model)

    def raw(i: int) -> np.ndarray:
        disparity = matcher.compute(recording.left[i % n], recording.right[i % n])
        return cv2.reprojectImageTo3D(disparity.astype(np.float32) / 16.0, q)

    # The node's path: the four messages of one pair, each with a fresh stamp (built outside the timing).
    def messages(i: int) -> list[tuple[str, Any]]:
        header = Header(stamp=ns_to_stamp(recording.stamp_ns(i)))
        left_header = Header(stamp=header.stamp, frame_id=recording.left_model.frame_id)
        right_header = Header(stamp=header.stamp, frame_id=recording.right_model.frame_id)
        return [("left_info", model_to_camera_info(recording.left_model, left_header)),
                ("right_info", model_to_camera_info(recording.right_model, right_header)),
                ("left_image", array_to_image(recording.left[i % n], "mono8", left_header)),
                ("right_image", array_to_image(recording.right[i % n], "mono8", right_header))]

    context = Context()
    rclpy.init(context=context)
    node = None
    try:
        overrides = [Parameter(k, value=v) for k, v in params.items()
                     if k in {s.name for s in node_mod.PARAMETERS}]
        node = node_mod.StereoNode(context=context, parameter_overrides=overrides)
        published: list[Any] = []
        original_publish = node.points_pub.publish

        def publish(msg: Any) -> None:
            published.append(msg.width * msg.height)
            original_publish(msg)

        node.points_pub.publish = publish  # count the clouds that come out (the real publish still runs)
        batches = [messages(i) for i in range(repeats + 3)]
        ours_t, raw_t = [], []
        for i in range(repeats + 3):
            start = time.perf_counter()
            raw(i)
            mid = time.perf_counter()
            for slot, msg in batches[i]:
                node.add(slot, msg)
            stop = time.perf_counter()
            if i >= 3:  # warm-up
                raw_t.append(1e3 * (mid - start))
                ours_t.append(1e3 * (stop - mid))
        if len(published) != repeats + 3:
            raise RuntimeError(f"stereo_node published {len(published)} clouds for {repeats + 3} pairs")
        profile = None
        if settings.profile:
            extra = [messages(repeats + 3 + i) for i in range(min(repeats, 30))]
            profile = _profile(lambda i: [node.add(s, m) for s, m in extra[i]], len(extra))
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.shutdown(context=context)
    ours = summarize(ours_t, "ms")
    ours["label"] = "StereoNode.add x4 (Image + CameraInfo in -> PointCloud2 published), in-process"
    baseline = summarize(raw_t, "ms")
    baseline.update(status="ok", label=f"cv2.StereoBM.compute + reprojectImageTo3D ({cfg.num_disparities} "
                    f"disparities, block {cfg.block_size})")
    ratio = ours["median"] / baseline["median"]
    result = _figure("stereo_node_overhead", ours, baseline, ratio, "ours median / raw OpenCV median",
                     "<= 1.5x", ratio <= 1.5, details={"points_per_cloud_mean": float(np.mean(published)),
                                            "image_size": [recording.spec.width, recording.spec.height]})
    if profile:
        result["profile"] = profile
    return result


def figure_plan(bench: Bench) -> dict[str, Any]:
    """``plan_vs_frame``: replans on mapped rooms (:mod:`gaze_nav.tools.plan_cases`) vs the frame period."""
    costmap_mod, motions_mod, planner_mod, cases_mod = _require(
        "gaze_nav.core.costmap", "gaze_nav.core.motions", "gaze_nav.core.planner", "gaze_nav.tools.plan_cases")
    settings = bench.settings
    params = {node: bench.node_params(node) for node in ("stereo_node", "occupancy_node")}
    cases = cases_mod.mapped_plan_cases(params=params, cache=bench.cache)
    p = bench.node_params("planner_node")
    motions = motions_mod.generate_motions(p.get("max_turn_deg", 30.0), p.get("turn_step_deg", 15.0),
                                           p.get("step_m", 0.15))
    planner = planner_mod.Planner(_config_from(planner_mod.PlannerConfig, p, motions=motions))
    search_mod, support_mod = _require("gaze_nav.core.search", "gaze_nav.nodes.planner_support")
    t_warm = time.perf_counter()
    search_mod.warm_up()  # the kernels' JIT or cache load, as the node does at start-up
    warm_up_s = time.perf_counter() - t_warm
    from gaze_nav.geometry import invert, planar_transform, yaw_of

    inflation = support_mod.inflation_from(p)
    repeats = max(2, settings.plan_repeats // 5)
    stages: dict[str, list[float]] = {"align_to_odom": [], "build_costmap": [], "plan": []}

    def replan(i: int) -> Any:
        """What planner_node does per map: the costmap on the odom lattice (``costmap_in_odom``), then plan."""
        case = cases[i % len(cases)]
        values, start, goal, inside = case.values, case.start, case.goal, None
        t0 = time.perf_counter()
        if p.get("costmap_in_odom", True):
            values, odom_from_aligned, inside = costmap_mod.align_to_odom(values, case.resolution_m,
                                                                        case.t_odom_corner)
            aligned_from_corner = invert(odom_from_aligned) @ case.t_odom_corner
            pose = aligned_from_corner @ planar_transform(*start)
            start = (float(pose[0, 3]), float(pose[1, 3]), yaw_of(pose[:3, :3]))
            g = aligned_from_corner @ np.array([goal[0], goal[1], 0.0, 1.0])
            goal = (float(g[0]), float(g[1]))
        t1 = time.perf_counter()
        costmap = costmap_mod.build_costmap(values, case.resolution_m, p.get("footprint_m", 0.60),
                                            footprint_model=p.get("footprint_model", "oriented"), inflation=inflation,
                                            footprint_margin_m=p.get("footprint_margin_m", 0.0), inside=inside,
                                            num_headings=round(360.0 / p.get("turn_step_deg", 15.0)))
        t2 = time.perf_counter()
        result = planner.plan(costmap, start, goal)
        for name, seconds in zip(stages, (t1 - t0, t2 - t1, time.perf_counter() - t2), strict=True):
            stages[name].append(1e3 * seconds)
        return result

    per_case, times = [], []
    for i, case in enumerate(cases):
        result = replan(i)  # warm: tables and kernels
        for samples in stages.values():
            samples.pop()  # the warm-up's
        case_times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            replan(i)
            case_times.append(1e3 * (time.perf_counter() - t0))
        times += case_times
        per_case.append({"case": case.name, "status": result.status.value, "expansions": result.expansions,
                         "median_ms": float(np.median(case_times)), "path_length_m": result.length_m})
    ours = summarize(times, "ms")
    failed = [c["case"] for c in per_case if c["status"] not in ("reached", "approached")]
    ours["label"] = (f"align_to_odom + build_costmap + Planner.plan (planner_node's costmap settings) on "
                     f"{len(cases)} mapped grids (the three scenarios after "
                     f"{cases_mod.DEFAULT_FRAMES[0]}..{cases_mod.DEFAULT_FRAMES[-1]} frames), scenario goals")
    baseline = {"status": "ok", "label": "camera frame period 1/30 s", "median": FRAME_PERIOD_MS,
                "p90": FRAME_PERIOD_MS, "n": 1, "unit": "ms"}
    ratio = ours["p90"] / FRAME_PERIOD_MS
    slowest = sorted(per_case, key=lambda c: c["median_ms"], reverse=True)[:5]
    result = _figure("plan_vs_frame", ours, baseline, ratio, "ours p90 / frame period", "p90 <= 0.3",
                     ratio <= 0.3, details={"cases": per_case, "repeats_per_case": repeats,
                                            "p50_ratio": ours["median"] / FRAME_PERIOD_MS,
                                            "cases_without_path": failed,
                                            "stages_ms": {name: summarize(v, "ms") for name, v in stages.items()},
                                            "slowest_cases": [(c["case"], c["median_ms"], c["expansions"])
                                                              for c in slowest],
                                            "kernel_warm_up_s": warm_up_s})
    if settings.profile:
        result["profile"] = _profile(replan, min(len(cases), 20))
    return result


def figure_scale(bench: Bench) -> dict[str, Any]:
    """``scale``: 640 x 480 stereo + a 121 x 121 x 10 grid at 0.075 m, sustained rate vs 30 Hz."""
    stereo_mod, occupancy_mod = _require("gaze_nav.core.stereo", "gaze_nav.core.occupancy")
    settings = bench.settings
    recording = bench.recording(SPEC_640)
    stereo_cfg = _config_from(stereo_mod.StereoConfig, bench.node_params("stereo_node"),
                              num_disparities=SCALE_DISPARITIES)
    occ_cfg = _config_from(occupancy_mod.OccupancyConfig, bench.node_params("occupancy_node"), **SCALE_GRID)
    processor = stereo_mod.StereoProcessor(stereo_cfg)
    grid = occupancy_mod.EgocentricOccupancyGrid(occ_cfg)
    n = len(recording)

    def step(i: int) -> tuple[float, float]:
        t0 = time.perf_counter()
        result = processor.process(recording.left[i % n], recording.right[i % n], recording.left_model,
                                   recording.right_model)
        t1 = time.perf_counter()
        grid.integrate(result.points_m, recording.t_odom_left(i))
        return t1 - t0, time.perf_counter() - t1

    for i in range(3):
        step(i)
    pair_ms, stereo_ms, integrate_ms = [], [], []
    start = time.perf_counter()
    for i in range(3, 3 + settings.scale_pairs):
        s, g = step(i)
        stereo_ms.append(1e3 * s)
        integrate_ms.append(1e3 * g)
        pair_ms.append(1e3 * (s + g))
    elapsed = time.perf_counter() - start
    hz = settings.scale_pairs / elapsed
    ours = summarize(pair_ms, "ms")
    ours.update(label=f"StereoProcessor.process + integrate, {SCALE_SIZE[0]}x{SCALE_SIZE[1]}, "
                f"{'x'.join(map(str, occ_cfg.size_cells))} at {occ_cfg.resolution_xy_m} m", sustained_hz=hz)
    baseline = {"status": "ok", "label": "camera rate 30 Hz", "median": FRAME_PERIOD_MS,
                "p90": FRAME_PERIOD_MS, "n": 1, "unit": "ms", "rate_hz": CAMERA_RATE_HZ}
    ratio = hz / CAMERA_RATE_HZ
    result = _figure("scale", ours, baseline, ratio, "sustained Hz / 30 Hz", ">= 15 Hz (ratio >= 0.5)",
                     hz >= 15.0, details={"stereo_ms": summarize(stereo_ms, "ms"),
                                          "integrate_ms": summarize(integrate_ms, "ms"),
                                          "num_disparities": SCALE_DISPARITIES, "sustained_hz": hz})
    if settings.profile:
        result["profile"] = _profile(step, min(settings.scale_pairs, 15))
    return result


# ----------------------------------------------------------------------------------------- the loop
def _node_class(module: Any) -> type:
    """The rclpy Node subclass a node module defines."""
    from rclpy.node import Node

    classes = [obj for obj in vars(module).values()
               if isinstance(obj, type) and issubclass(obj, Node) and obj.__module__ == module.__name__]
    if len(classes) != 1:
        raise RuntimeError(f"{module.__name__} defines {len(classes)} Node classes, expected 1")
    return classes[0]


def serve_in_process(args: Sequence[str] | None = None) -> int:
    """Child process of the ``in_process`` loop variant: the loop nodes in this process, each in its own
    executor and thread (:class:`gaze_nav.ros.runner.IsolatedExecutors`, as ``gaze-nav-bringup
    --in-process``), until SIGINT."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from gaze_nav.ros.runner import IsolatedExecutors, shutting_down

    rclpy.init(args=list(args) if args is not None else sys.argv)
    nodes = []
    executors = None
    try:
        for name in LOOP_NODES:
            nodes.append(_node_class(importlib.import_module(f"gaze_nav.nodes.{name}"))())
        executors = IsolatedExecutors(nodes)
        while rclpy.ok():
            executors.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as error:  # re-raised unless it is a shutdown race
        if not shutting_down(error):
            raise
    finally:
        if executors is not None:
            executors.stop()
        else:
            for node in nodes:
                node.destroy_node()
        rclpy.try_shutdown()
    return 0


class _LoopProbe:
    """The bench's own node in the loop: replays the recording as the bridge would and listens."""

    def __init__(self, context: Any, recording: Recording) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped, PoseStamped, TransformStamped
        from nav_msgs.msg import OccupancyGrid
        from nav_msgs.msg import Path as PathMsg
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, Image
        from std_msgs.msg import Header

        from gaze_nav.conversions.camera_info import model_to_camera_info
        from gaze_nav.conversions.image import array_to_image
        from gaze_nav.ros.qos import LATCHED_QOS, SENSOR_QOS, TRANSFORM_QOS

        self.recording = recording
        self.node = Node("gaze_nav_bench", context=context)
        self.pub_tf = self.node.create_publisher(TransformStamped, "/kobian_bridge/transforms", TRANSFORM_QOS)
        self.pub_img = [self.node.create_publisher(Image, f"/stereo/{s}/image_rect", SENSOR_QOS)
                        for s in ("left", "right")]
        self.pub_info = [self.node.create_publisher(CameraInfo, f"/stereo/{s}/camera_info", SENSOR_QOS)
                         for s in ("left", "right")]
        self.pub_goal = self.node.create_publisher(PoseStamped, "/goal_pose", LATCHED_QOS)
        self.targets: list[tuple[int, float]] = []
        self.grid_stamps: list[tuple[int, float]] = []
        self.paths: list[tuple[int, float]] = []
        self.diagnostics: dict[str, dict[str, str]] = {}
        deep_latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(PointStamped, "/gaze/target", self._on_target,
                                      QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.node.create_subscription(OccupancyGrid, "/occupancy/grid", self._on_grid, deep_latched)
        self.node.create_subscription(PathMsg, "/planner/path", self._on_path, deep_latched)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)
        models = (recording.left_model, recording.right_model)
        self._images = [[array_to_image(recording.left[i], "mono8", Header(frame_id=models[0].frame_id)),
                         array_to_image(recording.right[i], "mono8", Header(frame_id=models[1].frame_id))]
                        for i in range(len(recording))]
        self._infos = [model_to_camera_info(m, Header(frame_id=m.frame_id)) for m in models]
        self.sent: dict[int, float] = {}

    def _on_target(self, msg: Any) -> None:
        from gaze_nav.conversions.time import stamp_to_ns

        self.targets.append((stamp_to_ns(msg.header.stamp), time.monotonic()))

    def _on_grid(self, msg: Any) -> None:
        from gaze_nav.conversions.time import stamp_to_ns

        self.grid_stamps.append((stamp_to_ns(msg.header.stamp), time.monotonic()))

    def _on_path(self, msg: Any) -> None:
        from gaze_nav.conversions.time import stamp_to_ns

        self.paths.append((stamp_to_ns(msg.header.stamp), time.monotonic()))

    def _on_diagnostics(self, msg: Any) -> None:
        from gaze_nav.ros.diagnostics import diagnostic_values

        self.diagnostics.update(diagnostic_values(msg))

    def publish_goal(self) -> None:
        """The scenario's walk goal on ``/goal_pose`` (latched), in odom."""
        from geometry_msgs.msg import PoseStamped

        from gaze_nav.conversions.time import ns_to_stamp

        goal = PoseStamped()
        goal.header.frame_id = "odom"
        goal.header.stamp = ns_to_stamp(self.recording.stamp_ns(0))
        goal.pose.position.x, goal.pose.position.y = self.recording.goal_xy_m
        goal.pose.orientation.w = 1.0
        self.pub_goal.publish(goal)

    def publish_frame(self, index: int) -> None:
        """Transforms, camera infos and the image pair of replayed frame ``index``, all stamped alike."""
        from gaze_nav.conversions.time import ns_to_stamp
        from gaze_nav.conversions.transforms import matrix_to_transform

        rec = self.recording
        stamp_ns = rec.stamp_ns(index)
        stamp = ns_to_stamp(stamp_ns)
        k = index % len(rec)
        for parent, child, matrix in (
            ("odom", "base_footprint", rec.t_odom_base),
            ("base_footprint", rec.left_model.frame_id, rec.t_base_left[k]),
            ("base_footprint", rec.right_model.frame_id, rec.t_base_right[k]),
        ):
            self.pub_tf.publish(matrix_to_transform(matrix, parent, child, stamp))
        for pub, info in zip(self.pub_info, self._infos):
            info.header.stamp = stamp
            pub.publish(info)
        self.sent[stamp_ns] = time.monotonic()
        for pub, image in zip(self.pub_img, self._images[k]):
            image.header.stamp = stamp
            pub.publish(image)


def _child_env() -> dict[str, str]:
    """Environment of the bench's child processes: this gaze_nav first on the path, DDS on localhost."""
    import gaze_nav

    env = dict(os.environ)
    root = str(Path(gaze_nav.__file__).resolve().parents[1])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _process_cpu_s(pid: int) -> float | None:
    """User + system CPU time [s] of process ``pid`` so far (``/proc``; None where there is none)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _supervisor() -> Supervisor:
    """The supervisor of the children a figure starts: stopped one at a time, the newest first (DDS participants
    that tear down together can deadlock), SIGINT then SIGTERM and SIGKILL, and gone with the bench if it is
    killed (:mod:`gaze_nav.tools.supervisor`)."""
    return Supervisor(sigint_timeout_s=8.0, sigterm_timeout_s=3.0, one_at_a_time=True)


def _tail(path: Path, lines: int = 6) -> str:
    """The last lines of a child's log."""
    try:
        return " | ".join(path.read_text(errors="replace").strip().splitlines()[-lines:])
    except OSError:
        return ""


def run_loop(bench: Bench, variant: str) -> dict[str, Any]:
    """One loop variant (``processes`` or ``in_process``): replay at 30 Hz, measure latency and drops."""
    _require(*(f"gaze_nav.nodes.{name}" for name in LOOP_NODES))
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from gaze_nav.executables import NODE_EXECUTABLES
    from gaze_nav.ros.executors import executor_kind

    settings = bench.settings
    recording = bench.recording(SPEC_320)
    period = 1.0 / CAMERA_RATE_HZ
    with tempfile.TemporaryDirectory(prefix="gaze_nav_bench_") as tmp:
        # the recording stands still: no known-space gate (a per-node file after the parameters file wins)
        standing = Path(tmp) / "standing.yaml"
        standing.write_text(yaml.safe_dump({"planner_node": {"ros__parameters": {"known_radius_m": 0.0}}}))
        ros_args = ["--ros-args", "--params-file", str(bench.params_file), "--params-file", str(standing)]
        commands: list[tuple[str, list[str]]] = []
        if variant == "processes":
            for name in LOOP_NODES:
                module, func = NODE_EXECUTABLES[name].split(":")
                code = f"import sys; from {module} import {func} as m; sys.exit(m(sys.argv))"
                commands.append((name, [sys.executable, "-c", code, *ros_args]))
        else:
            code = "import sys; from gaze_nav.tools.bench import serve_in_process as s; sys.exit(s(sys.argv))"
            commands.append(("in_process", [sys.executable, "-c", code, *ros_args]))
        from gaze_nav.ros.qos import use_fastdds_profile

        # Only the processes variant sends clouds between processes; in one process they never leave it.
        off_because = ("--default-dds" if not settings.loop_dds_profile
                       else "one process: the clouds never leave it" if variant != "processes" else None)
        env = _child_env()
        dds = use_fastdds_profile(env, Path(tmp), off_because)
        supervisor = _supervisor()
        processes: list[subprocess.Popen] = []
        logs: list[Path] = []
        context = Context()
        rclpy.init(context=context)
        probe = executor = spinner = None
        running = threading.Event()
        try:
            for name, command in commands:
                log = Path(tmp) / f"{name}.log"
                logs.append(log)
                with open(log, "wb") as out:
                    processes.append(supervisor.start(name, command, env=env, stdout=out, stderr=subprocess.STDOUT))
            probe = _LoopProbe(context, recording)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(probe.node)
            running.set()

            def spin() -> None:
                while running.is_set():
                    executor.spin_once(timeout_sec=0.05)

            spinner = threading.Thread(target=spin, name="bench-spin", daemon=True)
            spinner.start()
            probe.publish_goal()
            node = probe.node
            ready_deadline = time.monotonic() + 60.0
            started = time.monotonic()
            while True:
                dead = [(n, p.returncode) for (n, _), p in zip(commands, processes) if p.poll() is not None]
                if dead:
                    name, code = dead[0]
                    raise RuntimeError(f"{name} exited with {code} at start-up: "
                                       f"{_tail(logs[[n for n, _ in commands].index(name)])}")
                if (node.count_subscribers("/stereo/left/image_rect") >= 1
                        and node.count_subscribers("/kobian_bridge/transforms") >= 1
                        and node.count_publishers("/gaze/target") >= 1
                        and node.count_publishers("/occupancy/grid") >= 1
                        and node.count_publishers("/planner/path") >= 1):
                    break
                if time.monotonic() > ready_deadline:
                    tails = "; ".join(f"{n}: {_tail(lg, 2)}" for (n, _), lg in zip(commands, logs))
                    raise RuntimeError(f"the loop nodes did not come up within 60 s: {tails}")
                time.sleep(0.1)
            startup_s = time.monotonic() - started
            time.sleep(0.5)  # let discovery settle both ways

            n_warm = int(round(settings.loop_warmup_s * CAMERA_RATE_HZ))
            n_window = int(round(settings.loop_s * CAMERA_RATE_HZ))
            n_grace = int(round(settings.loop_grace_s * CAMERA_RATE_HZ))
            intervals, late = [], 0
            t_next = time.monotonic()
            last = None
            for i in range(n_warm + n_window + n_grace):
                delay = t_next - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif -delay > period:
                    late += 1
                now = time.monotonic()
                if last is not None and n_warm <= i < n_warm + n_window:
                    intervals.append(1e3 * (now - last))
                last = now
                probe.publish_frame(i)
                t_next += period
                if i == n_warm - 1:
                    diag_start = {k: dict(v) for k, v in probe.diagnostics.items()}
                    cpu_start = (time.monotonic(), [_process_cpu_s(p.pid) for p in processes])
                if i == n_warm + n_window - 1 and n_warm > 0:
                    elapsed = time.monotonic() - cpu_start[0]
                    cpu_per_s = {name: None if a is None or b is None else round((b - a) / elapsed, 3)
                                 for (name, _), a, b in zip(commands, cpu_start[1],
                                                            [_process_cpu_s(p.pid) for p in processes])}
            if n_warm == 0:
                diag_start, cpu_per_s = {}, {}
            time.sleep(2.5)  # two more diagnostics periods: the final counters
            diag_end = {k: dict(v) for k, v in probe.diagnostics.items()}
            window = {recording.stamp_ns(i) for i in range(n_warm, n_warm + n_window)}
            crashed = [(n, p.returncode) for (n, _), p in zip(commands, processes) if p.poll() is not None]
        finally:
            running.clear()
            if spinner is not None:
                spinner.join(timeout=2.0)
            supervisor.stop()
            if probe is not None:
                probe.node.destroy_node()
            if executor is not None:
                executor.shutdown()
            rclpy.shutdown(context=context)
            if settings.keep_logs is not None:
                settings.keep_logs.mkdir(parents=True, exist_ok=True)
                for log in logs:
                    shutil.copy(log, settings.keep_logs / f"{variant}-{log.name}")
        if crashed:
            name, code = crashed[0]
            raise RuntimeError(f"{name} exited with {code} during the run: "
                               f"{_tail(logs[[n for n, _ in commands].index(name)])}")

    def latency_ms(arrivals: list[tuple[int, float]]) -> list[float]:
        return [1e3 * (arrival - probe.sent[stamp]) for stamp, arrival in arrivals if stamp in window]

    path_latencies = latency_ms(probe.paths)
    gaze_latencies = latency_ms(probe.targets)
    published_total = n_warm + n_window + n_grace
    occupancy = next((v for k, v in diag_end.items() if k.startswith("occupancy_node")), {})
    integrated = int(occupancy.get("clouds_integrated", 0))
    dropped = published_total - integrated
    ours = summarize(path_latencies, "ms")
    ours["label"] = ("image stamp of an iteration's last pair -> /planner/path, " +
                     ("4 node processes" if variant == "processes" else "4 nodes in one process"))
    gaze = summarize(gaze_latencies, "ms")
    deltas = _counter_deltas(diag_start, diag_end)
    planner = next((v for k, v in deltas.items() if k.startswith("planner_node")), {})
    notes = []
    plans_ok, plans_failed = planner.get("plans", 0), planner.get("plans_failed", 0)
    if plans_failed:
        notes.append(f"{plans_failed} of {plans_ok + plans_failed} replans found no path (see planner_node "
                     "logs)")
    met = bool(dropped == 0 and path_latencies and gaze_latencies
               and max(ours["median"], gaze["median"]) <= FRAME_PERIOD_MS
               and max(ours["p99"], gaze["p99"]) <= 2 * FRAME_PERIOD_MS)
    return {
        "variant": variant, "ours": ours, "gaze": gaze, "pairs_published": published_total,
        "clouds_integrated": integrated, "dropped_pairs": dropped, "maps": len(path_latencies),
        "decisions": len(gaze_latencies),
        "ratio": None if ours["median"] is None else ours["median"] / FRAME_PERIOD_MS, "met": met,
        "details": {
            "window_s": settings.loop_s, "warmup_s": settings.loop_warmup_s, "startup_s": startup_s,
            "dds_profile": dds,
            "stamp_to_grid_ms": summarize(latency_ms(probe.grid_stamps), "ms"),
            "publish_interval_ms": summarize(intervals, "ms"), "late_ticks": late,
            "node_timings": _diagnostic_timings(diag_end),
            "process_cpu_s_per_s": cpu_per_s,
            "executor": executor_kind(env),
            "node_counter_deltas": deltas,
            "node_counter_deltas_span": "warm-up end to 2.5 s after the grace period (1 s report period)",
            "plans_ok": plans_ok, "plans_failed": plans_failed,
        },
        "notes": notes,
    }


def _diagnostic_timings(diagnostics: dict[str, dict[str, str]]) -> dict[str, dict[str, str]]:
    """The timing entries (``*_ms`` / ``timing.*``) each node reported on /diagnostics."""
    return {name: {k: v for k, v in values.items() if "ms" in k or k.startswith("timing")}
            for name, values in diagnostics.items()}


def _counter_deltas(start: dict[str, dict[str, str]],
                    end: dict[str, dict[str, str]]) -> dict[str, dict[str, int]]:
    """Integer counters of /diagnostics: end minus start, per status (approximate: 1 s report period)."""
    deltas: dict[str, dict[str, int]] = {}
    for name, values in end.items():
        for key, value in values.items():
            try:
                now = int(value)
            except ValueError:
                continue
            before = start.get(name, {}).get(key, "0")
            with contextlib.suppress(ValueError):
                deltas.setdefault(name, {})[key] = now - int(before)
    return deltas


def figure_loop(bench: Bench) -> dict[str, Any]:
    """``loop_30hz``: every requested variant; the figure's headline is the first one."""
    variants = {}
    for variant in bench.settings.loop_variants:
        try:
            variants[variant] = run_loop(bench, variant)
        except FigureUnavailableError:
            raise
        except Exception as error:  # one failed variant must not hide the other
            variants[variant] = {"variant": variant, "status": "error",
                                 "reason": f"{type(error).__name__}: {error}", "met": None, "ratio": None,
                                 "ours": summarize([], "ms")}
    head = variants[bench.settings.loop_variants[0]]
    baseline = {"status": "ok", "label": "camera period 1/30 s (p50 goal), 2 periods (p99 goal)",
                "median": FRAME_PERIOD_MS, "p90": FRAME_PERIOD_MS, "p99": 2 * FRAME_PERIOD_MS, "n": 1,
                "unit": "ms"}
    mets = [v.get("met") for v in variants.values()]
    met = None if any(m is None for m in mets) else all(mets)
    result = _figure("loop_30hz", head["ours"], baseline, head.get("ratio"), "latency p50 / 33.3 ms",
                     "0 dropped pairs; p50 <= 33 ms; p99 <= 66 ms (path and gaze, each variant)", met,
                     variants=variants,
                     notes=["one map per iteration (iteration_period_s of camera time), gaze on the paper's "
                            "iterations; kobian_bridge replaced by the bench's 30 Hz replay"])
    for variant, v in variants.items():
        result["notes"].extend(f"[{variant}] {note}" for note in v.get("notes", []))
    errors = [v for v in variants.values() if v.get("status") == "error"]
    if errors:
        result.update(status="error", reason="; ".join(f"{v['variant']}: {v['reason']}" for v in errors))
    return result


# ----------------------------------------------------------------------------------------- live runs
class _LiveProbe:
    """The bench's subscriber to a running graph: camera frames, maps, paths, odometry, diagnostics."""

    def __init__(self, context: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import OccupancyGrid, Odometry
        from nav_msgs.msg import Path as PathMsg
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Image

        from gaze_nav.ros.qos import SENSOR_QOS

        self.node = Node("gaze_nav_bench_live", context=context)
        self.frames: list[float] = []
        self.grids: dict[int, float] = {}
        self.paths: list[tuple[int, float, float, int]] = []  # stamp, arrival, duration [s], poses
        self.odom: list[tuple[int, float, float]] = []
        self.diagnostics: dict[str, dict[str, str]] = {}
        latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        # raw: counting frames must not cost a deserialization each
        self.node.create_subscription(Image, "/stereo/left/image_rect", self._on_frame, SENSOR_QOS, raw=True)
        self.node.create_subscription(OccupancyGrid, "/occupancy/grid", self._on_grid, latched)
        self.node.create_subscription(PathMsg, "/planner/path", self._on_path, latched)
        self.node.create_subscription(Odometry, "/odom", self._on_odom, 50)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)

    def _on_frame(self, _data: bytes) -> None:
        self.frames.append(time.monotonic())

    def _on_grid(self, msg: Any) -> None:
        from gaze_nav.conversions.time import stamp_to_ns

        self.grids.setdefault(stamp_to_ns(msg.header.stamp), time.monotonic())

    def _on_path(self, msg: Any) -> None:
        from gaze_nav.conversions.time import stamp_to_ns

        stamp = stamp_to_ns(msg.header.stamp)
        duration = (stamp_to_ns(msg.poses[-1].header.stamp) - stamp) * 1e-9 if msg.poses else 0.0
        self.paths.append((stamp, time.monotonic(), duration, len(msg.poses)))

    def _on_odom(self, msg: Any) -> None:
        from gaze_nav.conversions.time import stamp_to_ns

        p = msg.pose.pose.position
        self.odom.append((stamp_to_ns(msg.header.stamp), p.x, p.y))

    def _on_diagnostics(self, msg: Any) -> None:
        from gaze_nav.ros.diagnostics import diagnostic_values

        self.diagnostics.update(diagnostic_values(msg))


def run_live(bench: Bench, variant: str) -> dict[str, Any]:
    """``gaze-nav-bringup --walk`` on the paper's room (``variant``: ``processes`` or ``in_process``),
    observed by the bench's own subscriber until the robot reaches the goal (or ``live_timeout_s``)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from gaze_nav.sim.scenario import default_scenario_path
    from gaze_nav.tools.bringup import read_goal

    settings = bench.settings
    scenario = default_scenario_path()
    goal = read_goal(scenario)
    command = [sys.executable, "-m", "gaze_nav.tools.bringup", "--walk", "--scenario", str(scenario),
               "--config", str(bench.params_file), "--duration", str(settings.live_timeout_s + 30.0),
               "--status-period", "1000"]
    if variant == "in_process":
        command.append("--in-process")
    context = Context()
    rclpy.init(context=context)
    probe = _LiveProbe(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe.node)
    running = threading.Event()
    running.set()

    def spin() -> None:
        while running.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, name="bench-live-spin", daemon=True)
    spinner.start()
    reached_ns = None
    supervisor = _supervisor()
    with tempfile.TemporaryDirectory(prefix="gaze_nav_live_") as tmp:
        log = Path(tmp) / "bringup.log"
        with open(log, "wb") as out:
            proc = supervisor.start("gaze-nav-bringup", command, env=_child_env(), stdout=out,
                                    stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + settings.live_timeout_s
            while time.monotonic() < deadline and proc.poll() is None:
                time.sleep(0.2)
                if reached_ns is None:
                    reached_ns = next((stamp for stamp, x, y in list(probe.odom)
                                       if math.hypot(x - goal[0], y - goal[1]) <= 0.3), None)
                    if reached_ns is not None:
                        deadline = min(deadline, time.monotonic() + 2.0)
            diagnostics = {k: dict(v) for k, v in probe.diagnostics.items()}
            crashed = proc.poll()
        finally:
            supervisor.stop()
            running.clear()
            spinner.join(timeout=2.0)
            probe.node.destroy_node()
            executor.shutdown()
            rclpy.shutdown(context=context)
        tail = _tail(log, 8)
    if crashed is not None:
        raise RuntimeError(f"gaze-nav-bringup exited with {crashed} during the run: {tail}")
    paths = [p for p in probe.paths if p[3] > 0]
    if not paths:
        raise RuntimeError(f"no path was planned in {settings.live_timeout_s:g} s: {tail}")
    first_stamp, first_arrival, first_duration, _ = paths[0]
    # camera rate from outside: frames while the graph ran (from the first path to the end)
    frames = [t for t in probe.frames if t >= first_arrival]
    camera_hz = (len(frames) - 1) / (frames[-1] - frames[0]) if len(frames) > 2 else 0.0
    # a map's path is the planner's first answer to it; a later path with the same stamp is the turn in place
    # the gaze recovery asked for after the map's stop (published on that request, not planned on the map)
    answered: dict[int, float] = {}
    later = []
    for stamp, arrival, _, _ in probe.paths:
        if stamp in probe.grids:
            if stamp in answered:
                later.append(1e3 * (arrival - probe.grids[stamp]))
            else:
                answered[stamp] = arrival
    map_to_path = [1e3 * (arrival - probe.grids[stamp]) for stamp, arrival in answered.items()]
    grid_stamps = sorted(probe.grids)
    periods = np.diff(np.asarray(grid_stamps, dtype=float)) * 1e-9
    planner = next((v for k, v in diagnostics.items() if k.startswith("planner_node")), {})
    # not reached: the time walked so far, a lower bound (reported with reached: false)
    end_ns = reached_ns if reached_ns is not None else (probe.odom[-1][0] if probe.odom else first_stamp)
    walk_s = (end_ns - first_stamp) * 1e-9
    return {
        "variant": variant, "camera_hz": camera_hz, "frames": len(frames),
        "maps": len(grid_stamps), "map_period_s": summarize(periods, "s"),
        "map_to_path_ms": summarize(map_to_path, "ms"),
        "later_paths_of_a_map": {"count": len(later), "after_map_ms": [round(v, 1) for v in later]},
        "first_path_duration_s": first_duration, "time_to_goal_s": walk_s,
        "reached_goal": reached_ns is not None, "walk_ratio": walk_s / first_duration if first_duration else None,
        "paths": len(probe.paths), "empty_paths": len(probe.paths) - len(paths),
        "planner_counters": {k: v for k, v in planner.items() if k.startswith(("plans", "kept", "last_status",
                                                                              "rejected"))},
    }


def _live(bench: Bench) -> dict[str, dict[str, Any]]:
    """The live runs of every loop variant, made once per bench run and shared by two figures."""
    if bench.live is None:
        bench.live = {}
        for variant in bench.settings.loop_variants:
            try:
                bench.live[variant] = run_live(bench, variant)
            except Exception as error:  # one failed variant must not hide the other
                bench.live[variant] = {"variant": variant, "status": "error",
                                       "reason": f"{type(error).__name__}: {error}"}
    return bench.live


def _live_figure(bench: Bench, name: str, key: str, unit: str, baseline: dict[str, Any], goal: str,
                 ok: Callable[[float], bool], ratio_of: Callable[[float], float]) -> dict[str, Any]:
    """A figure from one value of each live run (the first variant is the headline)."""
    runs = _live(bench)
    values = {v: r.get(key) for v, r in runs.items()}
    head = values[bench.settings.loop_variants[0]]
    ours = summarize([] if head is None else [head], unit)
    mets = [None if v is None else bool(ok(v)) for v in values.values()]
    met = None if any(m is None for m in mets) else all(mets)
    result = _figure(name, ours, baseline, None if head is None else ratio_of(head), "", goal, met,
                     variants=runs)
    errors = [r for r in runs.values() if r.get("status") == "error"]
    if errors:
        result.update(status="error", reason="; ".join(f"{r['variant']}: {r['reason']}" for r in errors))
    return result


def figure_mock_camera(bench: Bench) -> dict[str, Any]:
    """``mock_camera``: pairs per second the mock publishes inside the running graph vs 30 Hz."""
    baseline = {"status": "ok", "label": "camera rate 30 Hz", "median": CAMERA_RATE_HZ, "p90": CAMERA_RATE_HZ,
                "n": 1, "unit": "Hz"}
    return _live_figure(bench, "mock_camera", "camera_hz", "Hz", baseline, ">= 30 Hz (each variant)",
                        lambda hz: hz >= 29.5, lambda hz: hz / CAMERA_RATE_HZ)


def figure_walk_ratio(bench: Bench) -> dict[str, Any]:
    """``walk_ratio``: time to the goal / duration of the first planned path, walking live."""
    runs = _live(bench)
    head = runs[bench.settings.loop_variants[0]]
    duration = head.get("first_path_duration_s") or 0.0
    baseline = {"status": "ok", "label": "duration of the first planned path", "median": duration,
                "p90": duration, "n": 1, "unit": "s"}
    result = _live_figure(bench, "walk_ratio", "time_to_goal_s", "s", baseline, "<= 1.5 (each variant)",
                          lambda s: True, lambda s: s / duration if duration else math.inf)
    ratios = [(r.get("walk_ratio"), r.get("reached_goal")) for r in runs.values()]
    result["met"] = (None if any(r is None for r, _ in ratios)
                     else all(bool(reached) and r <= 1.5 for r, reached in ratios))
    if not all(reached for _, reached in ratios):
        result.setdefault("notes", []).append("the goal was not reached in every run: ours is the time walked "
                                              f"until the end of the run ({bench.settings.live_timeout_s:g} s)")
    return result


def figure_executor(bench: Bench) -> dict[str, Any]:
    """``executor_overhead``: a node process's CPU on the transform stream, events vs wait-set executor."""
    from gaze_nav.ros.executors import executor_kind
    from gaze_nav.tools import bench_executor as be

    if executor_kind({}) != "events":
        raise FigureUnavailableError("this rclpy has no rclpy.experimental.EventsExecutor")
    values = be.measure(bench.params_file, _child_env(), bench.settings.executor_rounds)
    ours = summarize(values["events"], "ms/s")
    ours["label"] = (f"gaze_node process CPU per second, {len(be.TRANSFORMS_PER_FRAME) * be.RATE_HZ:g} "
                     "transforms/s in, rclpy.experimental.EventsExecutor (gaze_nav's)")
    baseline = summarize(values["wait_set"], "ms/s")
    baseline.update(status="ok", label="the same with rclpy's SingleThreadedExecutor (wait set)")
    ratio = ours["median"] / baseline["median"]
    return _figure("executor_overhead", ours, baseline, ratio, "ours median / wait-set median", "< 1x",
                   ratio < 1.0, details={"rounds": len(values["events"]), "window_s": be.WINDOW_S,
                                         "values_ms_per_s": values})


FIGURE_FUNCTIONS: dict[str, Callable[[Bench], dict[str, Any]]] = {
    "integration_vs_octomap": figure_integration,
    "stereo_node_overhead": figure_stereo,
    "executor_overhead": figure_executor,
    "plan_vs_frame": figure_plan,
    "loop_30hz": figure_loop,
    "mock_camera": figure_mock_camera,
    "walk_ratio": figure_walk_ratio,
    "scale": figure_scale,
}


# ----------------------------------------------------------------------------------------- output
#: Additions of the pure-Python calibration loop (:func:`python_loop_ms`).
CALIBRATION_ADDITIONS = 1_000_000


def python_loop_ms(additions: int = CALIBRATION_ADDITIONS, rounds: int = 3) -> float:
    """CPU time [ms] of a pure-Python loop of ``additions`` integer additions, the least of ``rounds``: how fast
    this machine runs the interpreter, to compare a run's figures with another machine's."""
    best = math.inf
    for _ in range(rounds):
        start, total = time.thread_time(), 0
        for i in range(additions):
            total += i
        best = min(best, time.thread_time() - start)
    return 1e3 * best


def machine_info() -> dict[str, Any]:
    """CPU (model, clock), cores, load, the pure-Python calibration and library versions of this run."""
    import cv2

    model, mhz = None, None  # the first core's
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = (part.strip() for part in line.partition(":"))
            if key == "model name" and model is None:
                model = value
            elif key == "cpu MHz" and mhz is None:
                with contextlib.suppress(ValueError):
                    mhz = float(value)
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {"cpu": model or platform.processor() or platform.machine(), "cpu_mhz": mhz, "cores": os.cpu_count(),
            "load_average_1m": load[0] if load else None,
            "python_loop_ms": python_loop_ms(), "os": f"{platform.system()} {platform.release()}",
            "python": platform.python_version(), "numpy": np.__version__, "opencv": cv2.__version__}


def _fmt(stat: dict[str, Any]) -> str:
    """``median / p90 unit`` of a summary, or the baseline's status."""
    if stat.get("status") == "unavailable":
        return "unavailable"
    if stat.get("median") is None:
        return "-"
    return f"{stat['median']:.2f} / {stat['p90']:.2f} {stat.get('unit', '')}".strip()


def _p50_p99(stat: dict[str, Any]) -> str:
    """``p50 / p99 ms`` of a latency summary."""
    if stat.get("median") is None:
        return "-"
    return f"{stat['median']:.1f} / {stat['p99']:.1f} ms"


def _met(value: bool | None) -> str:
    return "met" if value is True else ("NOT met" if value is False else "-")


def format_table(report: dict[str, Any]) -> str:
    """The stdout table: one row per figure (and loop variant), then reasons and notes."""
    rows = [("figure", "ours (median / p90)", "baseline (median / p90)", "ratio", "goal", "met")]
    notes: list[str] = []
    for name in report["figures_requested"]:
        fig = report["figures"][name]
        if fig["status"] != "ok" and fig.get("ours") is None:
            rows.append((name, fig["status"], "-", "-", fig.get("goal", "-"), "-"))
            notes.append(f"{name}: {fig['status']}: {fig['reason']}")
            continue
        ratio = "-" if fig.get("ratio") is None else f"{fig['ratio']:.2f}"
        ours = _fmt(fig["ours"])
        if name == "scale" and fig["ours"].get("sustained_hz") is not None:
            ours += f" ({fig['ours']['sustained_hz']:.1f} Hz)"
        if name == "loop_30hz":
            for variant, v in fig["variants"].items():
                label = f"loop_30hz[{variant}]"
                if v.get("status") == "error":
                    rows.append((label, "error", _fmt(fig["baseline"]), "-", fig["goal"], "-"))
                    continue
                text = "path " + _p50_p99(v["ours"]) + ", gaze " + _p50_p99(v["gaze"])
                text += f", dropped {v['dropped_pairs']}/{v['pairs_published']}"
                vratio = "-" if v.get("ratio") is None else f"{v['ratio']:.2f}"
                rows.append((label, text, _fmt(fig["baseline"]), vratio, "0 drop, p50<=33, p99<=66 ms",
                             _met(v.get("met"))))
        elif name in ("mock_camera", "walk_ratio"):
            for variant, v in fig.get("variants", {}).items():
                label = f"{name}[{variant}]"
                if v.get("status") == "error":
                    rows.append((label, "error", _fmt(fig["baseline"]), "-", fig["goal"], "-"))
                    continue
                if name == "mock_camera":
                    text = (f"{v['camera_hz']:.1f} Hz; {v['maps']} maps, map -> path "
                            f"{_p50_p99(v['map_to_path_ms'])}; "
                            f"{v['later_paths_of_a_map']['count']} turns in place on request")
                    vratio = f"{v['camera_hz'] / CAMERA_RATE_HZ:.2f}"
                else:
                    text = (f"{v['time_to_goal_s']:.1f} s{'' if v['reached_goal'] else ' (not reached)'} "
                            f"on a {v['first_path_duration_s']:.1f} s first path")
                    vratio = "-" if v.get("walk_ratio") is None else f"{v['walk_ratio']:.2f}"
                rows.append((label, text, _fmt(fig["baseline"]), vratio, fig["goal"], _met(fig.get("met"))))
        else:
            rows.append((name, ours, _fmt(fig["baseline"]), ratio, fig["goal"], _met(fig.get("met"))))
        if fig["status"] != "ok":
            notes.append(f"{name}: {fig['status']}: {fig['reason']}")
        notes.extend(f"{name}: {n}" for n in fig.get("notes", []))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [" | ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "-+-".join("-" * w for w in widths))
    m = report["machine"]
    clock = f" at {m['cpu_mhz'] / 1e3:.1f} GHz" if m.get("cpu_mhz") else ""
    loop = (f", a Python loop of {CALIBRATION_ADDITIONS:,} additions in {m['python_loop_ms']:.0f} ms"
            if m.get("python_loop_ms") is not None else "")
    header = (f"gaze-nav-bench{' --quick' if report['quick'] else ''}: {m['cpu']}{clock}, {m['cores']} cores, "
              f"load {m['load_average_1m']:.2f}{loop}, Python {m['python']}, numpy {m['numpy']}, "
              f"OpenCV {m['opencv']}"
              if m.get("load_average_1m") is not None else "gaze-nav-bench")
    out = [header, *lines]
    if notes:
        out += ["", *notes]
    for name in report["figures_requested"]:
        profile = report["figures"][name].get("profile")
        if profile:
            out += ["", f"profile of {name} (cProfile, separate pass):", *profile]
    return "\n".join(out)


def _default_params_file() -> Path:
    """``config/gaze_nav.yaml``: the source tree next to this package, else the installed share."""
    import gaze_nav

    source = Path(gaze_nav.__file__).resolve().parents[1] / "config" / "gaze_nav.yaml"
    if source.is_file():
        return source
    with contextlib.suppress(Exception):
        from ament_index_python.packages import get_package_share_directory

        installed = Path(get_package_share_directory("gaze_nav")) / "config" / "gaze_nav.yaml"
        if installed.is_file():
            return installed
    return source


def _load_params(path: Path) -> dict[str, dict[str, Any]]:
    """``{node name: ros__parameters}`` of a ROS 2 params file."""
    data = yaml.safe_load(path.read_text()) or {}
    return {name: dict((block or {}).get("ros__parameters", {})) for name, block in data.items()}


def run(figures: Sequence[str], settings: Settings, quick: bool, params_file: Path | None = None,
        cache: Path | None = None, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Measure ``figures``; returns the report (``figures`` keyed by name, every one present)."""
    params_file = params_file or _default_params_file()
    bench = Bench(settings, params_file, _load_params(params_file), cache or cache_dir())
    report: dict[str, Any] = {"quick": quick, "machine": machine_info(), "figures_requested": list(figures),
                              "params_file": params_file.name, "figures": {}}
    for name in figures:
        if log:
            log(f"[gaze-nav-bench] {name} ...")
        start = time.perf_counter()
        try:
            result = FIGURE_FUNCTIONS[name](bench)
        except FigureUnavailableError as error:
            result = {"figure": name, "status": "unavailable", "reason": str(error), "ours": None,
                      "baseline": None, "ratio": None, "goal": None, "met": None}
        except Exception as error:  # report the failure, measure the other figures
            result = {"figure": name, "status": "error", "reason": f"{type(error).__name__}: {error}",
                      "traceback": traceback.format_exc(limit=6), "ours": None, "baseline": None,
                      "ratio": None, "goal": None, "met": None}
        result["elapsed_s"] = time.perf_counter() - start
        report["figures"][name] = result
    return report


def main(argv: Sequence[str] | None = None) -> int:
    """``gaze-nav-bench [--quick] [--json FILE] ...``; exit status 0 unless a figure failed with an error."""
    parser = argparse.ArgumentParser(prog="gaze-nav-bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short smoke run (loop 10 s, few repetitions)")
    parser.add_argument("--json", metavar="FILE", help="also write the machine-readable report to FILE")
    parser.add_argument("--figures", default=",".join(FIGURES), help=f"comma-separated subset of {FIGURES}")
    parser.add_argument("--in-process", action="store_true",
                        help="loop_30hz: only the in-process variant (default: both variants)")
    parser.add_argument("--loop-s", type=float,
                        help="loop_30hz measurement window [s] (default 60, quick 10)")
    parser.add_argument("--default-dds", action="store_true",
                        help="loop_30hz: the node processes with Fast DDS's default transports (default: the loop's "
                             "profile, clouds through shared memory)")
    parser.add_argument("--live-s", type=float,
                        help="mock_camera / walk_ratio: longest live run [s] (default 120, quick 30)")
    parser.add_argument("--repeats", type=int,
                        help="repetitions of the in-process figures (overrides the preset)")
    parser.add_argument("--profile", action="store_true",
                        help="add cProfile top functions of each in-process figure")
    parser.add_argument("--params-file", type=Path,
                        help="node parameters (default: the package's config/gaze_nav.yaml)")
    parser.add_argument("--cache-dir", type=Path, help="cache of recorded inputs and the OctoMap build")
    parser.add_argument("--keep-logs", type=Path, metavar="DIR",
                        help="loop_30hz: copy the nodes' logs to DIR")
    args = parser.parse_args(list(argv) if argv is not None else None)
    figures = [f.strip() for f in args.figures.split(",") if f.strip()]
    unknown = [f for f in figures if f not in FIGURES]
    if unknown:
        parser.error(f"unknown figure(s) {unknown}; expected some of {FIGURES}")
    settings = Settings.quick() if args.quick else Settings()
    if args.in_process:
        settings = replace(settings, loop_variants=("in_process",))
    if args.loop_s is not None:
        settings = replace(settings, loop_s=args.loop_s)
    if args.default_dds:
        settings = replace(settings, loop_dds_profile=False)
    if args.live_s is not None:
        settings = replace(settings, live_timeout_s=args.live_s)
    if args.repeats is not None:
        settings = replace(settings, integration_repeats=args.repeats, stereo_repeats=args.repeats,
                           plan_repeats=args.repeats, scale_pairs=args.repeats)
    settings = replace(settings, profile=args.profile, keep_logs=args.keep_logs)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    report = run(figures, settings, args.quick, args.params_file, args.cache_dir,
                 log=lambda m: print(m, file=sys.stderr, flush=True))
    print(format_table(report))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2, default=_json_default) + "\n")
    return 1 if any(f["status"] == "error" for f in report["figures"].values()) else 0


def _json_default(value: Any) -> Any:
    """numpy scalars / arrays and tuples for ``json.dumps``."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


__all__ = ["FIGURES", "FigureUnavailableError", "Settings", "format_table", "main", "run", "serve_in_process"]

if __name__ == "__main__":
    sys.exit(main())
