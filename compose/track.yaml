# Camera-only lane tracking in the simulated vineyard: the front camera -> perception (path
# network) -> planner (BEV controller) -> cmd_vel, lockstep, recorded. One lane, start to end.
#   vinenav up compose/track.yaml --abort-on-exit      (VINEYARD=vg3 TRACK_LANE=2 TRACK_OUT=runs/track)
services:
  prepare:
    command: vinenav sim make-vineyard ${VINEYARD:-crt} -o ${TRACK_OUT:-runs/track}/vineyard
  sim:
    command: vinenav sim run --vineyard ${TRACK_OUT:-runs/track}/vineyard/spec.yaml --mode lockstep --start-lane ${TRACK_LANE:-1} --duration ${TRACK_SECONDS:-170}
    restart: on-failure:3
    depends_on:
      prepare: {condition: service_completed_successfully}
  recorder:
    command: vinenav record -o ${TRACK_OUT:-runs/track}/run.mcap gps/* sim/* nav/state cmd_vel path/* odom clock
    depends_on:
      sim: {condition: service_healthy}
  perception:
    command: vinenav perception --backend ${PERCEPTION_BACKEND:-int8}
    environment:
      VINENAV_WEIGHTS: ${PERCEPTION_WEIGHTS:-}
      VINENAV_CLOCK: sim
    depends_on:
      sim: {condition: service_healthy}
  planner:
    command: vinenav planner --offset ${TRACK_OFFSET_M:-0}
    environment:
      VINENAV_CLOCK: sim
    depends_on:
      perception: {condition: service_healthy}
      recorder: {condition: service_healthy}
