from pathlib import Path

import pytest

from vinenav.launcher.compose import ComposeError, interpolate, load_compose, parse_compose

COMPOSE = Path(__file__).resolve().parents[1] / "compose"


@pytest.mark.parametrize("path", sorted(COMPOSE.glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_compose_file_is_valid(path):
    required = {"COLLECT_FIELD": "field.geojson", "FIELD": "field.geojson",  # ${VAR:?...}: no default on purpose
                "CAM_SERIALS": "front=1,back=2,left=3,right=4"}
    c = load_compose(path, env=required)
    assert c.services
    for spec in c.services.values():
        assert spec.command[0] == "vinenav"
        # every command parses with the real CLI (catches a renamed or missing option)
        from vinenav.cli import build_parser

        build_parser().parse_args(spec.command[1:])


def test_required_variable_names_itself():
    with pytest.raises(ComposeError, match="COLLECT_FIELD is not set: the field map"):
        load_compose(COMPOSE / "collect_robot.yaml", env={})


def test_full_docker_compose_syntax():
    c = parse_compose("""
x-common: &common
  restart: on-failure:3
services:
  base:
    image: vinenav:latest
    devices: ["/dev/ttyUSB0:/dev/ttyUSB0"]
    command: ["vinenav", "camera", "--rate", 15]
    environment:
      - VINENAV_LOG=DEBUG
      - EMPTY
    <<: *common
  planner:
    command: vinenav listen cmd_vel
    environment: {GAIN: 0.5, ENABLED: true}
    depends_on: [base]
""", env={})
    assert c.services["base"].command == ["vinenav", "camera", "--rate", "15"]
    assert c.services["base"].restart_policy == ("on-failure", 3)
    assert c.services["base"].environment["VINENAV_LOG"] == "DEBUG"
    assert c.services["planner"].environment == {"GAIN": "0.5", "ENABLED": "true"}
    assert c.services["planner"].depends_on["base"].condition == "service_started"
    assert c.start_order() == ["base", "planner"]


@pytest.mark.parametrize("text, message", [
    ("services:\n  cam:\n    command: vinenav camera\n    restrat: always\n", "service 'cam', field 'restrat': unknown field"),
    ("services:\n  cam:\n    command: vinenav camera\n    restart: sometimes\n", "service 'cam', field 'restart': 'sometimes' is not one of"),
    ("services:\n  cam:\n    restart: always\n", "service 'cam', field 'command': required field is missing"),
    ("services:\n  cam:\n    command: ''\n", "service 'cam', field 'command': must be a non-empty"),
    ("services:\n  cam:\n    command: x\n    depends_on: [gps]\n", "service 'cam': depends_on names unknown service 'gps'"),
    ("services:\n  a:\n    command: x\n    depends_on: [b]\n  b:\n    command: y\n    depends_on: [a]\n", "depends_on cycle: a -> b -> a"),
    ("services:\n  a:\n    command: x\n    depends_on:\n      b: {condition: service_ready}\n  b:\n    command: y\n",
     "service 'a', field 'depends_on.b.condition'"),
    ("services:\n  a:\n    command: x\n    environment: 5\n", "service 'a', field 'environment': must be a mapping"),
    ("services: {}\n", "no services"),
    ("servces:\n  a: {command: x}\n", "field 'servces': unknown field"),
    ("services:\n  a: [\n", "not valid YAML"),
    ("- a\n- b\n", "expected a mapping"),
])
def test_compose_errors_name_service_and_field(text, message):
    with pytest.raises(ComposeError) as err:
        parse_compose(text, "robot.yaml", env={})
    assert str(err.value).startswith("robot.yaml: ")
    assert message in str(err.value)


def test_variable_interpolation():
    env = {"OUT": "runs/a.mcap", "EMPTY": ""}
    assert interpolate("-o ${OUT} ${MISSING:-x} ${EMPTY:-d} $OUT $$HOME", env) == "-o runs/a.mcap x d runs/a.mcap $HOME"
    c = parse_compose("services:\n  r:\n    command: vinenav record -o ${OUT}\n", env=env)
    assert c.services["r"].command == ["vinenav", "record", "-o", "runs/a.mcap"]


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ComposeError, match="no such compose file"):
        load_compose(tmp_path / "nope.yaml")


@pytest.mark.parametrize("path", sorted(COMPOSE.glob("*.yaml")), ids=lambda p: p.name)
def test_every_input_in_every_compose_file_has_a_producer(path):
    from vinenav.launcher.graph import compose_graph

    g = compose_graph(path)
    assert not g.missing, f"{path.name}: inputs no service produces: {g.missing}"


def test_the_graph_names_who_feeds_whom_and_what_is_missing(tmp_path):
    from vinenav.launcher.graph import compose_graph

    sim = compose_graph(COMPOSE / "sim.yaml")
    assert ("perception", "planner", "path/*") in sim.edges and ("planner", "sim", "cmd_vel") in sim.edges
    assert ("sim", "perception", "clock") in sim.edges  # VINENAV_CLOCK: sim takes the simulator's clock
    # the same stack without perception: the planner's paths come from nobody
    text = (COMPOSE / "sim.yaml").read_text()
    cut = text[:text.index("  perception:")] + text[text.index("  planner:"):]
    cut = cut.replace("      perception: {condition: service_healthy}\n", "")
    (tmp_path / "cut.yaml").write_text(cut)
    g = compose_graph(tmp_path / "cut.yaml")
    assert ("planner", "path/*") in g.missing


def test_a_trial_launch_sets_only_what_the_compose_files_read():
    from vinenav.launcher.run import SimLaunch

    env = SimLaunch("crt", Path("runs/x"), (320, 240), (2, 6), 3, 900.0, "w.pt", skip=1, field_name="f.geojson",
                    log_data="WARNING").env()
    assert env["NAV_LANES"] == "2-6" and env["NAV_LANE_IDS"] == "L2,L4,L6" and env["NAV_SIZE"] == "320x240"
    assert env["NAV_MAX_S"] == "900" and env["NAV_START_LANE"] == "2" and env["NAV_SKIP"] == "1"
    read = (COMPOSE / "sim.yaml").read_text() + (COMPOSE / "rtk.yaml").read_text()
    assert [k for k in env if "${" + k not in read] == []


def test_profiles_run_only_when_active_and_their_variables_are_not_read():
    text = """
services:
  always:
    command: vinenav listen odom
  emulator:
    command: vinenav husky-emulator --link ${NEEDED:?only the emulated profile needs it}
    profiles: [emulated]
"""
    c = parse_compose(text, env={})
    assert list(c.services) == ["always"]  # and NEEDED was not asked for
    c = parse_compose(text, env={"COMPOSE_PROFILES": "emulated", "NEEDED": "/tmp/h"})
    assert list(c.services) == ["always", "emulator"] and c.services["emulator"].command[-1] == "/tmp/h"
    assert list(parse_compose(text, env={"NEEDED": "x"}, profiles=["emulated"]).services) == ["always", "emulator"]
    with pytest.raises(ComposeError, match="NEEDED"):
        parse_compose(text, env={"COMPOSE_PROFILES": "emulated"})


def test_an_env_file_is_read_as_docker_compose_reads_it(tmp_path):
    from vinenav.launcher.compose import read_env_file

    f = tmp_path / "x.env"
    f.write_text("# a comment\n\nCAMERA=testpattern\nFIELD = 'runs/f.geojson'\n")
    assert read_env_file(f) == {"CAMERA": "testpattern", "FIELD": "runs/f.geojson"}
    f.write_text("CAMERA testpattern\n")
    with pytest.raises(ComposeError, match="x.env:1: expected NAME=value"):
        read_env_file(f)


def test_the_robot_file_runs_without_hardware_in_its_emulated_profile():
    """compose/robot.yaml with compose/emulated.env: the emulator and the field map join the
    robot's services, the camera is the test pattern, the receivers play their logs, and the
    planner drives on perception and the camera with a state file."""
    from vinenav.launcher.compose import load_compose, read_env_file

    env = read_env_file(COMPOSE / "emulated.env")
    c = load_compose(COMPOSE / "robot.yaml", env=env)
    assert {"husky_emulator", "field", "base_driver", "gnss", "camera", "perception", "planner"} <= set(c.services)
    assert c.services["camera"].command[:4] == ["vinenav", "camera", "--source", "testpattern"]
    assert "file:tests/data/gnss/novatel-ascii-logs.txt@40" in c.services["gnss"].command
    for log in ("novatel-ascii-logs.txt", "gpsd-nmea-rtk.log"):
        assert (COMPOSE.parent / "tests" / "data" / "gnss" / log).is_file()
    planner = c.services["planner"].command
    assert planner[planner.index("--require") + 1] == "perception,camera" and "--state-file" in planner
    hardware = load_compose(COMPOSE / "robot.yaml", env={"CAM_SERIALS": "front=1", "FIELD": "f.geojson"})
    assert "husky_emulator" not in hardware.services and "realsense" in hardware.services["camera"].command
