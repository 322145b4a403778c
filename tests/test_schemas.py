import json
from pathlib import Path

import msgpack
import numpy as np
import pytest
from _examples import examples, small_rgbd
from pydantic import ValidationError

from schemas import (
    CAMERAS,
    RGBD,
    RGBD_TOPIC,
    TOPICS,
    CmdVel,
    DecodeError,
    FrameEncoder,
    Image,
    LaneState,
    NavState,
    decode,
    encode,
    lookup,
    peek_header,
)
from schemas.registry import UnknownTopic, health_key, schema_fingerprint

# the frozen generations of payloads, oldest first (tests/golden/make_payloads.py)
GOLDEN = sorted(Path(__file__).with_name("golden").glob("v*_payloads.json"), key=lambda p: int(p.name[1:].split("_")[0]))


@pytest.mark.parametrize("topic", TOPICS, ids=lambda t: t.pattern)
def test_round_trip_every_message(topic):
    msg = examples()[topic.model]
    for key in topic.keys():
        back = decode(key, encode(msg))
        assert type(back) is topic.model
        assert back == msg


def test_encoding_is_plain_msgpack():
    msg = small_rgbd(w=160, h=120)  # big enough for the by-reference path
    raw = encode(msg)
    assert raw == msgpack.packb(msg.model_dump(), use_bin_type=True)
    assert FrameEncoder().encode(msg) == raw
    generic = msgpack.unpackb(raw)
    assert generic["camera"] == "front" and len(generic["rgb"]["data"]) == 160 * 120 * 3


def test_frame_encoder_reuses_its_buffer():
    enc = FrameEncoder()
    a = enc.encode(small_rgbd(w=160, h=120, seed=1))
    first = bytes(a)
    b = enc.encode(small_rgbd(w=160, h=120, seed=2))
    assert a is b  # same buffer, rewritten
    assert bytes(b) != first
    assert decode(RGBD_TOPIC, bytes(b)).rgb.array().tolist() == small_rgbd(w=160, h=120, seed=2).rgb.array().tolist()


def test_images_decode_to_numpy_without_copies():
    msg = small_rgbd(w=64, h=48)
    payload = bytearray(encode(msg))
    back = decode("cams/front/rgbd", payload)
    rgb = back.rgb.array()
    assert rgb.shape == (48, 64, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb, msg.rgb.array())
    np.testing.assert_array_equal(back.depth.array(), msg.depth.array())
    # the array is a view of the payload: changing the received bytes shows through
    offset = bytes(payload).index(msg.rgb.data)
    payload[offset] = (payload[offset] + 1) % 256
    assert int(rgb[0, 0, 0]) == (int(msg.rgb.array()[0, 0, 0]) + 1) % 256


def test_payload_from_older_schema_decodes():
    """Every frozen generation of payloads keeps decoding to the values it was made from, and the
    newest holds every topic."""
    assert [p.name for p in GOLDEN][:1] == ["v1_payloads.json"]
    newest = json.loads(GOLDEN[-1].read_text())
    assert set(newest) == {t.keys()[0] for t in TOPICS}, "a topic was added: freeze its payload in a new generation"
    ex = examples()
    for path in GOLDEN:
        for key, entry in json.loads(path.read_text()).items():
            msg = decode(key, bytes.fromhex(entry["hex"]))
            assert type(msg).__name__ == entry["model"]
            dumped = msg.model_dump(mode="json", exclude={"rgb", "depth", "jpeg"})
            assert dumped | entry["json"] == dumped, f"{path.name} {key}"
            assert msg == ex[type(msg)], f"{path.name} {key}"


@pytest.mark.parametrize("topic", TOPICS, ids=lambda t: t.pattern)
def test_fields_added_later_have_defaults(topic):
    """A payload that lacks every optional field (as an older producer would send) still decodes."""
    model = topic.model
    full = msgpack.unpackb(encode(examples()[model]))
    required = {n for n, f in model.model_fields.items() if f.is_required()}
    old = {k: v for k, v in full.items() if k in required}
    msg = decode(topic.keys()[0], msgpack.packb(old))
    for name, f in model.model_fields.items():
        if name not in required:
            assert getattr(msg, name) == f.get_default(call_default_factory=True)


