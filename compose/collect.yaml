# Data collection for automatic annotation (the paper's one RTK drive per field), in the
# simulated vineyard: RTK waypoint navigation with heading excursions down the chosen lanes,
# lockstep, front RGB-D + gps/rtk + everything else recorded to MCAP.
#   vinenav collect --vineyard crt --lanes 1-3 -o runs/collect/run.mcap
# (or: COLLECT_MCAP=... COLLECT_DIR=... VINEYARD=crt COLLECT_LANES=L1,L2,L3 vinenav up compose/collect.yaml --abort-on-exit)
# On the robot: compose/collect_robot.yaml, beside the drivers of compose/robot.yaml.
services:
  prepare:
    command: vinenav sim make-vineyard ${VINEYARD:-crt} -o ${COLLECT_DIR:-runs/collect}/vineyard
  sim:
    command: vinenav sim run --vineyard ${COLLECT_DIR:-runs/collect}/vineyard/spec.yaml --mode lockstep --size ${COLLECT_SIZE:-640x480} --start-lane ${COLLECT_START_LANE:-1}
    restart: on-failure:3
    depends_on:
      prepare: {condition: service_completed_successfully}
  recorder:
    command: vinenav record -o ${COLLECT_MCAP:-runs/collect/run.mcap} ${COLLECT_RECORD_CAMS:-cams/front/rgbd} gps/* odom base/status nav/state cmd_vel clock sim/*
    depends_on:
      sim: {condition: service_healthy}
  rtk_nav:
    command: vinenav rtk-nav --field ${COLLECT_DIR:-runs/collect}/vineyard/field.geojson --lanes ${COLLECT_LANES:-L1,L2,L3} --cameras ${COLLECT_CAMERAS:-front} --exit-when-done --excursion-every-m ${EXCURSION_EVERY_M:-30} --excursion-deg ${EXCURSION_DEG:-30} --excursion-s ${EXCURSION_S:-10} --seed ${COLLECT_SEED:-0}
    environment:
      VINENAV_CLOCK: sim
    depends_on:
      recorder: {condition: service_healthy}
