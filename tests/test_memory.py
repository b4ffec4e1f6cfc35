"""services.memory: the stack's processes keep freed heap instead of trimming it at once."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = r"""
import ctypes, sys
import numpy as np
from services import memory

class MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in
                "arena ordblks smblks hblks hblkhd usmblks fsmblks uordblks fordblks keepcost"
                .split()]

libc = ctypes.CDLL(None)
libc.mallinfo2.restype = MallInfo2
tuned = memory.tune() if sys.argv[1] == "tune" else False
before = libc.mallinfo2().hblks
arrays = [np.ones(300_000) for _ in range(8)]  # 2.4 MB each, all alive at once
mmapped = libc.mallinfo2().hblks - before
del arrays
print(int(tuned), mmapped, libc.mallinfo2().fordblks)
"""


def _probe(mode: str, **extra: str) -> tuple[int, int, int]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MALLOC_", "GLIBC_TUN"))}
    out = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True,
                         check=True, env={**env, **extra}).stdout.split()
    return int(out[0]), int(out[1]), int(out[2])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_tuned_heap_keeps_large_temporaries_and_user_tunables_win():
    tuned, mmapped, free_after = _probe("tune")
    assert tuned == 1
    assert mmapped == 0  # 2.4 MB arrays come from the heap, not one mmap each
    assert free_after >= 8 * 2_400_000  # and stay there, free, for the next message
    _, mmapped, free_after = _probe("plain")
    assert mmapped >= 1 and free_after < 8 * 2_400_000  # glibc's defaults: handed back
    tuned, _, _ = _probe("tune", MALLOC_TRIM_THRESHOLD_="131072")
    assert tuned == 0  # the user's own glibc tunable is left alone


def _tuned_after(code: str) -> str:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MALLOC_", "GLIBC_TUN"))}
    return subprocess.run([sys.executable, "-c", code + "; print(memory._done)"],
                          capture_output=True, text=True, check=True, env=env
                          ).stdout.split()[-1]


def test_every_eis_command_and_the_fork_server_tune_the_heap():
    expected = "True" if sys.platform.startswith("linux") else "False"
    assert _tuned_after("from services import cli, memory; cli.main(['--help'])") == expected
    assert _tuned_after("import services.launch.zygote_warm; from services import memory"
                        ) == expected
