"""Bags cut short: a recorder killed, a disk full, a copy stopped. What indexes a bag is written
last (ROS 1's connection and chunk records, MCAP's summary and footer, sqlite3's late pages), so
``rosbags`` cannot open one that lost its end. Here such a bag is read from its start, record by
record, as ``rosbag reindex`` and MCAP's stream reader do, down into the chunk the cut went
through (an uncompressed chunk, or as much of a compressed one as decompresses), and the import
goes on from what was read, saying what was lost.

:class:`CutBag` offers the part of ``rosbags.highlevel.AnyReader`` the import uses
(``connections``, ``messages``, ``deserialize``, the message count and times), so the import reads
an intact and a cut bag the same way. Messages come in file order, which is the order a recorder
wrote them in.
"""

from __future__ import annotations

import bz2
import logging
import mmap
import shutil
import sqlite3
import struct
import tempfile
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

log = logging.getLogger(__name__)

ROS1_MAGIC = b"#ROSBAG V2.0\n"
MCAP_MAGIC = b"\x89MCAP0\r\n"


class NotCut(ValueError):
    """Not a bag this module reads, or nothing of it can be read: the original error stands."""


# --- ROS 1: records of (header fields, data), chunks holding connections and messages -------------

def _ros1_fields(buf) -> dict[str, bytes]:
    out, i = {}, 0
    while i + 4 <= len(buf):
        (n,) = struct.unpack_from("<i", buf, i)
        name, _, value = bytes(buf[i + 4:i + 4 + n]).partition(b"=")
        out[name.decode("ascii", "replace")] = value
        i += 4 + n
    return out


def _ros1_records(buf, pos: int = 0) -> Iterator[tuple[dict[str, bytes], bytes, bool]]:
    """(header, data, whole) of each record from ``pos``; the last one the buffer cuts is given
    with what it has of its data and ``whole`` False, then nothing more."""
    end = len(buf)
    while pos + 4 <= end:
        (hl,) = struct.unpack_from("<i", buf, pos)
        if hl <= 0 or pos + 4 + hl + 4 > end:
            return
        header = _ros1_fields(buf[pos + 4:pos + 4 + hl])
        (dl,) = struct.unpack_from("<i", buf, pos + 4 + hl)
        start = pos + 8 + hl
        whole = start + dl <= end
        yield header, buf[start:min(start + dl, end)], whole
        if not whole:
            return
        pos = start + dl


def _decompress_some(kind: str, data: bytes) -> bytes:
    """As much of ``data`` as decompresses (all of it when it is whole)."""
    if kind in ("", "none"):
        return data
    try:
        if kind == "bz2":
            return bz2.BZ2Decompressor().decompress(data)
        if kind == "lz4":
            import lz4.frame

            return lz4.frame.LZ4FrameDecompressor().decompress(data)
        if kind == "zstd":
            import zstandard

            return zstandard.ZstdDecompressor().decompressobj().decompress(data)
    except Exception as e:  # noqa: BLE001 - a cut compressed stream: what came out before the damage
        log.debug("chunk (%s) stops decompressing: %s", kind, e)
        return b""
    raise NotCut(f"chunk compression {kind!r} not known")


class _Scan:
    """What one pass over a cut bag found: connections by id (topic, type, definition, digest,
    format), and what is known of the lost part."""

    def __init__(self, expected: int = 0):
        self.conns: dict[int, dict] = {}
        self.lost = ""
        self.expected = expected  # the message count the bag's metadata gives, 0 where it gives none


def _scan_ros1(path: Path, scan: _Scan) -> Iterator[tuple[int, int, bytes]]:
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        if buf[:len(ROS1_MAGIC)] != ROS1_MAGIC:
            raise NotCut(f"{path}: not a ROS 1 bag (version 2.0)")
        chunks, whole_chunks, in_whole, in_cut = 0, 0, 0, 0
        for header, data, whole in _ros1_records(buf, len(ROS1_MAGIC)):
            op = header.get("op", b"\0")[0]
            if op == 0x03:  # the bag header, rewritten when the bag was closed
                chunks = struct.unpack("<i", header["chunk_count"])[0] if "chunk_count" in header else 0
            elif op == 0x05:  # a chunk
                inner = _decompress_some(header.get("compression", b"none").decode(), data)
                n = 0
                for m in _ros1_chunk(inner, scan):
                    n += 1
                    yield m
                whole_chunks += whole
                in_whole, in_cut = (in_whole + n, in_cut) if whole else (in_whole, n)
            elif op == 0x07:
                _ros1_connection(header, data, scan)
        if chunks > whole_chunks:
            about = round(in_whole / max(whole_chunks, 1) * (chunks - whole_chunks)) - in_cut
            scan.lost = (f"{chunks - whole_chunks} of its {chunks} chunks cut off or cut through: about "
                         f"{max(about, 0)} messages lost (at the average of the chunks read)")
        elif not chunks:
            scan.lost = "the bag was never closed (its header counts no chunks): what follows the cut is unknown"


