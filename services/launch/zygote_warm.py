"""Imported first by the fork server (``services.launch.zygote``): what every service does
first, done once before the forks: the message types and their generated (de)serialisers."""

from __future__ import annotations

from services import memory
from services.bus import codec

memory.tune()  # before the imports' allocations; every fork keeps it (services.memory)
codec.typestore()
