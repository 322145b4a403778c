# The fault suite's stack (vinenav faults): the simulated vineyard in real time, perception and
# the planner restarted by the launcher when they die, the planner keeping where the sequence
# stands, and a recorder. FAULT_SIM, FAULT_PERCEPTION and FAULT_PLANNER carry the injected faults.
#   vinenav faults            (or: FAULT_OUT=runs/faults/x vinenav up compose/faults.yaml)
services:
  prepare:
    command: vinenav sim make-vineyard ${VINEYARD:-crt} -o ${FAULT_OUT:-runs/faults/run}/vineyard
  sim:
    command: vinenav sim run --vineyard ${FAULT_OUT:-runs/faults/run}/vineyard/spec.yaml --mode realtime --size ${FAULT_SIZE:-320x240} --start-lane 1 --duration ${FAULT_SECONDS:-60} ${FAULT_SIM:-}
    environment:
      VINENAV_CLOCK: monotonic
    depends_on:
      prepare: {condition: service_completed_successfully}
  recorder:
    command: vinenav record -o ${FAULT_OUT:-runs/faults/run}/run.mcap sim/* nav/state cmd_vel estop basestation/heartbeat gps/* odom clock
    environment:
      VINENAV_CLOCK: monotonic
      VINENAV_LOG: WARNING
    depends_on:
      sim: {condition: service_healthy}
  perception:
    command: vinenav perception --backend ${PERCEPTION_BACKEND:-int8} ${FAULT_PERCEPTION:-}
    environment:
      VINENAV_WEIGHTS: ${PERCEPTION_WEIGHTS:-}
      VINENAV_CLOCK: sim
      VINENAV_LOG: WARNING
    restart: always
    depends_on:
      sim: {condition: service_healthy}
  planner:
    command: vinenav planner --field ${FAULT_OUT:-runs/faults/run}/vineyard/field.geojson --lanes 1-2 --require perception --state-file ${FAULT_OUT:-runs/faults/run}/planner-state.json --params ${NAV_PARAMS:-compose/params/navigation.yaml} ${FAULT_PLANNER:-}
    environment:
      VINENAV_CLOCK: sim
    restart: always
    depends_on:
      perception: {condition: service_healthy}