def _ros1_chunk(inner: bytes, scan: _Scan) -> Iterator[tuple[int, int, bytes]]:
    for header, data, whole in _ros1_records(inner):
        op = header.get("op", b"\0")[0]
        if op == 0x07:
            _ros1_connection(header, data, scan)
        elif op == 0x02 and whole:
            conn = struct.unpack("<I", header["conn"])[0]
            sec, nsec = struct.unpack("<II", header["time"])
            if conn in scan.conns:
                yield conn, sec * 1_000_000_000 + nsec, data


def _ros1_connection(header: dict[str, bytes], data, scan: _Scan) -> None:
    from rosbags.typesys.msg import normalize_msgtype

    conn = struct.unpack("<I", header["conn"])[0]
    if conn in scan.conns:
        return
    f = _ros1_fields(data)
    scan.conns[conn] = {"topic": header["topic"].decode(), "msgtype": normalize_msgtype(f["type"].decode()),
                        "msgdef": f.get("message_definition", b"").decode(), "digest": f.get("md5sum", b"").decode(),
                        "format": "msg", "ros1": True,
                        "callerid": f["callerid"].decode() if "callerid" in f else None,
                        "latching": int(f["latching"]) if "latching" in f else None}


# --- MCAP: records parsed by the ``mcap`` package, the chunk a cut went through by hand -----------

def _scan_mcap(path: Path, scan: _Scan) -> Iterator[tuple[int, int, bytes]]:
    from mcap.records import Chunk

    schemas: dict[int, tuple[str, str, str]] = {}
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        if buf[:len(MCAP_MAGIC)] != MCAP_MAGIC:
            raise NotCut(f"{path}: not an MCAP file")
        pos = len(MCAP_MAGIC)
        while pos + 9 <= len(buf):
            op, length = buf[pos], struct.unpack_from("<Q", buf, pos + 1)[0]
            body = pos + 9
            if op == 0x02:  # the footer: the file is whole after all
                break
            if body + length > len(buf):  # the record the cut went through
                if op == 0x06:
                    yield from _mcap_records(_mcap_cut_chunk(buf[body:]), scan, schemas)
                scan.lost = f"the file ends inside a record at byte {len(buf)}: the rest of it is lost"
                return
            record = buf[body:body + length]
            if op == 0x06:
                chunk = Chunk.read(_stream(record))
                yield from _mcap_records(_decompress_some(chunk.compression, chunk.data), scan, schemas)
            elif op in (0x03, 0x04, 0x05):
                yield from _mcap_records(bytes([op]) + struct.pack("<Q", length) + record, scan, schemas)
            pos = body + length


def _stream(data: bytes):
    import io

    from mcap.data_stream import ReadDataStream

    return ReadDataStream(io.BytesIO(bytes(data)))


def _mcap_cut_chunk(body) -> bytes:
    """The records a chunk cut short still gives: its fixed fields, then as much of its records
    as decompresses."""
    head = 8 + 8 + 8 + 4
    if len(body) < head + 4:
        return b""
    (n,) = struct.unpack_from("<I", body, head)
    compression = bytes(body[head + 4:head + 4 + n]).decode("ascii", "replace")
    start = head + 4 + n + 8
    return _decompress_some(compression, bytes(body[start:])) if len(body) > start else b""


def _mcap_records(data: bytes, scan: _Scan, schemas: dict) -> Iterator[tuple[int, int, bytes]]:
    """The schemas, channels and messages in ``data`` (a chunk's records, or one record), up to
    the first one it cuts."""
    from mcap.records import Channel, Message, Schema

    pos = 0
    while pos + 9 <= len(data):
        op, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if pos + 9 + length > len(data):
            return
        record = data[pos + 9:pos + 9 + length]
        if op == 0x03:
            s = Schema.read(_stream(record))
            schemas[s.id] = (s.name, s.encoding, s.data.decode("utf-8", "replace"))
        elif op == 0x04:
            c = Channel.read(_stream(record))
            name, enc, text = schemas.get(c.schema_id, ("", "", ""))
            scan.conns.setdefault(c.id, {"topic": c.topic, "msgtype": name, "msgdef": text, "digest": "",
                                         "format": "idl" if enc == "ros2idl" else "msg", "ros1": False,
                                         "encoding": c.message_encoding})
        elif op == 0x05:
            m = Message.read(_stream(record), length)
            if m.channel_id in scan.conns:
                yield m.channel_id, m.log_time, m.data
        pos += 9 + length


# --- rosbag2 sqlite3: a copy padded to the size its header declares, read row by row -------------

def _scan_sqlite(db: Path, scan: _Scan) -> Iterator[tuple[int, int, bytes]]:
    con = sqlite3.connect(f"file:{db}?immutable=1", uri=True)
    try:
        cols = {r[1] for r in con.execute("PRAGMA table_info(topics)")}
        hashes = "type_description_hash" in cols
        defs = {}
        if con.execute("SELECT count(*) FROM sqlite_master WHERE name='message_definitions'").fetchone()[0]:
            for ty, enc, text in con.execute("SELECT topic_type, encoding, encoded_message_definition "
                                             "FROM message_definitions"):
                defs[ty] = ("idl" if enc == "ros2idl" else "msg", text)
        for row in con.execute("SELECT id, name, type" + (", type_description_hash" if hashes else "") +
                               " FROM topics"):
            fmt, text = defs.get(row[2], ("none", ""))
            scan.conns[row[0]] = {"topic": row[1], "msgtype": row[2], "msgdef": text, "format": fmt,
                                  "digest": row[3] if hashes else "", "ros1": False}
        try:
            last = con.execute("SELECT max(id) FROM messages").fetchone()[0] or 0
        except sqlite3.DatabaseError:  # the table's last page is gone: its rows are numbered 1, 2, ...
            last = scan.expected
        bad = 0
        for i in range(1, last + 1):
            try:
                row = con.execute("SELECT topic_id, timestamp, data FROM messages WHERE id = ?", (i,)).fetchone()
            except sqlite3.DatabaseError:
                bad += 1
                continue
            if row is not None and row[0] in scan.conns:
                yield row[0], row[1], bytes(row[2])
        if bad:
            scan.lost = f"{bad} rows lie on pages the cut removed"
    except sqlite3.DatabaseError as e:
        raise NotCut(f"{db}: {e}") from None
    finally:
        con.close()


def _padded_copy(db: Path, into: Path) -> Path:
    """``db`` copied and filled with zero pages up to the page count its header declares (sqlite
    refuses a file shorter than that; the zero pages read as damaged, the rest as it was)."""
    head = db.open("rb").read(100)
    if not head.startswith(b"SQLite format 3\0"):
        raise NotCut(f"{db}: not an sqlite3 database")
    page = struct.unpack(">H", head[16:18])[0]
    page = 65536 if page == 1 else page
    pages = struct.unpack(">I", head[28:32])[0]
    out = into / db.name
    shutil.copyfile(db, out)
    size = out.stat().st_size
    if pages * page > size:
        with out.open("r+b") as f:
            f.truncate(pages * page)
    return out


# --- the reader ------------------------------------------------------------------------------------

