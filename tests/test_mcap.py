import json

import pytest
from _examples import examples, small_rgbd
from mcap.reader import make_reader

from schemas import REGISTRY_VERSION, CmdVel, decode, encode
from vinenav.recording.mcapio import RecordingWriter, read_messages, recording_info


def write_sample(path, n=50, compression="lz4"):
    w = RecordingWriter(path, compression=compression, flush_period_ns=100_000_000)
    for i in range(n):
        t = 1_000_000_000 + i * 66_666_667
        frame = small_rgbd(seed=i)
        frame.stamp_ns = t - 5
        w.write("cams/front/rgbd", encode(frame), t, frame.stamp_ns)
        if i % 3 == 0:
            w.write("cmd_vel", encode(CmdVel(linear_mps=i / 100, stamp_ns=t)), t + 1)
    w.write("someone/else", b"opaque", 5_000_000_000)
    return w


@pytest.mark.parametrize("compression", ["lz4", "zstd", "none"])
def test_recording_round_trip_and_standard_layout(tmp_path, compression):
    path = tmp_path / "a.mcap"
    write_sample(path, compression=compression).close()
    msgs = list(read_messages(path))
    assert len(msgs) == 50 + 17 + 1
    frames = [m for m in msgs if m.key == "cams/front/rgbd"]
    assert decode(frames[7].key, frames[7].payload).rgb.array().tolist() == small_rgbd(seed=7).rgb.array().tolist()
    assert frames[7].publish_time_ns == frames[7].log_time_ns - 5
    # a standard MCAP reader sees channels, schemas and metadata
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert channels["cams/front/rgbd"].message_encoding == "msgpack"
        schema = summary.schemas[channels["cams/front/rgbd"].schema_id]
        assert schema.encoding == "jsonschema" and schema.name == "vinenav.RGBD"
        assert "rgb" in json.loads(schema.data)["properties"]
        assert channels["someone/else"].schema_id == 0
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert meta["vinenav"]["registry_version"] == REGISTRY_VERSION
    assert {"host", "schema_fingerprint", "vinenav_version"} <= set(meta["vinenav"])


def test_info_counts_rates_duration(tmp_path):
    path = tmp_path / "a.mcap"
    write_sample(path).close()
    info = recording_info(path)
    assert info.complete and info.problem == ""
    assert info.topics["cams/front/rgbd"].count == 50
    assert info.topics["cams/front/rgbd"].rate_hz == pytest.approx(15.0, rel=1e-3)
    assert info.topics["cmd_vel"].count == 17
    assert info.duration_s == pytest.approx(4.0, abs=0.01)
    text = info.render()
    assert "closed cleanly" in text and "cams/front/rgbd" in text and "vinenav.RGBD" in text
    assert info.to_json()["topics"]["cmd_vel"]["count"] == 17


def test_truncated_file_reads_to_last_complete_record(tmp_path):
    """What a SIGKILL leaves: no summary, no footer, maybe half a chunk."""
    path = tmp_path / "a.mcap"
    w = write_sample(path, n=60)
    w.flush()  # as the recorder does every flush period; then the process dies without close()
    full = path.read_bytes()
    complete = len(list(read_messages(path)))
    assert complete == 60 + 20 + 1
    for cut in (len(full) - 1, len(full) - 300, len(full) // 2, len(full) // 3, 200):
        p = tmp_path / f"cut{cut}.mcap"
        p.write_bytes(full[:cut])
        info = recording_info(p)
        assert not info.complete and "file ends early" in info.problem
        assert 0 <= info.count <= complete
        for m in read_messages(p):
            decode(m.key, m.payload) if m.key != "someone/else" else None
    # cutting only the unflushed tail loses nothing that was flushed
    assert recording_info(tmp_path / f"cut{len(full) - 1}.mcap").count >= complete - 1


def test_writer_rejects_unknown_compression(tmp_path):
    with pytest.raises(ValueError, match="compression must be one of"):
        RecordingWriter(tmp_path / "x.mcap", compression="gzip")


def test_all_examples_survive_recording(tmp_path):
    path = tmp_path / "all.mcap"
    w = RecordingWriter(path)
    from schemas import TOPICS

    ex = examples()
    for i, t in enumerate(TOPICS):
        w.write(t.keys()[0], encode(ex[t.model]), 10 + i)
    w.close()
    got = {m.key: decode(m.key, m.payload) for m in read_messages(path)}
    assert got == {t.keys()[0]: ex[t.model] for t in TOPICS}


def test_recording_keys_from_the_summary_or_by_reading_through(tmp_path):
    from vinenav.recording.mcapio import recording_keys

    path = tmp_path / "a.mcap"
    write_sample(path).close()
    assert recording_keys(path) == (["cams/front/rgbd", "cmd_vel", "someone/else"], True)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    keys, complete = recording_keys(cut)
    assert not complete and "cams/front/rgbd" in keys


def test_recorder_keeps_one_frame_per_period_of_the_keys_matched():
    from vinenav.recording.recorder import Throttle, parse_every

    th = Throttle(parse_every(["cams/*/rgbd=2"]))
    kept = [t for t in range(0, 10_000_000_000, 66_666_667) if th.keep("cams/front/rgbd", t)]
    assert [round(t / 1e9, 2) for t in kept] == [0.0, 2.0, 4.0, 6.0, 8.0]
    assert all(th.keep("path/front", t) for t in range(0, 10**9, 10**8))  # other keys: everything
    assert th.keep("cams/back/rgbd", 1_000_000_000)  # per key
    for bad in ("cams/*/rgbd", "cams/*/rgbd=0", "=2", "cams/*/rgbd=soon"):
        with pytest.raises(ValueError, match="KEYEXPR=SECONDS"):
            parse_every([bad])
