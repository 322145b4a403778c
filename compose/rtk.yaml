# The RTK reference trial (the paper's RTK-GPS row): the same simulated vineyard driven lane by
# lane by the RTK waypoint navigator, lockstep, recorded to MCAP. Evaluated beside the camera
# trials with `vinenav evaluate ... --reference RTK.mcap`.
#   vinenav navigate --rtk --vineyard crt --lanes 1-5
# (or: NAV_OUT=runs/rtk VINEYARD=crt NAV_LANE_IDS=L1,L2 vinenav up compose/rtk.yaml --abort-on-exit)
services:
  prepare:
    command: vinenav sim make-vineyard ${VINEYARD:-crt} -o ${NAV_OUT:-runs/rtk}/vineyard
  sim:
    command: vinenav sim run --vineyard ${NAV_OUT:-runs/rtk}/vineyard/spec.yaml --mode lockstep --size ${NAV_SIZE:-640x480} --start-lane ${NAV_START_LANE:-1} --seed ${NAV_SEED:-1} --duration ${NAV_MAX_S:-1500}
    restart: on-failure:3
    depends_on:
      prepare: {condition: service_completed_successfully}
  recorder:
    command: vinenav record -o ${NAV_OUT:-runs/rtk}/run.mcap gps/* sim/* nav/state cmd_vel odom clock base/status
    depends_on:
      sim: {condition: service_healthy}
  rtk_nav:
    command: vinenav rtk-nav --field ${NAV_OUT:-runs/rtk}/vineyard/field.geojson --lanes ${NAV_LANE_IDS:-all} --cameras none --exit-when-done
    environment:
      VINENAV_CLOCK: sim
    depends_on:
      recorder: {condition: service_healthy}
