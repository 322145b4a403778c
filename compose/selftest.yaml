# Smallest useful stack: a synthetic camera and a listener that reports its rate.
# Proves the launcher, liveliness and the bus on one machine:
#   vinenav up compose/selftest.yaml
services:
  camera:
    command: vinenav camera --source testpattern --cams front --rate 15 --size 160x120
    restart: always
  listener:
    command: vinenav listen cams/front/rgbd
    restart: on-failure
    depends_on:
      camera:
        condition: service_healthy
