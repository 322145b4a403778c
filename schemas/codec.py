"""The one wire codec: pydantic model <-> msgpack map.

Large byte fields (images) are packed as msgpack ``bin`` and come back as ``bytes`` that
``Image.array()`` views without copying. Every failure to decode raises ``DecodeError``
naming the topic and what is wrong with the payload.
"""

from __future__ import annotations

from typing import TypeVar

import msgpack
from pydantic import ValidationError

from .messages import Message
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
        elif isinstance(v, (bytes, bytearray)) and len(v) >= _BIG:
            parts.append(_bin_header(len(v)))
            parts.append(v)
        else:
            parts.append(packer.pack(v))


def encode(msg: Message) -> bytes:
    """Standard msgpack of ``msg.model_dump()``; any msgpack reader decodes it."""
    parts: list = []
    _pack_into(msg.model_dump(mode="python"), parts, msgpack.Packer(use_bin_type=True))
    return b"".join(parts)


def _describe(err: ValidationError) -> str:
    parts = []
    for e in err.errors()[:5]:
        loc = ".".join(str(p) for p in e["loc"]) or "<message>"
        parts.append(f"field '{loc}': {e['msg']}")
    more = err.error_count() - len(parts)
    return "; ".join(parts) + (f" (+{more} more)" if more > 0 else "")


def decode_as(model: type[M], payload: bytes | bytearray | memoryview, topic: str = "") -> M:
    name = topic or model.__name__
    try:
        obj = msgpack.unpackb(payload, raw=False, use_list=True, strict_map_key=True)
    except Exception as e:  # msgpack raises several unrelated types for bad bytes
        raise DecodeError(name, f"not a msgpack payload ({type(e).__name__}: {e})") from None
    if not isinstance(obj, dict):
        raise DecodeError(name, f"expected a msgpack map, got {type(obj).__name__}")
    try:
        return model.model_validate(obj)
    except ValidationError as e:
        raise DecodeError(name, _describe(e)) from None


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
