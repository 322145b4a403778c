# The robot's gateway to a base station, beside compose/robot.yaml on the Husky's computer:
# a Zenoh router on the local hub endpoint and on tls/0.0.0.0:7448, mutual TLS, access control
# by certificate (only the robot's services and the "planner" identity may command the base;
# "basestation" watches and may send estop; anything else is refused). Start it first.
#   vinenav certs -o certs --robot-host 10.0.0.2          (once, on a trusted computer)
#   SECURE_DIR=certs vinenav up compose/gateway.yaml
services:
  gateway:
    command: vinenav gateway --profile ${SECURE_DIR:-certs}/robot.json5
    restart: always
