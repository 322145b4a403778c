# One autonomous trial through the simulated vineyard on cameras alone: the simulator in
# lockstep, perception (path network on the active cameras), the planner (lane state machine +
# BEV controller), a recorder. The planner exits when the lane sequence is done.
#   vinenav navigate --vineyard crt --lanes 1-4 --trials 4 -o runs/navigate
# (or: NAV_OUT=runs/nav VINEYARD=crt NAV_LANES=1-4 vinenav up compose/navigate.yaml --abort-on-exit)
services:
  prepare:
    command: vinenav sim make-vineyard ${VINEYARD:-crt} -o ${NAV_OUT:-runs/nav}/vineyard
  sim:
    command: vinenav sim run --vineyard ${NAV_OUT:-runs/nav}/vineyard/spec.yaml --mode lockstep --size ${NAV_SIZE:-640x480} --start-lane ${NAV_START_LANE:-1} --seed ${NAV_SEED:-1} --duration ${NAV_MAX_S:-1500}
    restart: on-failure:3
    depends_on:
      prepare: {condition: service_completed_successfully}
  recorder:
    command: vinenav record -o ${NAV_OUT:-runs/nav}/run.mcap gps/* sim/* nav/state cmd_vel path/* odom clock
    depends_on:
      sim: {condition: service_healthy}
  perception:
    command: vinenav perception --backend ${PERCEPTION_BACKEND:-onnx}
    environment:
      VINENAV_CLOCK: sim
    depends_on:
      sim: {condition: service_healthy}
  planner:
    command: vinenav planner --field ${NAV_OUT:-runs/nav}/vineyard/field.geojson --lanes ${NAV_LANES:-1-4} --skip ${NAV_SKIP:-0} --exit-when-done
    environment:
      VINENAV_CLOCK: sim
    depends_on:
      perception: {condition: service_healthy}
      recorder: {condition: service_healthy}
