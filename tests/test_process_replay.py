"""Process replay: the segment (recorded from its seed into the cache when missing) through
perception and the planner, each alone and together, in lockstep, compared with the committed
references within per-field tolerances, and with the live run that recorded the segment.

A change to the model, the path extraction, the controller or the state machine fails here and is
accepted, as a reviewed diff of vinenav/data/replay/reference.json, with
``pytest tests/test_process_replay.py --update-references`` (or ``vinenav process-replay --update``).
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from dataclasses import replace

import pytest

from vinenav.experiments.process_replay import (
    DATA,
    REFERENCE,
    REPLAYS,
    compare,
    live_outputs,
    replay_segment,
)


@pytest.fixture(scope="module")
def replayed():
    return {name: replay_segment(alone=name) for name in REPLAYS}


@pytest.mark.integration
def test_each_process_alone_and_the_stack_reproduce_the_references(replayed, request):
    ref_path = DATA / REFERENCE
    if request.config.getoption("--update-references"):
        ref_path.write_text(json.dumps(replayed["stack"], indent=0) + "\n")
    ref = json.loads(ref_path.read_text())
    stack = replayed["stack"]
    assert len(stack["paths"]) == len(ref["paths"]) == 60  # every frame answered
    assert len(stack["commands"]) == 60 and [c["ref_stamp_ns"] for c in stack["commands"]] == \
        [p["stamp_ns"] for p in stack["paths"]]  # lockstep: one command per frame, for that frame
    assert not compare(stack, live_outputs())  # the replay is the live run
    for name, got in replayed.items():
        assert set(got) == set(REPLAYS[name].outputs)
        diffs = compare(got, ref, REPLAYS[name].tolerances())
        assert not diffs, name + ":\n" + "\n".join(diffs[:20]) + "\n(accept with: pytest tests/test_process_replay.py --update-references)"


@pytest.mark.integration
def test_a_changed_controller_shows_up_in_the_planner_alone_and_not_in_perception(replayed):
    """A softer lateral gain changes the planner's commands beyond the tolerances; perception
    replayed alone, fed the recorded commands, gives the same paths."""
    from vinenav.autonomy.control import ControlParams
    from vinenav.autonomy.navigator import NavParams

    soft = NavParams(control=replace(ControlParams(), natural_freq=0.4))
    diffs = compare(replay_segment(nav_params=soft, alone="planner"), replayed["planner"],
                    REPLAYS["planner"].tolerances())
    assert any(d.startswith("commands[") and ".angular_radps" in d for d in diffs)
    assert not compare(replay_segment(nav_params=soft, alone="perception"), replayed["perception"],
                       REPLAYS["perception"].tolerances())


@pytest.mark.integration
def test_compare_names_the_field_and_the_tolerance(replayed):
    stack = replayed["stack"]
    bent = copy.deepcopy(stack)
    bent["paths"][7]["heading_rad"] += 0.01
    bent["paths"][9]["found"] = not bent["paths"][9]["found"]
    bent["commands"].pop()
    diffs = compare(bent, stack)
    assert any(d.startswith("paths[7].heading_rad") and "tolerance 0.002" in d for d in diffs)
    assert any(d.startswith("paths[9].found") for d in diffs)
    assert "commands: 59 messages, the reference has 60" in diffs


@pytest.mark.integration
def test_the_command_replays_the_segment_from_anywhere(tmp_path):
    """The references are package data and the segment is made from its seed: ``vinenav
    process-replay`` needs no checkout beside it (run here from an empty folder)."""
    out = subprocess.run([sys.executable, "-m", "vinenav", "process-replay", "--process", "planner"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "process replay planner" in out.stdout and "0 differences beyond the tolerances" in out.stdout
