"""The machine's peak: a large square matrix product, in fp32 and bf16 (issue 6; FACTS.md "Compute")."""

from __future__ import annotations

import time

import torch


def timed(fn, repeats: int, warmup: int = 1) -> float:
    """The best wall time of `repeats` calls of fn after `warmup` calls (best-of resists a busy machine)."""
    for _ in range(warmup):
        fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def matmul_peak(dtype: torch.dtype, n: int = 2048, repeats: int = 5, device: str = "cpu") -> float:
    """GFLOP/s of an n x n by n x n product (2 n^3 FLOPs) in `dtype`, best of `repeats`."""
    g = torch.Generator(device=device).manual_seed(0)
    a = torch.randn(n, n, generator=g, device=device).to(dtype)
    b = torch.randn(n, n, generator=g, device=device).to(dtype)

    def run() -> None:
        torch.mm(a, b)
        if device == "cuda":
            torch.cuda.synchronize()

    return 2 * n**3 / timed(run, repeats) / 1e9