@pytest.mark.parametrize("payload, problem", [
    (b"\xc1garbage", "not a msgpack payload"),
    (msgpack.packb([1, 2, 3]), "does not fit"),
    (msgpack.packb({"linear_mps": 0.5, "turbo": True}), "unknown field `turbo`"),
    (msgpack.packb({"linear_mps": "fast"}), "field 'linear_mps'"),
    (msgpack.packb({"linear_mps": float("nan")}), "field 'linear_mps'"),
    (msgpack.packb({"linear_mps": 50.0}), "field 'linear_mps'"),
    (b"", "not a msgpack payload"),
])
def test_malformed_payload_names_topic_and_problem(payload, problem):
    with pytest.raises(DecodeError) as err:
        decode("cmd_vel", payload)
    assert err.value.topic == "cmd_vel"
    assert problem in str(err.value)
    assert str(err.value).startswith("cmd_vel: ")


def test_wrong_image_size_is_rejected():
    good = msgpack.unpackb(encode(small_rgbd()))
    good["rgb"]["data"] = good["rgb"]["data"][:-3]
    with pytest.raises(DecodeError, match=r"cams/left/rgbd: field 'rgb': .*141 bytes but 8x6 rgb8 needs 144"):
        decode("cams/left/rgbd", msgpack.packb(good))
    bad = msgpack.unpackb(encode(small_rgbd()))
    bad["depth"]["width"] = 4
    bad["depth"]["data"] = bad["depth"]["data"][: 4 * 6 * 2]
    with pytest.raises(DecodeError, match="not aligned"):
        decode("cams/left/rgbd", msgpack.packb(bad))


def test_unknown_key_is_a_decode_error():
    with pytest.raises(DecodeError, match="no topic in the registry matches key 'cams/top/rgbd'"):
        decode("cams/top/rgbd", encode(small_rgbd()))


def test_image_helpers():
    with pytest.raises(ValueError, match="unknown image encoding"):
        Image(width=2, height=2, encoding="yuv422", data=b"\0" * 8)
    with pytest.raises(ValueError, match="does not fit encoding"):
        Image.from_array(np.zeros((4, 4), np.uint8), "rgb8")
    with pytest.raises(ValidationError, match="expected bytes, got str"):
        Image(width=1, height=1, encoding="mono8", data="x")
    d = Image.from_array(np.arange(12, dtype=np.uint16).reshape(3, 4), "16UC1")
    assert d.array().dtype == np.dtype("<u2") and d.array()[2, 3] == 11


def test_registry_keys_and_lookup():
    assert RGBD_TOPIC.key(cam="front") == "cams/front/rgbd"
    assert RGBD_TOPIC.keyexpr == "cams/*/rgbd"
    assert RGBD_TOPIC.keys() == [f"cams/{c}/rgbd" for c in CAMERAS]
    with pytest.raises(ValueError, match="not one of"):
        RGBD_TOPIC.key(cam="top")
    with pytest.raises(ValueError, match="needs"):
        RGBD_TOPIC.key()
    for t in TOPICS:
        for k in t.keys():
            assert lookup(k) is t
    with pytest.raises(UnknownTopic):
        lookup("cams/front")
    assert health_key("planner") == "health/planner"
    with pytest.raises(ValueError):
        health_key("a/b")
    assert len(schema_fingerprint()) == 16
    assert all(t.max_age_s > 0 for t in TOPICS)


def test_peek_header_reads_stamp_and_seq():
    assert peek_header(encode(CmdVel(stamp_ns=42, seq=9))) == (42, 9)
    assert peek_header(b"\xc1") == (0, 0)


def test_enums_travel_as_ints():
    raw = msgpack.unpackb(encode(NavState(state=LaneState.TURN_IN)))
    assert raw["state"] == 4 and type(raw["state"]) is int


def test_image_from_array_without_copy_shares_memory_and_encodes_the_same():
    arr = np.arange(200 * 100 * 3, dtype=np.uint32).astype(np.uint8).reshape(100, 200, 3)
    shared = Image.from_array(arr, "rgb8", copy=False)
    copied = Image.from_array(arr, "rgb8")
    assert np.shares_memory(shared.array(), arr) and not np.shares_memory(copied.array(), arr)
    assert shared == copied
    a = RGBD(camera="front", rgb=shared, depth=Image.from_array(np.zeros((100, 200), np.uint16), "16UC1", copy=False),
             intrinsics={"width": 200, "height": 100})
    b = RGBD(camera="front", rgb=copied, depth=Image.from_array(np.zeros((100, 200), np.uint16), "16UC1"),
             intrinsics={"width": 200, "height": 100})
    assert encode(a) == encode(b) == FrameEncoder().encode(a)
