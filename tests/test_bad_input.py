"""Bad input everywhere is refused with the one error type of its reader, naming what is wrong,
and never anything else (fuzzed): messages per topic, images whose bytes do not match their
shape, compose files, vineyard specs, field maps."""

from __future__ import annotations

import json

import msgpack
import pytest
from _examples import examples
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from schemas import RGBD_TOPIC, TOPICS, DecodeError, decode, encode
from vinenav.launcher.compose import ComposeError, parse_compose
from vinenav.mapping.fieldmap import FieldMapError, parse_field_map
from vinenav.sim.spec import SpecError, parse_spec

FUZZ = settings(max_examples=600, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
KEYS = [t.keys()[0] for t in TOPICS]
EXAMPLES = {t.keys()[0]: examples()[t.model] for t in TOPICS if t.model in examples()}
JSONISH = st.recursive(st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True) |
                       st.text(max_size=12), lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
                       max_leaves=12)


@FUZZ
@given(st.sampled_from(KEYS), st.binary(max_size=300))
def test_fuzz_random_payloads_raise_only_decode_errors(key, payload):
    try:
        decode(key, payload)
    except DecodeError as e:
        assert key in str(e)


@FUZZ
@given(st.sampled_from(KEYS), st.dictionaries(st.text(max_size=10), JSONISH, max_size=6))
def test_fuzz_wrong_fields_and_types_raise_only_decode_errors(key, fields):
    try:
        decode(key, msgpack.packb(fields, use_bin_type=True))
    except DecodeError as e:
        assert key in str(e)


@FUZZ
@given(st.sampled_from(sorted(EXAMPLES)), st.data())
def test_fuzz_one_field_of_a_real_message_replaced(key, data):
    d = msgpack.unpackb(encode(EXAMPLES[key]), raw=False)
    field = data.draw(st.sampled_from(sorted(d)))
    d[field] = data.draw(JSONISH)
    try:
        decode(key, msgpack.packb(d, use_bin_type=True))
    except DecodeError as e:
        assert key in str(e)


def test_image_bytes_that_do_not_match_the_shape_are_named():
    key = RGBD_TOPIC.key(cam="front")
    d = msgpack.unpackb(encode(EXAMPLES[key]), raw=False)
    d["rgb"]["data"] = d["rgb"]["data"][:-7]
    with pytest.raises(DecodeError, match=key) as e:
        decode(key, msgpack.packb(d, use_bin_type=True))
    assert "rgb" in str(e.value)


@FUZZ
@given(st.text(max_size=400))
def test_fuzz_compose_text_raises_only_compose_errors(text):
    try:
        parse_compose(text, "fuzz.yaml", env={})
    except ComposeError as e:
        assert "fuzz.yaml" in str(e)


@FUZZ
@given(st.dictionaries(st.sampled_from(["services", "version", "x"]), JSONISH, max_size=3))
def test_fuzz_compose_structures_raise_only_compose_errors(doc):
    import yaml

    try:
        parse_compose(yaml.safe_dump(doc), "fuzz.yaml", env={})
    except ComposeError as e:
        assert "fuzz.yaml" in str(e)


SPEC_FIELDS = ["preset", "seed", "lanes", "vine_lines", "line_length_m", "lane_width_m", "slope_across_deg",
               "ditches", "dead_vine_rate", "canopy", "sun", "colors", "headland_m", "bogus"]


@FUZZ
@given(st.dictionaries(st.sampled_from(SPEC_FIELDS), JSONISH, max_size=5))
def test_fuzz_vineyard_specs_raise_only_spec_errors(doc):
    try:
        parse_spec(doc, "fuzz.yaml")
    except SpecError as e:
        assert "fuzz.yaml" in str(e)


@FUZZ
@given(JSONISH)
def test_fuzz_field_maps_raise_only_field_map_errors(doc):
    try:
        parse_field_map(doc, "fuzz.geojson")
    except FieldMapError as e:
        assert "fuzz.geojson" in str(e)


@FUZZ
@given(st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=3), max_size=3), max_size=3))
def test_fuzz_field_map_coordinates(coords):
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"id": "L1", "order": 1}, "geometry": {"type": "LineString", "coordinates": coords}}]}
    try:
        parse_field_map(json.loads(json.dumps(doc)), "fuzz.geojson")
    except FieldMapError as e:
        assert "fuzz.geojson" in str(e)
