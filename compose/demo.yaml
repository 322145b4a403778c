# The demo: a simulated vineyard driven lane by lane by the RTK waypoint navigator (the paper's
# RTK reference trial), lockstep, recorded to MCAP. Perception and the planner join later.
#   vinenav demo            (or: DEMO_OUT=runs/demo VINEYARD=crt vinenav up compose/demo.yaml --abort-on-exit)
services:
  prepare:
    command: vinenav sim make-vineyard ${VINEYARD:-crt} -o ${DEMO_OUT:-runs/demo}/vineyard
  sim:
    command: vinenav sim run --vineyard ${DEMO_OUT:-runs/demo}/vineyard/spec.yaml --mode lockstep
    restart: on-failure:3
    depends_on:
      prepare: {condition: service_completed_successfully}
  recorder:
    command: vinenav record -o ${DEMO_OUT:-runs/demo}/run.mcap gps/* sim/* nav/state cmd_vel odom clock base/status
    depends_on:
      sim: {condition: service_healthy}
  rtk_nav:
    command: vinenav rtk-nav --field ${DEMO_OUT:-runs/demo}/vineyard/field.geojson --lanes ${DEMO_LANES:-all} --cameras ${DEMO_CAMERAS:-none} --exit-when-done
    environment:
      VINENAV_CLOCK: sim
    depends_on:
      recorder: {condition: service_healthy}
