"""The one wire codec: pydantic model <-> msgpack map.

Encoding is plain msgpack of ``model_dump()`` (any msgpack reader decodes it); large byte
fields are joined into the payload instead of being copied through msgpack's growing buffer.

Decoding is zero-copy for byte fields: msgspec parses the payload against a skeleton of the
model in which every ``Buffer`` field is a ``memoryview`` into the payload, then pydantic
validates. So ``Image.array()`` on a received frame is a numpy view of the received bytes.
Every failure raises ``DecodeError`` naming the topic and what is wrong.
"""

from __future__ import annotations

import functools
from typing import Any, TypeVar

import msgpack
import msgspec
from pydantic import BaseModel, ValidationError

from .messages import Message, _as_buffer
from .validation import field_problems
from .registry import Topic, UnknownTopic, lookup

M = TypeVar("M", bound=Message)


class DecodeError(ValueError):
    """A payload that cannot be turned into its topic's message."""

    def __init__(self, topic: str, problem: str):
        super().__init__(f"{topic}: {problem}")
        self.topic = topic
        self.problem = problem


#: byte fields at least this long are joined into the payload by reference instead of being
#: copied through msgpack's growing buffer first (one copy per frame instead of two).
_BIG = 32 * 1024


def _bin_header(n: int) -> bytes:
    if n < 0x100:
        return b"\xc4" + n.to_bytes(1, "big")
    if n < 0x10000:
        return b"\xc5" + n.to_bytes(2, "big")
    return b"\xc6" + n.to_bytes(4, "big")


def _pack_into(obj: dict, parts: list, packer: msgpack.Packer) -> None:
    parts.append(packer.pack_map_header(len(obj)))
    for k, v in obj.items():
        parts.append(packer.pack(k))
        if isinstance(v, dict):
            _pack_into(v, parts, packer)
        elif isinstance(v, (bytes, bytearray, memoryview)) and memoryview(v).nbytes >= _BIG:
            parts.append(_bin_header(memoryview(v).nbytes))
            parts.append(v)
        else:
            parts.append(packer.pack(v))


def encode(msg: Message) -> bytes:
    """Standard msgpack of ``msg.model_dump()``; any msgpack reader decodes it."""
    parts: list = []
    _pack_into(msg.model_dump(mode="python"), parts, msgpack.Packer(use_bin_type=True))
    return b"".join(parts)


class FrameEncoder:
    """``encode`` into one reused buffer: a publisher of same-sized frames writes each frame
    into warm memory instead of allocating 1.5 MB per frame. The returned buffer is valid until
    the next call (Zenoh copies it synchronously on put)."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._packer = msgpack.Packer(use_bin_type=True)

    def encode(self, msg: Message) -> bytes | bytearray:
        parts: list = []
        _pack_into(msg.model_dump(mode="python"), parts, self._packer)
        total = sum(memoryview(p).nbytes for p in parts)
        if total < _BIG:
            return b"".join(parts)
        if len(self._buf) != total:
            self._buf = bytearray(total)
        view = memoryview(self._buf)
        pos = 0
        for p in parts:
            n = memoryview(p).nbytes
            view[pos:pos + n] = p
            pos += n
        return self._buf


@functools.cache
def _skeleton(model: type[BaseModel]) -> type[msgspec.Struct]:
    """msgspec struct mirroring ``model``'s field names: Buffer fields as memoryview, nested
    models as nested skeletons, everything else ``Any`` (pydantic validates it afterwards)."""
    fields = []
    for name, info in model.model_fields.items():
        ann: Any = Any
        if any(getattr(m, "func", None) is _as_buffer for m in info.metadata):
            ann = memoryview
        elif isinstance(info.annotation, type) and issubclass(info.annotation, BaseModel):
            ann = _skeleton(info.annotation)
        fields.append((name, ann, msgspec.UNSET))
    return msgspec.defstruct(f"_{model.__name__}Wire", fields, forbid_unknown_fields=True)


def _to_dict(s: msgspec.Struct) -> dict:
    out = {}
    for f in s.__struct_fields__:
        v = getattr(s, f)
        if v is msgspec.UNSET:
            continue
        out[f] = _to_dict(v) if isinstance(v, msgspec.Struct) else v
    return out


def decode_as(model: type[M], payload: bytes | bytearray | memoryview, topic: str = "") -> M:
    name = topic or model.__name__
    try:
        wire = msgspec.msgpack.decode(payload, type=_skeleton(model))
    except msgspec.ValidationError as e:
        raise DecodeError(name, f"payload does not fit {model.__name__}: {e}") from None
    except msgspec.DecodeError as e:
        raise DecodeError(name, f"not a msgpack payload ({e})") from None
    try:
        return model.model_validate(_to_dict(wire))
    except ValidationError as e:
        raise DecodeError(name, "; ".join(field_problems(e, limit=5))) from None


def decode(topic: Topic | str, payload: bytes | bytearray | memoryview) -> Message:
    """Decode a payload received on ``topic`` (a Topic or a concrete key)."""
    if isinstance(topic, str):
        try:
            t = lookup(topic)
        except UnknownTopic as e:
            raise DecodeError(topic, str(e)) from None
        return decode_as(t.model, payload, topic)
    return decode_as(topic.model, payload, topic.pattern)


def peek_header(payload: bytes | bytearray | memoryview) -> tuple[int, int]:
    """(stamp_ns, seq) of a payload without decoding its body: the header fields come first."""
    unpacker = msgpack.Unpacker(raw=False)
    unpacker.feed(payload[:256])
    stamp = seq = 0
    try:
        n = unpacker.read_map_header()
        for _ in range(min(n, 4)):
            k = unpacker.unpack()
            if k == "stamp_ns":
                stamp = unpacker.unpack()
            elif k == "seq":
                seq = unpacker.unpack()
            else:
                break
    except Exception:
        pass
    return (stamp if isinstance(stamp, int) else 0, seq if isinstance(seq, int) else 0)
