"""Process replay: the segment (recorded from its seed by the simulator, 7 s) through perception and
the planner in lockstep, compared with the committed references (tests/data/replay/reference.json)
within per-field tolerances, and with the live run that recorded it.

A change to the model, the path extraction, the controller or the state machine fails here and is
accepted, as a reviewed diff of reference.json, with
``pytest tests/test_process_replay.py --update-references`` (or ``vinenav process-replay --update``).
"""

from __future__ import annotations

import copy
import json
from dataclasses import replace

import pytest

from vinenav.experiments.process_replay import (
    DATA,
    LIVE,
    REFERENCE,
    compare,
    record_segment,
    replay_segment,
)


@pytest.fixture(scope="module")
def segment(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    record_segment(d)
    return d


@pytest.fixture(scope="module")
def replayed(segment):
    return replay_segment(segment)


@pytest.mark.integration
def test_replay_reproduces_the_references(segment, replayed, request):
    ref_path = DATA / REFERENCE
    if request.config.getoption("--update-references"):
        ref_path.write_text(json.dumps(replayed, indent=0) + "\n")
    ref = json.loads(ref_path.read_text())
    assert len(replayed["paths"]) == len(ref["paths"]) == 60  # every frame answered
    assert len(replayed["commands"]) == 60 and [c["ref_stamp_ns"] for c in replayed["commands"]] == \
        [p["stamp_ns"] for p in replayed["paths"]]  # lockstep: one command per frame, for that frame
    assert not compare(replayed, json.loads((segment / LIVE).read_text()))  # the replay is the live run
    diffs = compare(replayed, ref)
    assert not diffs, "\n".join(diffs[:20]) + "\n(accept with: pytest tests/test_process_replay.py --update-references)"


@pytest.mark.integration
def test_a_changed_controller_shows_up(segment, replayed):
    """A softer lateral gain changes the commands beyond the tolerances; the paths stay."""
    from vinenav.autonomy.control import ControlParams
    from vinenav.autonomy.navigator import NavParams

    soft = replay_segment(segment, nav_params=NavParams(control=replace(ControlParams(), natural_freq=0.4)))
    diffs = compare(soft, replayed)
    assert any(d.startswith("commands[") and ".angular_radps" in d for d in diffs)
    assert not [d for d in diffs if d.startswith("paths")]


@pytest.mark.integration
def test_compare_names_the_field_and_the_tolerance(replayed):
    bent = copy.deepcopy(replayed)
    bent["paths"][7]["heading_rad"] += 0.01
    bent["paths"][9]["found"] = not bent["paths"][9]["found"]
    bent["commands"].pop()
    diffs = compare(bent, replayed)
    assert any(d.startswith("paths[7].heading_rad") and "tolerance 0.002" in d for d in diffs)
    assert any(d.startswith("paths[9].found") for d in diffs)
    assert "commands: 59 messages, the reference has 60" in diffs
