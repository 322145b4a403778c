# Four synthetic RGB-D cameras at 15 Hz, recorded to MCAP while a listener reports rates.
#   vinenav up compose/demo.yaml --abort-on-exit
services:
  camera:
    command: vinenav camera --source testpattern --cams front,back,left,right --rate 15
    restart: always
  recorder:
    command: vinenav record -o ${DEMO_OUT:-runs/demo.mcap} --duration ${DEMO_SECONDS:-10} cams/*/rgbd
    depends_on:
      camera:
        condition: service_healthy
  listener:
    command: vinenav listen cams/*/rgbd --duration ${DEMO_SECONDS:-10}
    depends_on:
      camera:
        condition: service_healthy
