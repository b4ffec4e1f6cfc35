"""What the robot is told: the mission file (catalog, room prior, robot, planner).

``schema.py``: the file's pydantic schema; ``types.py``: the dataclasses services use;
``load.py``: reading and checking (``load_mission``, ``reference_images``); ``write.py``:
writing; ``catalog.py``: ``eis catalog add``; ``cli.py``: ``eis mission check``. Format:
``services/mission/README.md``. Nothing here imports the simulator (``sim/``).
"""
