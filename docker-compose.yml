# The stack as containers: a Zenoh router plus one container per service, each running the
# same `eis service NAME` command as `eis up` does locally (the list is
# services.bus.schema.SERVICES; tests/test_compose.py checks they agree).
#   eis access secrets                   # once: deploy/secrets/ (random passwords, git-ignored)
#   docker compose --profile sim up      # with the PyBullet robot (EIS_SCENARIO names its
#                                        # world; EIS_MISSION what the services are told,
#                                        # default: paper_fig10 for both)
#   EIS_MISSION=/app/mission/mission.toml docker compose --profile real up
#                                        # with a real robot's ROS 2 drivers (rmw_zenoh), on your
#                                        # mission file in deploy/mission/ (README: On your robot)
#   eis estop on --auth deploy/secrets --connect tcp/127.0.0.1:7447   # the operator, from the host
# zenohd requires a password of every session and enforces the access control generated from
# the topic table (deploy/zenohd.json5 = `eis access config -o deploy/zenohd.json5`; a test
# regenerates and compares it); each service is a client under its own name, its password a
# compose secret. The router is published on the host's loopback only.
name: eis

x-eis: &eis
  build: .
  image: eis-testbed:0.1.0
  restart: on-failure
  depends_on: [zenohd]
  volumes:
    - recordings:/app/recordings
    # the mission (what the robot is told): deploy/mission/mission.toml, its catalog photos
    # and appearance model (`eis mission check` it on the host first)
    - ./deploy/mission:/app/mission:ro

