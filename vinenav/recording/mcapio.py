"""MCAP files of vinenav sessions: writing that survives a SIGKILL, reading that survives a
truncated file, and the summary that ``vinenav info`` prints. No Zenoh here.

Layout: one channel per concrete key; message data = the raw msgpack payload exactly as it
travelled (message encoding ``msgpack``); channel schema = the pydantic model's JSON schema
(schema encoding ``jsonschema``); file metadata ``vinenav`` = registry version, schema
fingerprint, host, vinenav version. ``log_time`` = when the recorder received the message (its
clock), ``publish_time`` = the message's header ``stamp_ns``.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from schemas import (
    REGISTRY_VERSION,
    WIRE_ENCODING,
    UnknownTopic,
    lookup,
    schema_fingerprint,
)

COMPRESSIONS = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}
METADATA_NAME = "vinenav"


def recording_metadata(extra: dict[str, str] | None = None) -> dict[str, str]:
    from vinenav import __version__

    meta = {
        "registry_version": REGISTRY_VERSION,
        "schema_fingerprint": schema_fingerprint(),
        "host": socket.gethostname(),
        "vinenav_version": __version__,
    }
    meta.update(extra or {})
    return meta


class RecordingWriter:
    """Appends messages to an MCAP file and flushes a finished chunk every ``flush_period_ns``.

    Everything up to the last flush is on disk in complete records, so a process killed with
    SIGKILL loses at most one flush period; ``read_messages`` reads such a file to its last
    complete record.
    """

    def __init__(self, path: str | os.PathLike, metadata: dict[str, str] | None = None,
                 compression: str = "lz4", flush_period_ns: int = 500_000_000, chunk_size: int = 4 << 20):
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}")
        self.path = Path(path)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=COMPRESSIONS[compression])
        from vinenav import __version__

        self._writer.start(profile="", library=f"vinenav {__version__}")
        self._writer.add_metadata(METADATA_NAME, recording_metadata(metadata))
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._flush_period_ns = flush_period_ns
        self._last_flush_ns: int | None = None
        self.count = 0
        self.bytes = 0
        self._writer.flush()

    def _channel(self, key: str) -> int:
        cid = self._channels.get(key)
        if cid is not None:
            return cid
        try:
            model = lookup(key).model
            sid = self._schemas.get(model.__name__)
            if sid is None:
                sid = self._writer.register_schema(
                    name=f"vinenav.{model.__name__}", encoding="jsonschema",
                    data=json.dumps(model.model_json_schema()).encode())
                self._schemas[model.__name__] = sid
        except UnknownTopic:
            sid = 0  # not a registry topic: recorded as opaque bytes
        cid = self._writer.register_channel(topic=key, message_encoding=WIRE_ENCODING, schema_id=sid)
        self._channels[key] = cid
        return cid

    def write(self, key: str, payload: bytes, log_time_ns: int, publish_time_ns: int = 0) -> None:
        cid = self._channel(key)
        self._writer.add_message(channel_id=cid, log_time=log_time_ns, data=payload,
                                 publish_time=publish_time_ns or log_time_ns, sequence=self.count)
        self.count += 1
        self.bytes += len(payload)
        if self._last_flush_ns is None:
            self._last_flush_ns = log_time_ns
        elif log_time_ns - self._last_flush_ns >= self._flush_period_ns:
            self.flush(log_time_ns)

    def flush(self, now_ns: int | None = None) -> None:
        self._writer.flush()
        if now_ns is not None:
            self._last_flush_ns = now_ns

    def close(self) -> None:
        if self._file.closed:
            return
        try:
            self._writer.finish()
        finally:
            self._file.close()

    def abandon(self) -> None:
        """Stop writing without the summary (the disk is full): the file reads to its last
        complete record."""
        try:
            self._file.close()
        except OSError:
            pass


@dataclass
class RecordedMessage:
    key: str
    payload: bytes
    log_time_ns: int
    publish_time_ns: int
    schema_name: str


@dataclass
class Recording:
    """Messages of one file, read in file order (the recorder writes them in arrival order)."""

    path: Path
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False  # a footer was found: the writer closed the file
    problem: str = ""  # why reading stopped early, if it did


def read_messages(path: str | os.PathLike, rec: Recording | None = None) -> Iterator[RecordedMessage]:
    """Every complete message of ``path``. A file cut short (killed recorder, full disk) yields
    everything up to its last complete record; ``rec.complete``/``rec.problem`` say what happened."""
    path = Path(path)
    rec = rec if rec is not None else Recording(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with open(path, "rb") as f:
        reader = StreamReader(f, record_size_limit=1 << 30)
        it = reader.records
        while True:
            try:
                record = next(it)
            except StopIteration:
                rec.complete = True
                return
            except Exception as e:  # a cut record or chunk surfaces as mcap's, the codec's or an EOF error
                rec.problem = f"file ends early ({type(e).__name__}: {e}); read up to the last complete record"
                return
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Metadata):
                rec.metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Message):
                ch = channels.get(record.channel_id)
                if ch is None:
                    continue
                schema = schemas.get(ch.schema_id)
                yield RecordedMessage(ch.topic, record.data, record.log_time, record.publish_time,
                                      schema.name if schema else "")


@dataclass
class TopicStats:
    key: str
    schema: str
    count: int = 0
    bytes: int = 0
    first_ns: int = 0
    last_ns: int = 0

    @property
    def rate_hz(self) -> float:
        span = (self.last_ns - self.first_ns) / 1e9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class RecordingInfo:
    path: Path
    topics: dict[str, TopicStats]
    metadata: dict[str, dict[str, str]]
    complete: bool
    problem: str
    size_bytes: int

    @property
    def count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def start_ns(self) -> int:
        return min((t.first_ns for t in self.topics.values()), default=0)

    @property
    def end_ns(self) -> int:
        return max((t.last_ns for t in self.topics.values()), default=0)

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9 if self.topics else 0.0

    def render(self) -> str:
        lines = [f"file:      {self.path} ({self.size_bytes / 1e6:.1f} MB)",
                 f"state:     {'closed cleanly' if self.complete else 'NOT closed cleanly: ' + self.problem}",
                 f"duration:  {self.duration_s:.2f} s",
                 f"messages:  {self.count}"]
        meta = self.metadata.get(METADATA_NAME, {})
        if meta:
            lines.append("metadata:  " + ", ".join(f"{k}={v}" for k, v in sorted(meta.items())))
        lines.append("")
        width = max([len(k) for k in self.topics] + [5])
        lines.append(f"{'topic':<{width}}  {'count':>7}  {'rate Hz':>8}  {'MB':>8}  schema")
        for key in sorted(self.topics):
            t = self.topics[key]
            lines.append(f"{key:<{width}}  {t.count:>7}  {t.rate_hz:>8.2f}  {t.bytes / 1e6:>8.2f}  {t.schema or '-'}")
        return "\n".join(lines)

    def to_json(self) -> dict:
        return {
            "path": str(self.path), "complete": self.complete, "problem": self.problem,
            "duration_s": self.duration_s, "messages": self.count, "metadata": self.metadata,
            "topics": {k: {"count": t.count, "rate_hz": t.rate_hz, "bytes": t.bytes, "schema": t.schema}
                       for k, t in sorted(self.topics.items())},
        }


def recording_info(path: str | os.PathLike) -> RecordingInfo:
    rec = Recording(Path(path))
    topics: dict[str, TopicStats] = {}
    for m in read_messages(path, rec):
        t = topics.get(m.key)
        if t is None:
            t = topics[m.key] = TopicStats(m.key, m.schema_name, first_ns=m.log_time_ns)
        t.count += 1
        t.bytes += len(m.payload)
        t.last_ns = m.log_time_ns
    return RecordingInfo(Path(path), topics, rec.metadata, rec.complete, rec.problem, Path(path).stat().st_size)


def recording_keys(path: str | os.PathLike) -> tuple[list[str], bool]:
    """(keys, closed cleanly). From the summary at the end of the file when the recorder closed
    it, without reading the messages; a file cut short is read through instead."""
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        if summary is not None and summary.channels:
            return sorted({c.topic for c in summary.channels.values()}), True
    except Exception:  # no footer or summary: the recorder did not close the file
        pass
    info = recording_info(path)
    return sorted(info.topics), info.complete


# ---------------------------------------------------------------------------- the command line


def arguments_info(s: argparse.ArgumentParser) -> None:
    s.add_argument("file", help="FILE.mcap")
    s.add_argument("--json", action="store_true")


def run_info(args: argparse.Namespace) -> int:
    if not os.path.isfile(args.file):
        print(f"vinenav info: no such file: {args.file}", file=sys.stderr)
        return 2
    info = recording_info(args.file)
    print(json.dumps(info.to_json()) if args.json else info.render())
    return 0
