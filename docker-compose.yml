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
    # the robot's ROS 2 drivers (services/robot_io/ros2_config.py ENV_DOC lists every
    # variable): rmw_zenoh on ROS_DOMAIN_ID=1 (our contract stays on domain 0; same names
    # such as /scan would mix otherwise), or EIS_ROS2_NAMESPACE, or EIS_ROS2_KEY_FORMAT=bridge
    environment:
      EIS_CONNECT: tcp/zenohd:7447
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
