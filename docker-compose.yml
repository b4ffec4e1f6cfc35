# The stack as containers: a Zenoh router plus one container per service, each running the
# same `eis service NAME` command as `eis up` does locally (the list is
# services.bus.schema.SERVICES; tests/test_compose.py checks they agree).
#   docker compose --profile sim up      # with the PyBullet robot
#   docker compose --profile real up     # with a real robot's ROS 2 drivers (rmw_zenoh)
name: eis

x-eis: &eis
  build: .
  image: eis-testbed:0.1.0
  restart: on-failure
  depends_on: [zenohd]
  environment:
    EIS_CONNECT: tcp/zenohd:7447
  volumes:
    - recordings:/app/recordings

services:
  zenohd:
    image: eclipse/zenoh:1.10.2
    command: ["--listen", "tcp/[::]:7447"]
    ports: ["7447:7447"]
    restart: on-failure

  recorder:
    <<: *eis
    labels: { eis.service: recorder }
    command: ["service", "recorder", "--connect", "tcp/zenohd:7447",
              "-o", "/app/recordings/compose/recording.mcap"]

  robot_io-sim:
    <<: *eis
    profiles: [sim]
    labels: { eis.service: robot_io }
    command: ["service", "robot_io", "--connect", "tcp/zenohd:7447",
              "--backend", "pybullet", "--scenario", "${EIS_SCENARIO:-paper_fig10}",
              "--clock", "realtime"]

  robot_io-real:
    <<: *eis
    profiles: [real]
    labels: { eis.service: robot_io }
    command: ["service", "robot_io", "--connect", "tcp/zenohd:7447",
              "--backend", "ros2", "--scenario", "${EIS_SCENARIO:-paper_fig10}",
              "--clock", "realtime"]

  mapper:
    <<: *eis
    labels: { eis.service: mapper }
    command: ["service", "mapper", "--connect", "tcp/zenohd:7447",
              "--scenario", "${EIS_SCENARIO:-paper_fig10}"]

  perception:
    <<: *eis
    labels: { eis.service: perception }
    command: ["service", "perception", "--connect", "tcp/zenohd:7447",
              "--scenario", "${EIS_SCENARIO:-paper_fig10}"]

  planner:
    <<: *eis
    labels: { eis.service: planner }
    command: ["service", "planner", "--connect", "tcp/zenohd:7447",
              "--scenario", "${EIS_SCENARIO:-paper_fig10}", "--loss", "${EIS_LOSS:-none}",
              "--clock", "realtime"]

volumes:
  recordings:
