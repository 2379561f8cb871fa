"""glibc malloc settings for the learner's large, short-lived tensors (issue 6, measured by `mdarqn bench`).

Every update allocates and frees the same activation buffers (the first conv layer's output alone is
26 MB in bf16 for 25 states x 8 frames). glibc serves blocks above its mmap threshold with fresh `mmap`s and
returns freed heap tops to the kernel, so each update pays page faults on about a gigabyte of new pages.
Raising the mmap threshold to glibc's maximum (32 MiB on 64-bit) and never trimming keeps those buffers
in the heap for reuse: one bf16 MDARQN update went from about 0.24 s to 0.20 s on the 2-core CI machine
(same process, settings alternated three times). Peak memory is unchanged; freed memory stays with the
process until it exits. Not glibc (macOS, musl): nothing happens.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3
#: glibc caps M_MMAP_THRESHOLD at HEAP_MAX_SIZE / 2: 32 MiB on 64-bit systems.
MMAP_THRESHOLD = 32 * 1024 * 1024
TOP_PAD = 64 * 1024 * 1024

_tuned: bool | None = None


def tune_allocator() -> bool:
    """Apply the settings once per process; True when glibc accepted them."""
    global _tuned
    if _tuned is not None:
        return _tuned
    _tuned = False
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    _tuned = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) and mallopt(M_TRIM_THRESHOLD, 2**31 - 1)
                  and mallopt(M_TOP_PAD, TOP_PAD))
    return _tuned
