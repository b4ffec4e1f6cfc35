"""Process plumbing shared by every service: logging format and clean stops on signals.

A service's main loop runs until its stop event is set; SIGINT and SIGTERM set it, so the
Zenoh session is closed in ``finally`` and the process exits promptly (FACTS.md: an unclosed
session hangs the interpreter).
"""

from __future__ import annotations

import logging
import signal
import sys
import threading


def setup_logging(service: str, level: int = logging.INFO) -> None:
    """One line per record, prefixed by the service name (the launcher prefixes again)."""
    logging.basicConfig(
        level=level,
        stream=sys.stderr,
        format=f"%(levelname)s {service} %(name)s: %(message)s",
        force=True,
    )


def stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM (installed in the main thread)."""
    stop = threading.Event()

    def handler(signum: int, _frame: object) -> None:
        logging.getLogger("lifecycle").info("signal %d: stopping", signum)
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop
