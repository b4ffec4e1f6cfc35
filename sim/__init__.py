"""PyBullet simulator of the testbed (no Zenoh): scenarios, room, textured objects, humanoid.

Modules (import what you need; nothing heavy happens on ``import sim``):

- :mod:`sim.textures`: procedural per-face textures and class colours (the paper catalog's
  photos, ``write_catalog``; distractors).
- :mod:`sim.scenario`: ``load_scenario(name_or_path) -> Scenario``: a world plus the mission
  it tells the robot (``services.mission``; format: ``sim/scenarios/README.md``).
- :mod:`sim.random_room`: ``generate_room(seed) -> Scenario`` (and ``random_scenario(rng)``):
  generated rooms for benchmarks; :mod:`sim.scenario_io`: ``write_scenario(s, path)``.
- :mod:`sim.world`: ``World(scenario)``, a DIRECT client with the room built, plus ground truth.
- :mod:`sim.robot`: ``SimRobot(world, rng)``: plan_check, step_along, rotate_to, wait, scan,
  render, camera_info, and its ``SimClock``.
- :mod:`sim.sensors`: LRF, head camera and odometry models and their conventions.
- :mod:`sim.viewpoints`: robot poses that look at a given box face (tests, calibration).
- :mod:`sim.geometry`: small 2-D helpers.
"""
