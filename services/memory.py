"""glibc's heap thresholds for the stack's processes: keep freed memory instead of handing
it back to the kernel after every large NumPy temporary.

Every service allocates and frees arrays of 0.1-2.5 MB per message (a scan's grid crossings,
a frame's depth as float64, a plan's distance matrices). glibc serves those from the heap
top and, by its default dynamic thresholds, trims the top back to the kernel once more than
twice the largest freed mmap chunk lies free there: with several such temporaries alive at
once that is nearly every message, and each regrowth page-faults the memory in again. On
this project's two-core VM that made ``dx * dx + dy * dy`` on two 144 x 144 arrays twelve
times slower (0.31 against 0.025 ms) and a scan's integration 35-40% slower; in a whole
``eis up`` the services used about 10% more CPU.

:func:`tune` fixes the thresholds where glibc's own heuristic tops out on 64-bit
(``DEFAULT_MMAP_THRESHOLD_MAX`` = 32 MiB, trim threshold twice that), so they start there
instead of creeping up. A process then keeps up to 64 MiB of freed heap. It does nothing
off glibc, or when the environment sets glibc's own ``MALLOC_*`` tunables (those win).
"""

from __future__ import annotations

import ctypes
import os
import sys

M_TRIM_THRESHOLD = -1  # mallopt parameters (glibc's malloc.h)
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024  # glibc's DEFAULT_MMAP_THRESHOLD_MAX on 64-bit
TRIM_THRESHOLD_BYTES = 2 * MMAP_THRESHOLD_BYTES  # what glibc's dynamic rule pairs with it
USER_TUNABLES = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TOP_PAD_",
                 "GLIBC_TUNABLES")

_done: bool | None = None


def tune() -> bool:
    """Set the heap thresholds once per process (a fork keeps them); True if they are set."""
    global _done
    if _done is None:
        _done = _mallopt()
    return _done


def _mallopt() -> bool:
    if not sys.platform.startswith("linux") or any(k in os.environ for k in USER_TUNABLES):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the process's own symbols: libc's, if glibc
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
                and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
