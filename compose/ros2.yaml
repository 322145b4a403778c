# Beside a ROS 2 robot (a Husky on Clearpath's ROS 2 stack, its RealSense and GNSS drivers):
# the robot runs zenoh-bridge-ros2dds, which puts its ROS 2 topics on Zenoh keys (the topic name
# without its leading slash, CDR payloads); the vinenav ros2 gateway carries them to and from
# the registry's topics. Perception and the planner run as on our own drivers. See
# docs/hardware.md. Keys follow the robot's namespace (ROBOT_NS, e.g. a200_0000):
#   FIELD=fields/crt.geojson ROBOT_NS=a200_0000 vinenav --connect tcp/ROBOT_IP:7447 up compose/ros2.yaml
services:
  ros2:
    command: >-
      vinenav ros2 --cmd-vel ${ROBOT_NS:-a200_0000}/cmd_vel
      --odom ${ROBOT_NS:-a200_0000}/platform/odom
      --fix ${ROBOT_NS:-a200_0000}/sensors/gps_0/fix
      --camera front=${ROBOT_NS:-a200_0000}/sensors/camera_0/color/image,${ROBOT_NS:-a200_0000}/sensors/camera_0/aligned_depth_to_color/image,${ROBOT_NS:-a200_0000}/sensors/camera_0/color/camera_info
    environment:
      VINENAV_CLOCK: monotonic
    restart: always
  perception:
    command: vinenav perception --backend ${PERCEPTION_BACKEND:-int8}
    environment:
      VINENAV_WEIGHTS: ${PERCEPTION_WEIGHTS:-}
      VINENAV_CLOCK: monotonic
    restart: always
  planner:
    command: vinenav planner --field ${FIELD:?FIELD=the field map, FIELD.geojson} --lanes ${LANES:-all} --skip ${SKIP:-0} --params ${NAV_PARAMS:-compose/params/navigation.yaml}
    environment:
      VINENAV_CLOCK: monotonic
    restart: on-failure:3
    depends_on:
      perception: {condition: service_healthy}
