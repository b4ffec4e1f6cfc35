"""Log-once helper: the first occurrence of each kind of bad input is a warning, later ones debug.

Counts are kept in the callers' counter dataclasses (which the node publishes); this only keeps
the log from flooding at sensor rate.
"""

from __future__ import annotations

import logging


class WarnOnce:
    """Per-instance memory of which kinds of problem were already logged at WARNING level."""

    def __init__(self, logger: logging.Logger) -> None:
        self._logger = logger
        self._seen: set[str] = set()

    def __call__(self, kind: str, msg: str, *args: object) -> None:
        if kind in self._seen:
            self._logger.debug(msg, *args)
        else:
            self._seen.add(kind)
            self._logger.warning(msg + " (first occurrence; later ones are counted, logged at "
                                 "debug level)", *args)
