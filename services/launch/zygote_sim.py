"""Imported by the fork server (``services.launch.zygote``) for the PyBullet backend: the
simulator, with PyBullet's build-time banner kept off the launcher's terminal (the server
writes to it directly; a fresh robot_io's banner went to its own prefixed log)."""

from __future__ import annotations

import os

_saved = os.dup(2)
_null = os.open(os.devnull, os.O_WRONLY)
os.dup2(_null, 2)
try:
    import pybullet  # noqa: F401
finally:
    os.dup2(_saved, 2)
    os.close(_saved)
    os.close(_null)

import services.robot_io.pybullet_backend  # noqa: E402, F401
