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
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from gaze_nav.tools.bag_writer import CHUNK_SIZE, McapBagWriter, load_qos_profiles


@dataclass
class ReindexResult:
    """What :func:`reindex` did with one file: ``messages`` and ``topics`` written, whether the file
    had been ``complete`` (its footer was reached) and else the ``error`` the sequential read stopped at."""

    file: str
    messages: int = 0
    topics: int = 0
    complete: bool = False
    error: str = ""


def iter_records(path: Path, result: ReindexResult) -> Iterator[Any]:
    """The records of ``path`` in file order (a chunk's records once the whole chunk was read), until
    the footer (``result.complete``) or the first incomplete/corrupt record (``result.error``)."""
    with open(path, "rb") as stream:
        records = StreamReader(stream, record_size_limit=max(os.path.getsize(path), 1)).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                result.complete = True
                return
            except Exception as error:  # McapError/EndOfFile, or zstd/struct errors of a damaged chunk
                result.error = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
                return
            yield record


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


def rewrite(source: Path, keep_original: bool = False) -> ReindexResult:
    """Stream every complete message of ``source`` into a complete file that replaces it, with
    ``metadata.yaml`` beside it. Memory stays bounded (one chunk at a time)."""
    result = ReindexResult(source.name)
    temporary = source.with_name(source.name + ".reindex")
    temporary.unlink(missing_ok=True)  # a leftover of an interrupted reindex
    writer = McapBagWriter(source.parent, chunk_size=CHUNK_SIZE, flush_period_s=None, fsync=True,
                           file_name=temporary.name, exist_ok=True)
    writer.relative_path = source.name
    schemas: dict[int, Schema] = {}
    channel_ids: dict[int, int] = {}  # id in source → id in the new file
    try:
        for record in iter_records(source, result):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel) and record.id not in channel_ids:
                schema = schemas.get(record.schema_id)
                if schema is None:  # no schema: its messages could not be decoded by type; skipped
                    continue
                channel_ids[record.id] = writer.add_connection(
                    record.topic, schema.name, schema.data.decode("utf-8", errors="replace"),
                    type_hash=record.metadata.get("topic_type_hash", ""),
                    offered_qos_profiles=load_qos_profiles(record.metadata.get("offered_qos_profiles", "")),
                    serialization_format=record.message_encoding or "cdr")
            elif isinstance(record, Message) and record.channel_id in channel_ids:
                writer.write(channel_ids[record.channel_id], record.log_time, record.data)
                result.messages += 1
        result.topics = len(channel_ids)
        writer.close()  # also writes metadata.yaml, naming source
    except BaseException:
        writer.abort()
        temporary.unlink(missing_ok=True)
        raise
    if keep_original:
        source.replace(source.with_name(source.name + ".orig"))
    temporary.replace(source)
    return result


def reindex(bag_dir: str | Path, force: bool = False, keep_original: bool = False) -> ReindexResult | None:
    """Repair the MCAP file of ``bag_dir`` when it lacks its summary or ``metadata.yaml`` is missing
    (always with ``force``); returns what was written, or None when the bag was complete already.

    ``ValueError`` when ``bag_dir`` has no ``.mcap`` file or several (this package's recorder writes
    one file per bag).
    """
    bag_dir = Path(bag_dir)
    files = mcap_files(bag_dir)
    if not files:
        raise ValueError(f"{bag_dir}: no .mcap file")
    if len(files) > 1:
        raise ValueError(f"{bag_dir}: {len(files)} .mcap files; only one-file bags are supported")
    (source,) = files
    if not force and is_complete(source) and (bag_dir / "metadata.yaml").is_file():
        return None
    return rewrite(source, keep_original=keep_original)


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
        result = reindex(args.bag, force=args.force, keep_original=args.keep_original)
    except (ValueError, OSError) as error:
        print(f"gaze-nav-bag-reindex: error: {error}", file=sys.stderr)
        return 1
    if result is None:
        print(f"{args.bag}: complete already (summary and metadata.yaml present); nothing to do")
        return 0
    how = "the file was complete" if result.complete else f"the file ends in an incomplete record: {result.error}"
    print(f"{args.bag / result.file}: {result.messages} messages on {result.topics} topics written with summary "
          f"and metadata.yaml ({how})")
    return 0


__all__ = ["ReindexResult", "is_complete", "iter_records", "main", "mcap_files", "reindex", "rewrite"]


if __name__ == "__main__":
    sys.exit(main())
