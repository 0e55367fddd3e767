"""gaze-nav-figures and the bag reader on a small hand-built MCAP bag.

The bag holds 8 iterations of a 21 x 21 x 5 grid (0.15 m x 0.15 m x 0.30 m cells, layers centred at
z = 0.2, 0.5, 0.8, 1.1, 1.4 m) whose grid frame moves and turns in odom, a straight path planned on
each iteration (10 poses, 1 cell/s along the grid's x axis from its origin), the goal, the camera
transforms, gaze targets and candidates, path entropies and two camera images per iteration. The path
columns (iy = 10, ix = 10..19) carry hand-chosen column entropies H, so the figures' numbers can be
checked against the paper's equations by hand:

* eq. 6 with windows [3, 6) and [6, 9) s: the path is cut at every cell boundary and sampled at each
  half-cell's middle, so column 10 + k is sampled at t = k - 0.25 and k + 0.25; window 0 holds
  columns 13..16 (H = 1.0, 3.2, 2.1, 0.5) → maximum column 14 at t = 3.75 s, window 1 columns 16..19
  (0.5, 1.5, 2.6, 1.2) → column 18 at t = 7.75 s; TH = 2 bit chooses window 0.
* Fig. 5 on column 14, h(z) = (0.9, 0.8, 0.1, 0.4, 1.0): argmax at z = 1.4 m; plain centre of mass
  (0.18 + 0.4 + 0.08 + 0.44 + 1.4) / 3.2 = 0.78125 m; regions of h >= 0.5 max h are layers {0, 1}
  (total 1.7) and {4} (1.0), so the gaze height is (0.9 * 0.2 + 0.8 * 0.5) / 1.7 = 0.341176 m.
* Fig. 9: mean over the 10 path columns of H / 5 = 27.1 / 50 = 0.542 bit, times the iteration's scale.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Point, PointStamped, PoseStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Float32, Header
from visualization_msgs.msg import Marker, MarkerArray

from gaze_nav.conversions.image import array_to_image
from gaze_nav.conversions.occupancy_grid import GridInfo, array_to_grid, probability_to_percent
from gaze_nav.conversions.pointcloud import make_cloud
from gaze_nav.conversions.time import ns_to_stamp, stamp_to_ns
from gaze_nav.conversions.transforms import matrix_to_pose, matrix_to_transform
from gaze_nav.geometry import make_transform, planar_transform, transform_points
from gaze_nav.tools import figures
from gaze_nav.tools.bag_reader import BagReader, header_stamp_ns

NX = NY = 21
NZ = 5
RES_M = 0.15
RES_Z_M = 0.30
Z_MIN_M = 0.05
UPDATES = 8
PATH_COLUMNS_H = [5.0, 5.0, 5.0, 1.0, 3.2, 2.1, 0.5, 1.5, 2.6, 1.2]  # ix = 10..19 at iy = 10
COLUMN_14_H = [0.9, 0.8, 0.1, 0.4, 1.0]
Z_CENTRES = [0.2, 0.5, 0.8, 1.1, 1.4]
CAMERA_IN_BASE = make_transform(np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]),
                                (0.05, 0.0, 1.3))  # optical z = base x (looking forward)
GOAL_IN_GRID_3 = (1.5, 0.3)


def iteration_stamp_ns(k: int) -> int:
    return (10 + k) * 1_000_000_000


def odom_from_grid(k: int) -> np.ndarray:
    """The grid frame moves and turns with the head: (0.1 k, 0.05 k) m, yaw 0.1 k rad."""
    return planar_transform(0.1 * k, 0.05 * k, 0.1 * k)


def scale(k: int) -> float:
    """Entropies shrink after the third iteration (the map gets known)."""
    return 1.0 if k <= 3 else 1.0 / (1.0 + 0.25 * (k - 3))


def entropy_bits(k: int) -> np.ndarray:
    """h[iy, ix, iz] of iteration k: 0.5 bit everywhere, the designed path columns, all times scale(k)."""
    h = np.full((NY, NX, NZ), 0.5)
    for i, column_h in enumerate(PATH_COLUMNS_H):
        h[10, 10 + i, :] = column_h / NZ
    h[10, 14, :] = COLUMN_14_H
    return h * scale(k)


def probability_of(h: np.ndarray) -> np.ndarray:
    """The free-side probability (<= 0.5) with binary entropy h, by bisection."""
    lo, hi = np.full(h.shape, 1e-12), np.full(h.shape, 0.5)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        value = -(mid * np.log2(mid) + (1 - mid) * np.log2(1 - mid))
        lo, hi = np.where(value < h, mid, lo), np.where(value < h, hi, mid)
    return 0.5 * (lo + hi)


def header(stamp_ns: int, frame: str) -> Header:
    return Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame)


def write_bag(path: Path, with_gaze: bool = True, broken_voxels_iteration: int | None = None) -> None:
    """The synthetic run (see the module docstring), written topic by topic (not in time order);
    the voxels of ``broken_voxels_iteration`` are cut short (a malformed cloud)."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    records: dict[tuple[str, str], list[tuple[int, object]]] = {}

    def add(topic: str, type_name: str, log_ns: int, msg: object) -> None:
        records.setdefault((topic, type_name), []).append((log_ns, msg))

    ix, iy, iz = np.meshgrid(np.arange(NX), np.arange(NY), np.arange(NZ), indexing="xy")  # [iy, ix, iz]
    x = (ix - (NX - 1) / 2) * RES_M
    y = (iy - (NY - 1) / 2) * RES_M
    z = Z_MIN_M + (iz + 0.5) * RES_Z_M
    info = GridInfo(RES_M, NX, NY, make_transform(None, (-NX / 2 * RES_M, -NY / 2 * RES_M, 0.0)), "gaze_grid")
    goal_odom = transform_points(odom_from_grid(3), np.array([[*GOAL_IN_GRID_3, 0.0]]))[0]
    goal = PoseStamped(header=header(0, "odom"))
    goal.pose.position = Point(x=float(goal_odom[0]), y=float(goal_odom[1]), z=0.0)
    goal.pose.orientation.w = 1.0
    add("/goal_pose", "geometry_msgs/msg/PoseStamped", iteration_stamp_ns(1) - 500_000_000, goal)
    for k in range(1, UPDATES + 1):
        stamp = iteration_stamp_ns(k)
        T = odom_from_grid(k)
        h = entropy_bits(k)
        p = probability_of(h)
        p[13:16, 14:16, 1:3] = 1.0 - p[13:16, 14:16, 1:3]  # an obstacle left of the path
        observed = ~np.all(h >= 1.0 - 1e-9, axis=2)
        add("/occupancy/grid", "nav_msgs/msg/OccupancyGrid", stamp + 100_000_000,
            array_to_grid(probability_to_percent(p.max(axis=2), observed), info, header(stamp, "gaze_grid")))
        entropy_percent = np.rint(100 * h.sum(axis=2) / NZ).astype(np.int8)
        add("/occupancy/entropy", "nav_msgs/msg/OccupancyGrid", stamp + 100_000_000,
            array_to_grid(entropy_percent, info, header(stamp, "gaze_grid")))
        columns = {name: a.ravel().astype(np.float32)
                   for name, a in (("x", x), ("y", y), ("z", z), ("probability", p), ("entropy", h))}
        cloud = make_cloud(header(stamp, "gaze_grid"), columns)
        if k == broken_voxels_iteration:
            cloud.data = cloud.data[:-20]
        add("/occupancy/voxels", "sensor_msgs/msg/PointCloud2", stamp + 100_000_000, cloud)
        add("/occupancy_node/transforms", "geometry_msgs/msg/TransformStamped", stamp + 100_000_000,
            matrix_to_transform(T, "odom", "gaze_grid", ns_to_stamp(stamp)))
        for offset in (0, 33_000_000):
            add("/kobian_bridge/transforms", "geometry_msgs/msg/TransformStamped", stamp + offset + 1_000_000,
                matrix_to_transform(T, "odom", "base_footprint", ns_to_stamp(stamp + offset)))
            add("/kobian_bridge/transforms", "geometry_msgs/msg/TransformStamped", stamp + offset + 1_000_000,
                matrix_to_transform(CAMERA_IN_BASE, "base_footprint", "camera_left_optical_frame",
                                    ns_to_stamp(stamp + offset)))
            image = np.full((240, 320), (20 * k) % 200, np.uint8)
            image[:, : 40 * (k % 8)] = 230
            add("/stereo/left/image_rect", "sensor_msgs/msg/Image", stamp + offset + 1_000_000,
                array_to_image(image, "mono8", header(stamp + offset, "camera_left_optical_frame")))
        plan = PathMsg(header=header(stamp, "odom"))
        for i, point in enumerate(transform_points(T, np.array([[RES_M * i, 0.0, 0.0] for i in range(10)]))):
            pose = PoseStamped(header=header(stamp + i * 1_000_000_000, "odom"))
            pose.pose = matrix_to_pose(planar_transform(point[0], point[1], 0.1 * k))
            plan.poses.append(pose)
        add("/planner/path", "nav_msgs/msg/Path", stamp + 200_000_000, plan)
        mean = sum(PATH_COLUMNS_H) / (len(PATH_COLUMNS_H) * NZ) * scale(k)
        add("/gaze/path_entropy", "std_msgs/msg/Float32", stamp + 300_000_000, Float32(data=mean))
        if with_gaze and k in (3, 7):
            chosen = (0.6, 0.0, 0.341176) if k == 3 else (*GOAL_IN_GRID_3, 0.5)
            target = transform_points(T, np.array([chosen]))[0]
            add("/gaze/target", "geometry_msgs/msg/PointStamped", stamp + 300_000_000,
                PointStamped(header=header(stamp, "odom"),
                             point=Point(x=float(target[0]), y=float(target[1]), z=float(target[2]))))
        if with_gaze and k == 3:
            markers = [Marker(header=header(stamp, "odom"), action=Marker.DELETEALL)]
            for i, grid_point in enumerate([(0.6, 0.0, 0.341176), (1.2, 0.0, 0.5)]):
                marker = Marker(header=header(stamp, "odom"), ns="gaze_candidates", id=i, type=Marker.SPHERE,
                                action=Marker.ADD)
                px, py, pz = transform_points(T, np.array([grid_point]))[0]
                marker.pose.position = Point(x=float(px), y=float(py), z=float(pz))
                markers.append(marker)
            add("/gaze/candidates", "visualization_msgs/msg/MarkerArray", stamp + 300_000_000,
                MarkerArray(markers=markers))
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    try:
        for (topic, type_name), messages in records.items():
            connection = writer.add_connection(topic, type_name, typestore=typestore)
            for log_ns, msg in messages:
                writer.write(connection, log_ns, serialize_message(msg))
    finally:
        writer.close()


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("figures") / "run"
    write_bag(path)
    return path


