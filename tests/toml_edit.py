"""Edit one key of a parsed TOML document, for the bad-file tests."""

from __future__ import annotations

import copy
from typing import Any


def with_key(data: dict, path: list, value: Any) -> dict:
    """A deep copy of ``data`` with ``path`` set to ``value`` (``KeyError``: the key removed)."""
    out = copy.deepcopy(data)
    node = out
    for k in path[:-1]:
        node = node[k]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return out
