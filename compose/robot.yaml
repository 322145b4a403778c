# On the Husky's computer: the drivers, perception and the planner. Device names come from the
# udev rules of docs/hardware.md (/dev/husky, /dev/novatel, /dev/duro); camera serials and the
# field map from the environment:
#   CAM_SERIALS=front=123622270001,back=123622270002,left=123622270003,right=123622270004 \
#   FIELD=fields/crt.geojson LANES=1-4 vinenav up compose/robot.yaml
# PERCEPTION_WEIGHTS=adapted.pt runs other weights than the packaged ones (vinenav train).
# Nothing here talks to a simulator; the base stops by itself (driver watchdog, MCU timeout)
# when the planner or the link dies. The planner stops the base when perception or the camera
# dies and picks its sequence up where it stood when it is restarted (STATE_FILE).
#
# No hardware (a laptop, a CI machine): the same services on a Husky emulator (a pty), the
# camera's test pattern and the receivers' logs played in a loop, a field map made for crt:
#   vinenav up compose/robot.yaml --env-file compose/emulated.env
# The robot then stands and says why (no path on a test pattern); everything else runs as on
# the robot: status, listen, record, the base station, the e-stop.
services:
  husky_emulator:  # no hardware: a Husky MCU on a pseudo-terminal at HUSKY_PORT
    command: vinenav husky-emulator --link ${HUSKY_PORT:-/dev/husky}
    profiles: [emulated]
  field:  # no hardware: a field map to plan on
    command: vinenav sim make-vineyard ${VINEYARD:-crt} -o ${EMULATED_OUT:-runs/emulated}/vineyard
    profiles: [emulated]
  base_driver:
    command: vinenav base-driver --port ${HUSKY_PORT:-/dev/husky} --baud 115200
    environment:
      VINENAV_CLOCK: monotonic
    restart: always
  gnss:
    command: vinenav gnss --rtk ${NOVATEL:-/dev/novatel@115200} --dgps ${DURO:-/dev/duro@115200}
    environment:
      VINENAV_CLOCK: monotonic
    restart: always
  camera:
    command: vinenav camera --source ${CAMERA:-realsense} --serials=${CAM_SERIALS:-} --rate ${CAM_RATE:-15} --size ${CAM_SIZE:-640x480}
    environment:
      VINENAV_CLOCK: monotonic
    restart: always
  perception:
    command: vinenav perception --backend ${PERCEPTION_BACKEND:-int8}
    environment:
      VINENAV_WEIGHTS: ${PERCEPTION_WEIGHTS:-}
      VINENAV_CLOCK: monotonic
      VINENAV_NICE: "5"  # on a busy computer the planner and the base driver come first
    restart: always
    depends_on:
      camera: {condition: service_healthy}
  planner:
    command: vinenav planner --field ${FIELD:?FIELD=the field map, FIELD.geojson} --lanes ${LANES:-all} --skip ${SKIP:-0} --require perception,camera --state-file ${STATE_FILE:-runs/robot/planner-state.json} --params ${NAV_PARAMS:-compose/params/navigation.yaml}
    environment:
      VINENAV_CLOCK: monotonic
    restart: always
    depends_on:
      perception: {condition: service_healthy}
      base_driver: {condition: service_healthy}
      gnss: {condition: service_healthy}
  recorder:
    command: vinenav record -o ${RUN_MCAP:-runs/robot/run.mcap} gps/* odom base/status nav/state cmd_vel path/* estop cams/front/rgbd --every cams/*/rgbd=${FRAME_EVERY_S:-1}
    environment:
      VINENAV_NICE: "10"  # recording yields to everything that drives
    restart: on-failure:3
