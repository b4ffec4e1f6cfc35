"""A ROS 2 robot emulator over Zenoh (test fixture for robot_io's ros2 backend).

``python -m tests.ros2_emulator --help``; see :mod:`tests.ros2_emulator.node`.
"""