@pytest.fixture(scope="module")
def rendered(bag: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    out = tmp_path_factory.mktemp("figures_out")
    return out, figures.main([str(bag), "--out", str(out)])


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) of a PNG file; asserts the signature and the IHDR chunk."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_reader_returns_typed_messages_in_time_order(bag: Path) -> None:
    with BagReader(bag) as reader:
        assert reader.topics["/occupancy/voxels"] == "sensor_msgs/msg/PointCloud2"
        assert reader.message_counts["/stereo/left/image_rect"] == 2 * UPDATES
        messages = reader.messages({"/occupancy/grid", "/stereo/left/image_rect", "/planner/path"})
        times = [m.log_time_ns for m in messages]
        assert times == sorted(times)
        assert {m.topic for m in messages} == {"/occupancy/grid", "/stereo/left/image_rect", "/planner/path"}
        grids = reader.read(["/occupancy/grid", "/no/such/topic"])
        assert grids["/no/such/topic"] == []
        assert [stamp_to_ns(m.msg.header.stamp) for m in grids["/occupancy/grid"]] == [
            iteration_stamp_ns(k) for k in range(1, UPDATES + 1)]
        assert grids["/occupancy/grid"][0].msg.info.width == NX
        raw = reader.raw_messages({"/stereo/left/image_rect"})
        assert [header_stamp_ns(data) for *_, data in raw] == [
            stamp_to_ns(reader.deserialize(type_name, data).header.stamp) for _, type_name, _, data in raw]
        wanted = [iteration_stamp_ns(2) + 10_000_000, iteration_stamp_ns(5) + 30_000_000, 0]
        nearest = reader.nearest_by_header_stamp("/stereo/left/image_rect", wanted, max_offset_ns=100_000_000)
        assert stamp_to_ns(nearest[0].msg.header.stamp) == iteration_stamp_ns(2)
        assert stamp_to_ns(nearest[1].msg.header.stamp) == iteration_stamp_ns(5) + 33_000_000
        assert nearest[2] is None


