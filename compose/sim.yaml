# The embedded default and the main job: a simulated vineyard driven on cameras alone. The
# simulator in lockstep (cameras, GNSS, base), perception (the path network on the active
# cameras), the planner (lane state machine + BEV controller), a recorder. The launch ends when
# the planner is done with the lane sequence, or the simulator at NAV_MAX_S sim seconds.
#   vinenav demo                                          (crt, every lane, 320x240 cameras)
#   vinenav navigate --vineyard vg3 --lanes 1-3 --trials 2    (one launch per trial)
# (or: NAV_OUT=runs/sim VINEYARD=crt NAV_LANES=1-3 vinenav up compose/sim.yaml --abort-on-exit)
# Front camera frames are recorded one per NAV_FRAME_EVERY_S seconds (for the report), everything
# the navigation used in full. NAV_LOG_DATA=WARNING quiets perception's and the recorder's logs.
# NAV_FIELD_NAME: the planner drives on another map in the vineyard folder (navigate --field).
# PERCEPTION_WEIGHTS: the weights perception runs (navigate/demo --weights; default: the packaged ones).
services:
  prepare:
    command: vinenav sim make-vineyard ${VINEYARD:-crt} -o ${NAV_OUT:-runs/sim}/vineyard
  sim:
    command: vinenav sim run --vineyard ${NAV_OUT:-runs/sim}/vineyard/spec.yaml --mode lockstep --size ${NAV_SIZE:-640x480} --start-lane ${NAV_START_LANE:-1} --seed ${NAV_SEED:-1} --duration ${NAV_MAX_S:-1500}
    restart: on-failure:3
    depends_on:
      prepare: {condition: service_completed_successfully}
  recorder:
    command: vinenav record -o ${NAV_OUT:-runs/sim}/run.mcap gps/* sim/* nav/state cmd_vel path/* odom clock cams/front/rgbd --every cams/*/rgbd=${NAV_FRAME_EVERY_S:-5}
    environment:
      VINENAV_LOG: ${NAV_LOG_DATA:-INFO}
    depends_on:
      sim: {condition: service_healthy}
  perception:
    command: vinenav perception --backend ${PERCEPTION_BACKEND:-int8}
    environment:
      VINENAV_WEIGHTS: ${PERCEPTION_WEIGHTS:-}
      VINENAV_CLOCK: sim
      VINENAV_LOG: ${NAV_LOG_DATA:-INFO}
    depends_on:
      sim: {condition: service_healthy}
  planner:
    command: vinenav planner --field ${NAV_OUT:-runs/sim}/vineyard/${NAV_FIELD_NAME:-field.geojson} --lanes ${NAV_LANES:-all} --skip ${NAV_SKIP:-0} --exit-when-done --params ${NAV_PARAMS:-compose/params/navigation.yaml}
    environment:
      VINENAV_CLOCK: sim
    depends_on:
      perception: {condition: service_healthy}
      recorder: {condition: service_healthy}
