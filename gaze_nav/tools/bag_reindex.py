"""``gaze-nav-bag-reindex DIR``: repair a rosbag2 MCAP bag whose recording was cut short.

A recorder killed before it closed the bag (SIGKILL, power loss) leaves an MCAP file without summary
(no chunk index, no statistics, no footer), possibly ending in the middle of a record, and no
``metadata.yaml``. Indexed readers (``mcap``'s ``make_reader``, rosbags, ``ros2 bag info``) refuse it.
Like ``ros2 bag reindex``, this reads the file sequentially, keeps every schema, channel and message of
the complete records (a chunk cut in its middle is dropped whole), stops at the first incomplete or
corrupt record, and writes the bag anew: the same messages in the same order, zstd chunks, a full
summary, the ``rosbag2`` metadata record and ``metadata.yaml`` (``ros_distro: jazzy``). The original
file is replaced (atomically), or kept as ``<file>.orig`` with ``--keep-original``.

Bags that are complete already are left alone unless ``--force``. Exit status: 0 repaired (or nothing
to do), 1 when ``DIR`` holds no readable MCAP file.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from gaze_nav.tools.bag_writer import CHUNK_SIZE, McapBagWriter, load_qos_profiles


@dataclass
class Recovered:
    """What a sequential read of a (possibly truncated) MCAP file found."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    complete: bool = False  # the footer was reached
    error: str = ""  # why the read stopped early ("" when complete)


def scan_mcap(path: Path) -> Recovered:
    """Read ``path`` record by record until its footer or the first incomplete/corrupt record."""
    found = Recovered()
    with open(path, "rb") as stream:
        reader = StreamReader(stream, record_size_limit=max(os.path.getsize(path), 1))
        records = reader.records
        while True:
            try:
                record = next(records)
            except StopIteration:
                found.complete = True
                break
            except (McapError, EOFError, ValueError, OSError, MemoryError) as error:
                found.error = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
                break
            except Exception as error:  # zstd / struct errors of a cut chunk
                found.error = f"{type(error).__name__}: {error}"
                break
            if isinstance(record, Schema):
                found.schemas[record.id] = record
            elif isinstance(record, Channel):
                found.channels[record.id] = record
            elif isinstance(record, Message):
                found.messages.append(record)
    return found


def is_complete(path: Path) -> bool:
    """Whether ``path`` has a summary that the indexed reader accepts."""
    try:
        with open(path, "rb") as stream:
            return make_reader(stream).get_summary() is not None
    except Exception:
        return False


def mcap_files(bag_dir: Path) -> list[Path]:
    """The MCAP files of a bag directory (``*.mcap``, sorted)."""
    return sorted(p for p in Path(bag_dir).glob("*.mcap") if p.is_file())


def rewrite(source: Path, found: Recovered, keep_original: bool = False) -> int:
    """Write ``found`` as a complete bag file in place of ``source`` (and ``metadata.yaml`` beside
    it); returns the number of messages written."""
    temporary = source.with_name(source.name + ".reindex")
    temporary.unlink(missing_ok=True)  # a leftover of an interrupted reindex
    writer = McapBagWriter(source.parent, chunk_size=CHUNK_SIZE, flush_period_s=None, fsync=True,
                           file_name=temporary.name, exist_ok=True)
    writer.relative_path = source.name
    channel_ids: dict[int, int] = {}
    for channel_id, channel in sorted(found.channels.items()):
        schema = found.schemas.get(channel.schema_id)
        if schema is None:  # a channel whose schema was lost: its messages cannot be decoded by type
            continue
        channel_ids[channel_id] = writer.add_connection(
            channel.topic, schema.name, schema.data.decode("utf-8", errors="replace"),
            type_hash=channel.metadata.get("topic_type_hash", ""),
            offered_qos_profiles=load_qos_profiles(channel.metadata.get("offered_qos_profiles", "")),
            serialization_format=channel.message_encoding or "cdr")
    written = 0
    for message in found.messages:
        new_id = channel_ids.get(message.channel_id)
        if new_id is None:
            continue
        writer.write(new_id, message.log_time, message.data)
        written += 1
    writer.close()  # also writes metadata.yaml, naming source
    if keep_original:
        source.replace(source.with_name(source.name + ".orig"))
    temporary.replace(source)
    return written


def reindex(bag_dir: str | Path, force: bool = False, keep_original: bool = False) -> dict[str, int]:
    """Repair every MCAP file of ``bag_dir`` that lacks its summary (all with ``force``) and write
    ``metadata.yaml``; returns file name → messages recovered. ``ValueError`` without any MCAP file.

    Only one-file bags get a ``metadata.yaml`` (this package's recorder writes one file per bag).
    """
    bag_dir = Path(bag_dir)
    files = mcap_files(bag_dir)
    if not files:
        raise ValueError(f"{bag_dir}: no .mcap file")
    if len(files) > 1:
        raise ValueError(f"{bag_dir}: {len(files)} .mcap files; only one-file bags are supported")
    (source,) = files
    result: dict[str, int] = {}
    if not force and is_complete(source) and (bag_dir / "metadata.yaml").is_file():
        return result
    found = scan_mcap(source)
    result[source.name] = rewrite(source, found, keep_original=keep_original)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """``gaze-nav-bag-reindex``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="gaze-nav-bag-reindex",
        description="Repair a rosbag2 MCAP bag cut short: rebuild its summary and metadata.yaml from "
                    "every complete message (like `ros2 bag reindex`).")
    parser.add_argument("bag", type=Path, help="the bag directory")
    parser.add_argument("--force", action="store_true", help="rewrite even a complete bag")
    parser.add_argument("--keep-original", action="store_true", help="keep the damaged file as <file>.orig")
    args = parser.parse_args(argv)
    try:
        found_before = {p.name: scan_mcap(p) for p in mcap_files(args.bag)}
        result = reindex(args.bag, force=args.force, keep_original=args.keep_original)
    except (ValueError, OSError) as error:
        print(f"gaze-nav-bag-reindex: error: {error}", file=sys.stderr)
        return 1
    if not result:
        print(f"{args.bag}: complete already (summary and metadata.yaml present); nothing to do")
        return 0
    for name, count in result.items():
        before = found_before.get(name)
        reason = "" if before is None or before.complete else f" (read stopped at: {before.error})"
        print(f"{args.bag / name}: {count} messages on {len(before.channels) if before else 0} topics "
              f"written with summary and metadata.yaml{reason}")
    return 0


__all__ = ["Recovered", "is_complete", "main", "mcap_files", "reindex", "rewrite", "scan_mcap"]


if __name__ == "__main__":
    sys.exit(main())