def test_header_stamp_of_bad_buffers_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="too short"):
        header_stamp_ns(b"\x00\x01\x00\x00")
    with pytest.raises(ValueError, match="encapsulation"):
        header_stamp_ns(b"\x07\x07" + bytes(10))


def test_reader_rejects_a_directory_that_is_no_bag(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not a readable rosbag2 bag"):
        BagReader(tmp_path)


def test_every_figure_is_a_real_png(rendered: tuple[Path, int]) -> None:
    out, status = rendered
    assert status == 0
    for name in figures.FILES.values():
        path = out / name
        assert path.is_file(), name
        assert path.stat().st_size > 20_000, f"{name} is suspiciously small"
        width, height = png_size(path)
        assert width >= 400 and height >= 300, (name, width, height)


def test_fig3_4_5_numbers_match_the_hand_computation(rendered: tuple[Path, int]) -> None:
    out, _ = rendered
    result = json.loads((out / "figures.json").read_text())
    assert result["iterations"] == UPDATES
    assert result["decision_iterations"] == [3, 7]
    assert result["iteration"] == 3  # the first gaze decision
    maxima = result["fig4"]["maxima"]
    assert [m["window"] for m in maxima] == [0, 1]
    assert [m["column"] for m in maxima] == [[14, 10], [18, 10]]
    assert [m["t_s"] for m in maxima] == pytest.approx([3.75, 7.75])
    assert [m["column_bits"] for m in maxima] == pytest.approx([3.2, 2.6], abs=1e-5)
    assert result["fig4"]["chosen"] == 0
    fig5 = result["fig5"]
    assert fig5["column"] == [14, 10]
    assert fig5["z_m"] == pytest.approx(Z_CENTRES)
    assert fig5["h_bits"] == pytest.approx(COLUMN_14_H, abs=1e-6)
    assert fig5["argmax_z_m"] == pytest.approx(1.4)
    assert fig5["centre_of_mass_z_m"] == pytest.approx(2.5 / 3.2, abs=1e-6)
    assert fig5["gaze_height_m"] == pytest.approx(0.58 / 1.7, abs=1e-6)
    assert maxima[0]["point_m"] == pytest.approx([0.6, 0.0, 0.58 / 1.7], abs=1e-6)
    fig3 = result["fig3"]
    assert fig3["maxima_source"] == "recorded /gaze/candidates"
    np.testing.assert_allclose(fig3["maxima_xy_m"], [[0.6, 0.0], [1.2, 0.0]], atol=1e-9)
    assert fig3["goal_xy_m"] == pytest.approx(list(GOAL_IN_GRID_3), abs=1e-9)
    assert fig3["sensor_xy_m"] == pytest.approx([0.05, 0.0], abs=1e-9)


def test_fig7_and_fig9_numbers(rendered: tuple[Path, int]) -> None:
    out, _ = rendered
    result = json.loads((out / "figures.json").read_text())
    shown = result["fig7"]["iterations"]
    assert len(shown) == 5 and shown[0] == 1 and shown[-1] == UPDATES and shown == sorted(set(shown))
    assert result["fig7"]["image_stamps_ns"] == [iteration_stamp_ns(k) for k in shown]
    expected = [27.1 / 50 * scale(k) for k in range(1, UPDATES + 1)]
    assert [u for u, _ in result["fig9"]["recorded"]] == list(range(1, UPDATES + 1))  # by log time
    assert [v for _, v in result["fig9"]["recorded"]] == pytest.approx(expected, abs=1e-6)
    assert [u for u, _ in result["fig9"]["recomputed"]] == list(range(1, UPDATES + 1))
    assert [v for _, v in result["fig9"]["recomputed"]] == pytest.approx(expected, abs=1e-6)


def test_chosen_iteration_and_gaze_flags(bag: Path, tmp_path: Path) -> None:
    """--iteration 7: entropies halved, nothing above TH = 2 bit → no chosen maximum, Fig. 5 shows the
    largest one (the height rule is scale free); a lower TH from the command line chooses it again."""
    result = figures.render_figures(bag, tmp_path / "u7", iteration=7, frames=2)
    assert result["fig3"]["maxima_source"] == "recomputed"
    assert [m["column_bits"] for m in result["fig4"]["maxima"]] == pytest.approx([1.6, 1.3], abs=1e-5)
    assert result["fig4"]["chosen"] is None
    assert result["fig5"]["column"] == [14, 10]
    assert result["fig5"]["gaze_height_m"] == pytest.approx(0.58 / 1.7, abs=1e-6)
    assert result["fig7"]["iterations"] == [1, UPDATES]
    assert figures.main([str(bag), "--out", str(tmp_path / "th"), "--iteration", "7",
                         "--uncertainty-threshold", "1.5", "--window-s", "6", "--frames", "1"]) == 0
    flagged = json.loads((tmp_path / "th" / "figures.json").read_text())
    assert flagged["parameters"]["uncertainty_threshold"] == 1.5
    assert len(flagged["fig4"]["maxima"]) == 1  # one 6 s window [3, 9): its maximum is column 14
    assert flagged["fig4"]["maxima"][0]["column"] == [14, 10]
    assert flagged["fig4"]["chosen"] == 0


def test_without_gaze_topics_the_first_gaze_update_is_shown(tmp_path: Path) -> None:
    """No /gaze/target: Fig. 3-5 show first_gaze_update; a malformed voxels message (iteration 5) is
    left out of Fig. 9's recomputation with a note instead of failing the run."""
    bag = tmp_path / "no_gaze"
    write_bag(bag, with_gaze=False, broken_voxels_iteration=5)
    result = figures.render_figures(bag, tmp_path / "out", frames=1,
                                    parameters=figures.gaze_parameters(overrides={"first_gaze_update": 2}))
    assert result["decision_iterations"] == []
    assert result["iteration"] == 2
    assert [m["column"] for m in result["fig4"]["maxima"]] == [[14, 10], [18, 10]]
    assert [u for u, _ in result["fig9"]["recomputed"]] == [1, 2, 3, 4, 6, 7, 8]
    assert len(result["problems"]) == 1 and "iteration 5: /occupancy/voxels" in result["problems"][0]


def test_bad_usage_is_reported(bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert figures.main([str(bag), "--out", str(tmp_path), "--iteration", "99"]) == 1
    assert "out of range" in capsys.readouterr().err
    assert figures.main([str(tmp_path / "missing"), "--out", str(tmp_path)]) == 1
    with pytest.raises(SystemExit) as exit_info:
        figures.main([str(bag), "--out", str(tmp_path), "--region-level", "0"])
    assert exit_info.value.code == 2
