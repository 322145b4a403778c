"""The one wire codec: pydantic model <-> msgpack map.

Encoding is plain msgpack of ``model_dump()`` (any msgpack reader decodes it); large byte
fields are joined into the payload instead of being copied through msgpack's growing buffer.

Decoding is zero-copy for byte fields: msgspec parses the payload against a skeleton of the
model in which every ``Buffer`` field is a ``memoryview`` into the payload, then pydantic
validates. So ``Image.array()`` on a received frame is a numpy view of the received bytes.
Every failure raises ``DecodeError`` naming the topic and what is wrong.
"""

from __future__ import annotations

import copy
import functools
from typing import Any, TypeVar

import msgpack
import msgspec
from pydantic import BaseModel, ValidationError
from pydantic_core import PydanticUndefined

from schemas.messages import Message, _as_buffer
from schemas.registry import Topic, UnknownTopic, lookup
from schemas.validation import field_problems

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
    the next call (Zenoh copies it synchronously on put).

    ``parts`` gives the same bytes as a few contiguous pieces (the small fields merged, every big
    byte field by reference), for a transport that writes them into its own buffer itself."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._packer = msgpack.Packer(use_bin_type=True)

    def parts(self, msg: Message) -> tuple[list, int]:
        """(pieces, total bytes): joined in order they are ``encode(msg)``."""
        raw: list = []
        _pack_into(msg.model_dump(mode="python"), raw, self._packer)
        out: list = []
        small: list = []
        total = 0
        for p in raw:
            n = memoryview(p).nbytes
            total += n
            if n >= _BIG:
                if small:
                    out.append(b"".join(small))
                    small = []
                out.append(p)
            else:
                small.append(p)
        if small:
            out.append(b"".join(small))
        return out, total

    def join(self, parts: list, total: int) -> bytes | bytearray:
        if len(parts) == 1 and isinstance(parts[0], bytes):
            return parts[0]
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

    def encode(self, msg: Message) -> bytes | bytearray:
        return self.join(*self.parts(msg))


def _wire_default(info: Any) -> Any:
    """The pydantic field's default as a msgspec field default (NODEFAULT: required)."""
    if info.default_factory is not None:
        return msgspec.field(default_factory=info.default_factory)
    d = info.default
    if d is PydanticUndefined:
        return msgspec.NODEFAULT
    if isinstance(d, (list, dict, set, BaseModel)):
        return msgspec.field(default_factory=lambda d=d: copy.deepcopy(d))
    return d


@functools.cache
def _skeleton(model: type[BaseModel]) -> type[msgspec.Struct]:
    """msgspec struct mirroring ``model``'s fields and defaults: Buffer fields as memoryview,
    nested models as nested skeletons, everything else ``Any`` (pydantic validates it from the
    struct's attributes afterwards, nested structs included, without building dicts first)."""
    fields = []
    for name, info in model.model_fields.items():
        ann: Any = Any
        if any(getattr(m, "func", None) is _as_buffer for m in info.metadata):
            ann = memoryview
        elif isinstance(info.annotation, type) and issubclass(info.annotation, BaseModel):
            ann = _skeleton(info.annotation)
        default = _wire_default(info)
        fields.append((name, ann) if default is msgspec.NODEFAULT else (name, ann, default))
    return msgspec.defstruct(f"_{model.__name__}Wire", fields, forbid_unknown_fields=True, kw_only=True)


def decode_as(model: type[M], payload: bytes | bytearray | memoryview, topic: str = "") -> M:
    name = topic or model.__name__
    try:
        wire = msgspec.msgpack.decode(payload, type=_skeleton(model))
    except msgspec.ValidationError as e:
        raise DecodeError(name, f"payload does not fit {model.__name__}: {e}") from None
    except msgspec.DecodeError as e:
        raise DecodeError(name, f"not a msgpack payload ({e})") from None
    try:
        return model.model_validate(wire, from_attributes=True)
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
