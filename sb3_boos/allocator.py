"""glibc allocator settings for torch's large CPU temporaries, applied when ``sb3_boos.tdmpc`` is imported.

A pixel update allocates and frees hundreds of megabytes of temporaries per call (a batch's float frames, conv
activations). By default glibc serves every block above its mmap threshold (at most 32 MiB) with a fresh mapping and
unmaps it at free, so each update touches new pages again: about a million page faults, and a sixth of a pixel
update's CPU time spent in the kernel. Raising the mmap and trim thresholds keeps freed blocks in the heap for the
next update. Nothing that is computed changes; the process keeps its peak of temporaries mapped (measured: +0.3 GiB
peak memory at the paper's pixel sizes, ``benchmarks/allocator_speed.py``).

``SB3_BOOS_TUNE_ALLOCATOR=0`` in the environment keeps glibc's defaults.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

OPT_OUT_VARIABLE = "SB3_BOOS_TUNE_ALLOCATOR"
# mallopt's parameter numbers (glibc malloc.h), and the largest value its int argument takes (2 GiB - 1): blocks
# below it come from the heap and are reused; a larger one (a replay buffer's frames) is mapped on its own as before.
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
THRESHOLD_BYTES = 2**31 - 1

_tuned: bool | None = None


def tune_allocator() -> bool:
    """Raise glibc's mmap and trim thresholds to :data:`THRESHOLD_BYTES` (once per process).

    :return: whether the settings are in effect (False after opting out, and where the libc is not glibc)
    """
    global _tuned
    if _tuned is None:
        _tuned = os.environ.get(OPT_OUT_VARIABLE, "1").strip() != "0" and _raise_thresholds()
    return _tuned


def _raise_thresholds() -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallopt
    except (OSError, AttributeError):  # a libc without mallopt (musl)
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return mallopt(M_MMAP_THRESHOLD, THRESHOLD_BYTES) == 1 and mallopt(M_TRIM_THRESHOLD, THRESHOLD_BYTES) == 1
