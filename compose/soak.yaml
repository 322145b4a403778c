# The soak (vinenav soak): the simulator in real time with all four cameras rendered at 15 Hz,
# perception, the planner driving the lane sequence, and a recorder of everything, four camera
# streams included.
#   vinenav soak --minutes 10         (or: SOAK_OUT=runs/soak vinenav up compose/soak.yaml)
services:
  prepare:
    command: vinenav sim make-vineyard ${VINEYARD:-crt} -o ${SOAK_OUT:-runs/soak}/vineyard
  sim:
    command: vinenav sim run --vineyard ${SOAK_OUT:-runs/soak}/vineyard/spec.yaml --mode realtime --size ${SOAK_SIZE:-320x240} --duration ${SOAK_SECONDS:-630} --always-render front,back,left,right
    environment:
      VINENAV_CLOCK: monotonic
      VINENAV_NICE: "5"  # the cameras' stand-in: on the robot they take none of its cores, here no more than perception
    depends_on:
      prepare: {condition: service_completed_successfully}
  recorder:
    command: vinenav record -o ${SOAK_OUT:-runs/soak}/run.mcap
    environment:
      VINENAV_CLOCK: monotonic
      VINENAV_NICE: "10"  # recording yields to the control path
    depends_on:
      sim: {condition: service_healthy}
  perception:
    command: vinenav perception --backend ${PERCEPTION_BACKEND:-int8}
    environment:
      VINENAV_WEIGHTS: ${PERCEPTION_WEIGHTS:-}
      VINENAV_CLOCK: sim
      VINENAV_LOG: WARNING
      VINENAV_NICE: "5"  # a starved perception slows the robot; a starved planner would not stop it in time
    depends_on:
      sim: {condition: service_healthy}
  planner:
    command: vinenav planner --field ${SOAK_OUT:-runs/soak}/vineyard/field.geojson --lanes all --require perception --params ${NAV_PARAMS:-compose/params/navigation.yaml}
    environment:
      VINENAV_CLOCK: sim
    depends_on:
      perception: {condition: service_healthy}
