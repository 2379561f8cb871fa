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


#: A peak whose best timed product took less than this is not a measurement: the timer, the thread pool's wake-up
#: or a kernel launch weigh as much as the product (`mdarqn bench --quick` times 256 x 256 products).
MIN_PEAK_SECONDS = 1e-3


def peak_measured(peak_seconds: float | None, achieved_gflops: float | None = None,
                  peak_gflops: float | None = None) -> bool:
    """Whether a peak can serve as the denominator of an MFU: its product was timed for at least
    MIN_PEAK_SECONDS, and (when given) the throughput set against it does not exceed it."""
    if peak_seconds is None or peak_seconds < MIN_PEAK_SECONDS:
        return False
    return achieved_gflops is None or peak_gflops is None or (peak_gflops > 0 and achieved_gflops <= peak_gflops)


def matmul_peak(dtype: torch.dtype, n: int = 2048, repeats: int = 5, device: str = "cpu") -> float:
    """GFLOP/s of an n x n by n x n product (2 n^3 FLOPs) in `dtype`, best of `repeats`."""
    return matmul_peak_timed(dtype, n, repeats, device)[0]


def matmul_peak_timed(dtype: torch.dtype, n: int = 2048, repeats: int = 5,
                      device: str = "cpu") -> tuple[float, float]:
    """(GFLOP/s, seconds of the best product) of an n x n by n x n product in `dtype`, best of `repeats`."""
    g = torch.Generator(device=device).manual_seed(0)
    a = torch.randn(n, n, generator=g, device=device).to(dtype)
    b = torch.randn(n, n, generator=g, device=device).to(dtype)

    def run() -> None:
        torch.mm(a, b)
        if device == "cuda":
            torch.cuda.synchronize()

    sec = timed(run, repeats)
    return 2 * n**3 / sec / 1e9, sec
