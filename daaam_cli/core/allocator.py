"""glibc's allocator tuned for a process that moves whole frames through numpy, Arrow and pipes.

By default glibc serves every allocation above a (dynamic) threshold with its own ``mmap`` and
gives the pages back on ``free``, and trims the heap top once 128 kB are free there. A stage that
allocates a few MB per frame (decompressed MCAP chunks, Parquet pages, frames pickled to the
map's prepare process) then faults every page of every frame in again: ingest of the demo took
1.6 M minor page faults and 6 s of system time of its 20 s, and the map step with two workers
4 M faults. Keeping frame-sized blocks in the heap (served by ``mmap`` only above 8 MB) and
letting up to 64 MB stay free at its top before trimming cuts that to about 0.1 M faults and
1.5 s (ingest 20 → 12 s). 32 MB and 256 MB were no faster and kept more memory: the 30-minute
run's optimize stage peaked 123 MB higher. Stages still start from a trimmed heap
(:func:`daaam_cli.artifacts.run_dir.release_memory`).

:func:`tune` sets both for this process (``mallopt``) and, through glibc's ``MALLOC_*_``
variables, for the processes it spawns. A value the user has set in the environment wins.
Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

MMAP_THRESHOLD_BYTES = 8 * 1024 * 1024  # (glibc allows at most HEAP_MAX_SIZE / 2 = 32 MB)
TRIM_THRESHOLD_BYTES = 64 * 1024 * 1024

_M_TRIM_THRESHOLD = -1  # <malloc.h>
_M_MMAP_THRESHOLD = -3
_SETTINGS = (("MALLOC_MMAP_THRESHOLD_", _M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
             ("MALLOC_TRIM_THRESHOLD_", _M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))


def tune() -> bool:
    """Apply the settings above; True when this process's allocator took them."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl and other libcs have no mallopt
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    applied = True
    for var, param, default in _SETTINGS:
        try:
            value = int(os.environ.get(var, default))
        except ValueError:
            value = default
        os.environ.setdefault(var, str(value))  # glibc reads these when a spawned process starts
        applied = bool(mallopt(param, value)) and applied
    return applied
