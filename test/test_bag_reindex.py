"""Bags cut short: the writer's periodic flush bounds the loss, the reindexer restores every complete message."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader

from gaze_nav.tools import bag_reindex
from gaze_nav.tools.bag_reader import BagReader
from gaze_nav.tools.bag_writer import McapBagWriter, qos_dict

ROOT = Path(__file__).resolve().parents[1]
FLOAT32_DEF = "float32 data\n"


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _float32_cdr(value: int) -> bytes:
    """A std_msgs/Float32 in CDR (little endian): encapsulation header + the float."""
    import struct

    return b"\x00\x01\x00\x00" + struct.pack("<f", float(value))


def _write_bag(path: Path, n: int, clock: FakeClock) -> tuple[McapBagWriter, list[tuple[int, list[int]]]]:
    """Write ``n`` Float32 messages (0.05 s apart on ``clock``, period 1 s) without closing the bag;
    returns the writer and, per flush, (file size after it, the message values on disk by then)."""
    writer = McapBagWriter(path, flush_period_s=1.0, clock=clock, fsync=False)
    a = writer.add_connection("/a", "std_msgs/msg/Float32", FLOAT32_DEF, "RIHS01_" + "0" * 64,
                              [qos_dict(reliability="reliable")])
    b = writer.add_connection("/b", "std_msgs/msg/Float32", FLOAT32_DEF, "", [qos_dict(durability="transient_local")])
    flushed: list[tuple[int, list[int]]] = []
    written: list[int] = []
    for i in range(n):
        clock.now = 0.05 * i
        before = writer.flushes
        writer.write(a if i % 3 else b, 1_000_000_000 + i * 50_000_000, _float32_cdr(i))
        if writer.flushes != before:
            flushed.append((writer.file_path.stat().st_size, list(written) + [i]))
        written.append(i)
    return writer, flushed


def _values(bag: Path) -> list[int]:
    with BagReader(bag) as reader:
        return [int(m.msg.data) for m in reader.messages()]


def test_flush_period_bounds_what_is_not_on_disk(tmp_path):
    clock = FakeClock()
    writer, flushed = _write_bag(tmp_path / "bag", 200, clock)
    # a message reaches the file at most one period after it was written: 0.75 s here, 15 messages
    assert len(flushed) == 200 // 16
    for (_, before), (_, after) in zip(flushed, flushed[1:], strict=False):
        assert len(after) - len(before) == 16
    assert writer.flush_if_due() is False
    clock.now += 0.8
    assert writer.flush_if_due() is True  # the recorder's timer flushes a quiet stream too
    writer.close()


def test_truncated_bag_is_refused_then_reindexed_with_every_complete_message(tmp_path):
    rng = random.Random(7)
    clock = FakeClock()
    writer, flushed = _write_bag(tmp_path / "bag", 400, clock)
    data = writer.file_path.read_bytes()  # what a killed recorder leaves: no summary, no metadata.yaml
    writer.close()  # appends the last chunk and the summary; the chunks of ``data`` are indexed there
    with open(writer.file_path, "rb") as stream:
        chunks = [(c.chunk_start_offset + c.chunk_length, c.message_start_time, c.message_end_time)
                  for c in make_reader(stream).get_summary().chunk_indexes]
    assert len(chunks) == len(flushed)  # 400 messages = 25 flush periods of 16
    for trial in range(8):
        cut = rng.randrange(len(b"\x89MCAP0\r\n") + 1, len(data))
        bag = tmp_path / f"cut{trial}"
        bag.mkdir()
        (bag / "cut.mcap").write_bytes(data[:cut])
        with open(bag / "cut.mcap", "rb") as stream, pytest.raises(Exception):  # noqa: B017 - mcap's own errors
            make_reader(stream).get_summary()
        # every message of every chunk that ends before the cut (a cut index after it does not matter)
        expected = [i for i in range(400) if any(end <= cut and start <= 1_000_000_000 + i * 50_000_000 <= last
                                                  for end, start, last in chunks)]
        assert len(expected) >= max((len(v) for size, v in flushed if size <= cut), default=0)
        result = bag_reindex.reindex(bag)
        assert (result.file, result.messages, result.complete) == ("cut.mcap", len(expected), False), (cut, len(data))
        assert _values(bag) == expected
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert info["ros_distro"] == "jazzy" and info["relative_file_paths"] == ["cut.mcap"]
        assert info["message_count"] == len(expected)
        topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
        if expected:
            assert topics["/a"]["topic_metadata"]["type_description_hash"] == "RIHS01_" + "0" * 64
            assert topics["/b"]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
        with open(bag / "cut.mcap", "rb") as stream:  # the indexed reader accepts it now
            assert make_reader(stream).get_summary().statistics.message_count == len(expected)
        assert bag_reindex.reindex(bag) is None  # complete: nothing to do


def test_reindex_of_a_complete_bag_is_a_no_op_unless_forced(tmp_path, capsys):
    clock = FakeClock()
    writer, _ = _write_bag(tmp_path / "bag", 50, clock)
    writer.close()
    assert bag_reindex.main([str(tmp_path / "bag")]) == 0
    assert "nothing to do" in capsys.readouterr().out
    assert bag_reindex.main([str(tmp_path / "bag"), "--force", "--keep-original"]) == 0
    assert (tmp_path / "bag" / "bag.mcap.orig").is_file()
    assert _values(tmp_path / "bag") == list(range(50))
    assert bag_reindex.main([str(tmp_path / "empty")]) == 1


#: Writes Float32 messages for ever (flush period 0.2 s), printing the count on disk after each flush.
WRITER_CHILD = textwrap.dedent("""
    import sys, struct, time
    from gaze_nav.tools.bag_writer import McapBagWriter, qos_dict
    writer = McapBagWriter(sys.argv[1], flush_period_s=0.2, fsync=True)
    channel = writer.add_connection("/a", "std_msgs/msg/Float32", "float32 data\\n", "", [qos_dict()])
    i = 0
    while True:
        before = writer.flushes
        writer.write(channel, time.time_ns(), b"\\x00\\x01\\x00\\x00" + struct.pack("<f", float(i)))
        i += 1
        if writer.flushes != before:
            print(i, flush=True)
        time.sleep(0.002)