services:
  zenohd:
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/etc/eis/zenohd.json5"]
    ports: ["127.0.0.1:7447:7447"]
    volumes:
      - ./deploy/zenohd.json5:/etc/eis/zenohd.json5:ro
    secrets: [zenoh_credentials]
    restart: on-failure

  recorder:
    <<: *eis
    labels: { eis.service: recorder }
    environment:
      EIS_CONNECT: tcp/zenohd:7447
      EIS_ZENOH_USER: recorder
      EIS_ZENOH_PASSWORD_FILE: /run/secrets/recorder_password
    secrets: [recorder_password]
    command: ["service", "recorder", "--connect", "tcp/zenohd:7447",
              "-o", "/app/recordings/compose/recording.mcap"]

  robot_io-sim:
    <<: *eis
    profiles: [sim]
    labels: { eis.service: robot_io }
    environment:
      EIS_CONNECT: tcp/zenohd:7447
      EIS_ZENOH_USER: robot_io
      EIS_ZENOH_PASSWORD_FILE: /run/secrets/robot_io_password
    secrets: [robot_io_password]
    command: ["service", "robot_io", "--connect", "tcp/zenohd:7447",
              "--backend", "pybullet", "--scenario", "${EIS_SCENARIO:-paper_fig10}",
              "--clock", "realtime"]

  robot_io-real:
    <<: *eis
    profiles: [real]
    labels: { eis.service: robot_io }
    command: ["service", "robot_io", "--connect", "tcp/zenohd:7447",
              "--backend", "ros2", "--clock", "realtime"]
    # the robot's ROS 2 drivers (services/robot_io/ros2_config.py ENV_DOC lists every
    # variable): rmw_zenoh on ROS_DOMAIN_ID=1 (our contract stays on domain 0; same names
    # such as /scan would mix otherwise), or EIS_ROS2_NAMESPACE, or EIS_ROS2_KEY_FORMAT=bridge.
    # The robot's link keeps its own settings and has no credentials: with zenohd requiring
    # them, EIS_ROS2_CONNECT must name the robot's own Zenoh router, not zenohd.
    secrets: [robot_io_password]
    environment:
      EIS_CONNECT: tcp/zenohd:7447
      EIS_ZENOH_USER: robot_io
      EIS_ZENOH_PASSWORD_FILE: /run/secrets/robot_io_password
      EIS_ROS2_CONNECT: ${EIS_ROS2_CONNECT:-tcp/zenohd:7447}
      EIS_ROS2_KEY_FORMAT: ${EIS_ROS2_KEY_FORMAT:-rmw_zenoh}
      EIS_ROS2_DOMAIN: ${EIS_ROS2_DOMAIN:-1}
      EIS_ROS2_NAMESPACE: ${EIS_ROS2_NAMESPACE:-}
      EIS_ROS2_SCAN: ${EIS_ROS2_SCAN:-/scan}
      EIS_ROS2_ODOM: ${EIS_ROS2_ODOM:-/odom}
      EIS_ROS2_TF: ${EIS_ROS2_TF:-/tf}
      EIS_ROS2_IMAGE: ${EIS_ROS2_IMAGE:-/camera/image_raw}
      EIS_ROS2_CAMERA_INFO: ${EIS_ROS2_CAMERA_INFO:-/camera/camera_info}
      EIS_ROS2_DEPTH: ${EIS_ROS2_DEPTH:-}
      EIS_ROS2_CMD_VEL: ${EIS_ROS2_CMD_VEL:-/cmd_vel}
      EIS_ROS2_CMD_VEL_TYPE: ${EIS_ROS2_CMD_VEL_TYPE:-geometry_msgs/msg/Twist}
      EIS_ROS2_TYPE_HASH: ${EIS_ROS2_TYPE_HASH:-auto}
      EIS_ROS2_V_MAX_M_S: ${EIS_ROS2_V_MAX_M_S:-0.3}
      EIS_ROS2_W_MAX_RAD_S: ${EIS_ROS2_W_MAX_RAD_S:-1.0}

  mapper:
    <<: *eis
    labels: { eis.service: mapper }
    environment:
      EIS_CONNECT: tcp/zenohd:7447
      EIS_ZENOH_USER: mapper
      EIS_ZENOH_PASSWORD_FILE: /run/secrets/mapper_password
    secrets: [mapper_password]
    command: ["service", "mapper", "--connect", "tcp/zenohd:7447",
              "--mission", "${EIS_MISSION:-paper_fig10}"]

  perception:
    <<: *eis
    labels: { eis.service: perception }
    environment:
      EIS_CONNECT: tcp/zenohd:7447
      EIS_ZENOH_USER: perception
      EIS_ZENOH_PASSWORD_FILE: /run/secrets/perception_password
    secrets: [perception_password]
    command: ["service", "perception", "--connect", "tcp/zenohd:7447",
              "--mission", "${EIS_MISSION:-paper_fig10}"]

  planner:
    <<: *eis
    labels: { eis.service: planner }
    environment:
      EIS_CONNECT: tcp/zenohd:7447
      EIS_ZENOH_USER: planner
      EIS_ZENOH_PASSWORD_FILE: /run/secrets/planner_password
    secrets: [planner_password]
    command: ["service", "planner", "--connect", "tcp/zenohd:7447",
              "--mission", "${EIS_MISSION:-paper_fig10}", "--loss", "${EIS_LOSS:-none}",
              "--clock", "realtime"]

  # the live view (eis up --view): the stack in the Foxglove app, subscribe-only identity
  #   docker compose --profile sim --profile view up, then open
  #   https://app.foxglove.dev/?ds=foxglove-websocket&ds.url=ws://localhost:8765
  viewer:
    <<: *eis
    profiles: [view]
    labels: { eis.service: viewer }
    environment:
      EIS_CONNECT: tcp/zenohd:7447
      EIS_ZENOH_USER: viewer
      EIS_ZENOH_PASSWORD_FILE: /run/secrets/viewer_password
    secrets: [viewer_password]
    ports: ["127.0.0.1:8765:8765"]
    command: ["service", "viewer", "--connect", "tcp/zenohd:7447", "--host", "0.0.0.0",
              "--port", "8765", "--mission", "${EIS_MISSION:-paper_fig10}",
              "--loss", "${EIS_LOSS:-none}"]

volumes:
  recordings:

# written by `eis access secrets` (deploy/secrets/ is git-ignored; files mode 0600)
secrets:
  zenoh_credentials: { file: ./deploy/secrets/credentials.txt }
  recorder_password: { file: ./deploy/secrets/recorder.password }
  robot_io_password: { file: ./deploy/secrets/robot_io.password }
  mapper_password: { file: ./deploy/secrets/mapper.password }
  perception_password: { file: ./deploy/secrets/perception.password }
  planner_password: { file: ./deploy/secrets/planner.password }
  viewer_password: { file: ./deploy/secrets/viewer.password }