class CutBag:
    """A bag (one ROS 1 file, one rosbag2 folder or one MCAP file) read from its start up to where
    it was cut. ``cut`` says what was read and what is known of the rest."""

    def __init__(self, path: Path, default_typestore):
        self.path, self._tmp = path, None
        self._files, self._scanner, expected = self._layout(path)
        self._expected = expected
        scan, self.message_count = _Scan(expected), 0
        counts: Counter = Counter()
        self.start_time, self.end_time = 2**63 - 1, 0
        for f in self._files:
            for cid, t, _ in self._scanner(f, scan):
                counts[cid] += 1
                self.start_time, self.end_time = min(self.start_time, t), max(self.end_time, t)
        self.message_count = sum(counts.values())
        if not self.message_count:
            self.close()
            raise NotCut(f"{path}: no message could be read")
        self._conns = scan.conns
        self.connections = self._connections(counts)
        self.typestore = self._types(default_typestore)
        lost = (f"{expected - self.message_count} of its {expected} messages lost" if expected else scan.lost)
        self.cut = f"the bag was cut short; read from its start without its index: {self.message_count} messages" + (
            f"; {lost}" if lost else "")

    def _layout(self, path: Path):
        """The files to read, their scanner, and the message count the bag's metadata promises."""
        if path.is_dir():
            from ruamel.yaml import YAML

            if (path / "metadata.yaml").is_file():
                meta = YAML(typ="safe").load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
                files = [path / Path(p).name for p in meta["relative_file_paths"]]
                sqlite, expected = meta.get("storage_identifier") == "sqlite3", int(meta.get("message_count", 0))
            else:  # a recorder killed before it wrote its metadata: the storage files as they are
                files = sorted(path.glob("*.db3")) or sorted(path.glob("*.mcap"))
                sqlite, expected = bool(files) and files[0].suffix == ".db3", 0
                if not files:
                    raise NotCut(f"{path}: a folder with neither metadata.yaml nor a .db3 or .mcap file")
            if sqlite:
                self._tmp = Path(tempfile.mkdtemp(prefix="vinenav-cut-"))
                log.warning("%s: reading a padded copy of its database in %s", path, self._tmp)
                return [_padded_copy(f, self._tmp) for f in files], _scan_sqlite, expected
            return files, _scan_mcap, expected
        head = path.open("rb").read(16)
        if head.startswith(ROS1_MAGIC):
            return [path], _scan_ros1, 0
        if head.startswith(MCAP_MAGIC):
            return [path], _scan_mcap, 0
        raise NotCut(f"{path}: neither a ROS 1 bag, a rosbag2 folder nor an MCAP file")

    def _connections(self, counts: Counter):
        from rosbags.interfaces import (
            Connection,
            ConnectionExtRosbag1,
            ConnectionExtRosbag2,
            MessageDefinition,
            MessageDefinitionFormat,
        )

        out = []
        for cid, c in self._conns.items():
            fmt = {"msg": MessageDefinitionFormat.MSG, "idl": MessageDefinitionFormat.IDL}.get(
                c["format"] if c["msgdef"] else "none", MessageDefinitionFormat.NONE)
            ext = (ConnectionExtRosbag1(c.get("callerid"), c.get("latching")) if c["ros1"]
                   else ConnectionExtRosbag2("cdr", []))
            out.append(Connection(cid, c["topic"], c["msgtype"], MessageDefinition(fmt, c["msgdef"]), c["digest"],
                                  counts[cid], ext, self))
        return out

    def _types(self, default_typestore):
        """The bag's own definitions where it carries them (as rosbags' AnyReader takes them),
        else the default store's."""
        from rosbags.interfaces import MessageDefinitionFormat
        from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

        types = {}
        for c in self.connections:
            if c.msgdef.format == MessageDefinitionFormat.MSG:
                types.update(get_types_from_msg(c.msgdef.data, c.msgtype))
            elif c.msgdef.format == MessageDefinitionFormat.IDL:
                types.update(get_types_from_idl(c.msgdef.data))
        if not types:
            return default_typestore
        ts = get_typestore(Stores.EMPTY)
        ts.register(types)
        return ts

    @property
    def is2(self) -> bool:
        return not any(c["ros1"] for c in self._conns.values())

    def messages(self, connections=()) -> Iterator[tuple[object, int, bytes]]:
        by_id = {c.id: c for c in (connections or self.connections)}
        scan = _Scan(self._expected)
        for f in self._files:
            for cid, t, raw in self._scanner(f, scan):
                if cid in by_id:
                    yield by_id[cid], t, raw

    def deserialize(self, raw: bytes, msgtype: str):
        ts = self.typestore
        return ts.deserialize_cdr(raw, msgtype) if self.is2 else ts.deserialize_ros1(raw, msgtype)

    def close(self) -> None:
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None


def open_cut(paths: list[str], default_typestore) -> CutBag:
    """The one bag of ``paths`` read as a cut bag; :class:`NotCut` where that is not possible."""
    if len(paths) != 1:
        raise NotCut("a cut bag is read alone (one file or folder at a time)")
    try:
        return CutBag(Path(paths[0]), default_typestore)
    except NotCut:
        raise
    except Exception as e:  # noqa: BLE001 - whatever else stops the scan: the bag is not readable this way
        raise NotCut(f"{paths[0]}: {type(e).__name__}: {e}") from None