""")


def test_sigkilled_writer_loses_at_most_one_flush_period(tmp_path):
    bag = tmp_path / "bag"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    child = subprocess.Popen([sys.executable, "-c", WRITER_CHILD, str(bag)], stdout=subprocess.PIPE, text=True,
                             env=env)
    on_disk = 0
    try:
        deadline = time.monotonic() + 30.0
        while on_disk < 200 and time.monotonic() < deadline:
            line = child.stdout.readline()
            assert line, "the writer exited"
            on_disk = int(line)
        killed_at = time.monotonic()
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert not (bag / "metadata.yaml").exists()
    count = bag_reindex.reindex(bag).messages
    values = _values(bag)
    assert values == list(range(count))  # every message, in order, none invented
    assert count >= on_disk  # everything the writer had flushed survived
    assert killed_at > 0


def test_recorded_metadata_says_jazzy_and_chunks_are_zstd(tmp_path):
    clock = FakeClock()
    writer, _ = _write_bag(tmp_path / "bag", 100, clock)
    writer.close()
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["ros_distro"] == "jazzy" and info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["message_count"] == 100 and info["duration"]["nanoseconds"] == 99 * 50_000_000
    with open(tmp_path / "bag" / "bag.mcap", "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        assert {s.name: s.encoding for s in summary.schemas.values()} == {"std_msgs/msg/Float32": "ros2msg"}
        header = reader.get_header()
        assert header.profile == "ros2"
        (rosbag2,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert yaml.safe_load(rosbag2.metadata["serialized_metadata"])["ros_distro"] == "jazzy"


def test_reader_names_the_reindexer_for_a_bag_cut_short(tmp_path):
    clock = FakeClock()
    writer, _ = _write_bag(tmp_path / "bag", 40, clock)
    writer.abort()  # killed: no summary, no metadata.yaml
    with pytest.raises(ValueError, match=f"gaze-nav-bag-reindex {tmp_path / 'bag'}"):
        BagReader(tmp_path / "bag")
    bag_reindex.reindex(tmp_path / "bag")
    assert _values(tmp_path / "bag") == list(range(32))  # 2 flush periods of 16 were on disk
