# Replays a recording in place of the live sources; downstream services cannot tell.
#   RECORDING=runs/drive.mcap vinenav up compose/replay.yaml
services:
  replay:
    command: vinenav replay ${RECORDING:-recording.mcap} --speed ${SPEED:-1}
    restart: "no"
