# The robot's gateway to a base station, beside compose/robot.yaml on the Husky's computer:
# a Zenoh router on its own loopback endpoint (tcp/127.0.0.1:7449, VINENAV_ZENOH_GATEWAY: every
# robot service connects to it in the background) and on tls/0.0.0.0:7448, mutual TLS, access
# control by certificate (only the robot's services and the "planner" identity may command the
# base; "basestation" watches and may send estop and its heartbeat; anything else is refused).
# Start it before the stack or after it: the services find it either way.
#   vinenav certs -o certs --robot-host 10.0.0.2          (once, on a trusted computer)
#   SECURE_DIR=certs vinenav up compose/gateway.yaml
services:
  gateway:
    command: vinenav gateway --profile ${SECURE_DIR:-certs}/robot.json5
    restart: always
