"""Imported first by the fork server (``services.launch.zygote``): what every service does
first, done once before the forks: the heap tuning and the message types (the typestore).
A type's (de)serialisers are generated where it is first used, in each service: doing it here
for every topic's type costs the fork server about 0.09 CPU-s on the start-up's critical path,
more than the few hundredths each service spends on the types it uses (measured)."""

from __future__ import annotations

from services import memory
from services.bus import codec

memory.tune()  # before the imports' allocations; every fork keeps it (services.memory)
codec.typestore()
