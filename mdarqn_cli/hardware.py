"""What the processor offers the learner: bf16 matrix units (issue 6; FACTS.md, compute on this machine)."""

from __future__ import annotations

from pathlib import Path


def cpu_has_bf16() -> bool:
    """True where the CPU has bf16 matrix units (AMX-BF16 or AVX512-BF16), from /proc/cpuinfo."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags
