"""The base station against the simulated stack, as ``vinenav faults`` runs it: the stack behind
the robot's gateway (started first), the base station over mutual TLS. It watches a trial while
its forged path, odometry, fix and service tokens reach nothing, and the trial completes with 0
interventions; a trial whose front and back cameras are blinded asks for help with the frame, and a person's
``job resume`` from the base station carries it on to the end."""

from __future__ import annotations

import pytest

pytestmark = [pytest.mark.integration, pytest.mark.slow]


@pytest.mark.parametrize("name", ["forged", "help"])
def test_the_base_station_against_the_simulated_stack(name, tmp_path, zenoh_env):
    from vinenav.experiments.faults import FAULTS, run_fault

    (fault,) = [f for f in FAULTS if f.name == name]
    res = run_fault(fault, tmp_path / name, seconds=35.0, say=lambda m: None)
    assert res["ok"], res
    assert res["interventions"] == 0
    if name == "forged":
        assert "forged messages arriving: 0, forged tokens: none seen" in res["observed"]
    else:
        assert res["help_requests"] and res["help_requests"][0]["jpeg_bytes"] > 0
        assert "resumed from the base station" in res["observed"]
