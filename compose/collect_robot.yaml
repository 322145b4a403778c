# Data collection on the robot: the RTK waypoint navigator with heading excursions, and a
# recorder of the front RGB-D, both receivers, odometry and the base. The drivers (camera,
# gnss, base_driver) run from compose/robot.yaml on the same Zenoh network.
#   vinenav collect --robot --field FIELD.geojson --lanes 1-3 -o run.mcap
x-beside: robot.yaml  # its producers (vinenav topics --graph)
services:
  recorder:
    command: vinenav record -o ${COLLECT_MCAP:-runs/collect/run.mcap} ${COLLECT_RECORD_CAMS:-cams/front/rgbd} gps/* odom base/status nav/state cmd_vel estop
  rtk_nav:
    command: vinenav rtk-nav --field ${COLLECT_FIELD:?the field map, FIELD.geojson} --lanes ${COLLECT_LANES:-L1,L2,L3} --cameras ${COLLECT_CAMERAS:-front} --exit-when-done --excursion-every-m ${EXCURSION_EVERY_M:-30} --excursion-deg ${EXCURSION_DEG:-30} --excursion-s ${EXCURSION_S:-10} --seed ${COLLECT_SEED:-0}
    environment:
      VINENAV_CLOCK: monotonic
    depends_on:
      recorder: {condition: service_healthy}
