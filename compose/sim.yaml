# The embedded default: a simulated vineyard, the RTK waypoint navigator driving it, and
# perception finding the lane in the front camera (path/front; the camera-based planner joins later).
#   vinenav up compose/sim.yaml            (VINEYARD=vg3, SIM_MODE=realtime to change)
# The field map comes from `vinenav sim make-vineyard ${VINEYARD} -o runs/vineyards/${VINEYARD}`.
services:
  prepare:
    command: vinenav sim make-vineyard ${VINEYARD:-crt} -o runs/vineyards/${VINEYARD:-crt}
  sim:
    command: vinenav sim run --vineyard ${VINEYARD:-crt} --mode ${SIM_MODE:-lockstep} --size ${SIM_SIZE:-640x480}
    environment:
      VINENAV_CLOCK: monotonic
    restart: on-failure:3
    depends_on:
      prepare:
        condition: service_completed_successfully
  rtk_nav:
    command: vinenav rtk-nav --field runs/vineyards/${VINEYARD:-crt}/field.geojson
    environment:
      VINENAV_CLOCK: sim
    restart: on-failure:3
    depends_on:
      sim:
        condition: service_healthy
  perception:
    command: vinenav perception --backend ${PERCEPTION_BACKEND:-onnx}
    environment:
      VINENAV_CLOCK: sim
    restart: on-failure:3
    depends_on:
      sim:
        condition: service_healthy
