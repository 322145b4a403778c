"""The navigation parameter set: one YAML file, every value with its unit, a bad one named."""

import re
from dataclasses import replace
from pathlib import Path

import pytest

from vinenav.autonomy.navigator import NavParams
from vinenav.autonomy.params import ParamsError, load_params, params_table, params_yaml, unit_of

ROOT = Path(__file__).resolve().parents[1]


def test_the_printed_file_loads_back_as_the_defaults(tmp_path):
    f = tmp_path / "nav.yaml"
    f.write_text(params_yaml())
    assert load_params(f) == NavParams()


def test_a_partial_file_changes_only_what_it_names(tmp_path):
    f = tmp_path / "nav.yaml"
    f.write_text("turn_rate_radps: 0.3\nsupervisor:\n  centred_offset_m: 0.2\ncontrol:\n  v_max_mps: 0.6\n")
    p = load_params(f)
    d = NavParams()
    assert p == replace(d, turn_rate_radps=0.3, supervisor=replace(d.supervisor, centred_offset_m=0.2),
                        control=replace(d.control, v_max_mps=0.6))
    assert isinstance(p.supervisor.support_release_ticks, int)


@pytest.mark.parametrize("text, says", [
    ("supervisor:\n  centred_offset: 0.2\n", "supervisor.centred_offset: no such parameter"),
    ("control:\n  v_max_mps: fast\n", "control.v_max_mps: 'fast' is not a float"),
    ("supervisor:\n  support_release_ticks: 1.5\n", "supervisor.support_release_ticks: 1.5 is not a int"),
    ("control: 3\n", "control: expected a mapping"),
    ("gate:\n  base_m: .nan\n", "gate.base_m: nan is not a finite number"),
    ("turn_rate: [\n", "not YAML"),
])
def test_a_bad_file_fails_naming_the_field(tmp_path, text, says):
    f = tmp_path / "nav.yaml"
    f.write_text(text)
    with pytest.raises(ParamsError, match=re.escape(says)):
        load_params(f)


def test_units_come_from_the_names():
    assert [unit_of(n) for n in ("v_max_mps", "accel_mps2", "omega_max_radps", "end_radius_m", "slow_after_s",
                                 "turn_tol_deg", "curvature_gain")] == ["m/s", "m/s^2", "rad/s", "m", "s", "deg", "-"]


def test_the_table_in_docs_is_the_code_s():
    doc = (ROOT / "docs" / "control.md").read_text()
    table = re.search(r"<!-- params-table -->\n(.*?)\n<!-- /params-table -->", doc, re.S).group(1)
    assert table == params_table()
    assert "| `supervisor.centred_offset_m` | 0.25 | m |" in table


def test_the_committed_navigation_file_is_the_code_s_and_every_compose_planner_takes_it():
    """compose/params/navigation.yaml is the whole parameter set at the code's defaults
    (regenerate it with ``vinenav planner --print-params > compose/params/navigation.yaml``),
    and every compose file that runs the lane state machine passes it."""
    from vinenav.autonomy.navigator import NavParams

    committed = ROOT / "compose" / "params" / "navigation.yaml"
    assert committed.read_text() == params_yaml()
    assert load_params(committed) == NavParams()
    for f in sorted((ROOT / "compose").glob("*.yaml")):
        for line in f.read_text().splitlines():
            if "vinenav planner --field" in line:
                assert "--params ${NAV_PARAMS:-compose/params/navigation.yaml}" in line, f.name
