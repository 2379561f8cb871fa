"""Fusion of the two streams' Q-values (paper IV "dual stream"; authors' code; DESIGN.md section 4).

Methods, each returning [B, 4] from two [B, 4] inputs:

* ``sum`` (the authors'): each stream's Q-values divided by their sum, then averaged with weight 1/2.
  Guard: the division is only meaningful when all four values are positive. A row whose minimum is
  <= 0 (mixed signs, all negative, or a sum of about 0) is first shifted to ``q - min(q) + SUM_EPS``,
  so that its smallest entry becomes SUM_EPS > 0. Both branches keep the stream's order of actions,
  each normalised row sums to 1, and the two branches meet as min(q) -> 0+ (up to SUM_EPS). A row of
  equal values becomes uniform 1/4.
* ``softmax``: the mean of the two streams' softmax(q).
* ``minmax``: the mean of (q - min) / (max - min); a row with max - min < MINMAX_EPS (no preference)
  contributes zeros, so the other stream decides.

A single stream (the other is None) passes through unchanged: its raw Q-values.

`weights` (w_gray, w_depth), the `agent.fusion_weights: handshake_auc` deviation (`agent.reliability`), replaces
the two 1/2: fused = (w_gray norm(q_gray) + w_depth norm(q_depth)) / (w_gray + w_depth). None, or two zeros,
is the paper's 1/2 each.
"""

from __future__ import annotations

import torch

METHODS: tuple[str, ...] = ("sum", "softmax", "minmax")
SUM_EPS = 1e-6
MINMAX_EPS = 1e-12


def sum_normalise(q: torch.Tensor) -> torch.Tensor:
    """q / sum(q) per row, with the guarded shift of rows that are not all positive (see module doc)."""
    q = q.float()
    lo = q.min(dim=-1, keepdim=True).values
    shifted = torch.where(lo > 0, q, q - lo + SUM_EPS)
    return shifted / shifted.sum(dim=-1, keepdim=True)


def minmax_normalise(q: torch.Tensor) -> torch.Tensor:
    """(q - min) / (max - min) per row; flat rows become zeros."""
    q = q.float()
    lo = q.min(dim=-1, keepdim=True).values
    span = q.max(dim=-1, keepdim=True).values - lo
    return torch.where(span > MINMAX_EPS, (q - lo) / span.clamp_min(MINMAX_EPS), torch.zeros_like(q))


_NORMALISE = {"sum": sum_normalise, "softmax": lambda q: torch.softmax(q.float(), dim=-1),
              "minmax": minmax_normalise}


def fuse(q_gray: torch.Tensor | None, q_depth: torch.Tensor | None, method: str = "sum",
         weights: tuple[float, float] | None = None) -> torch.Tensor:
    """Fused Q-values [B, 4] of the grey and depth streams (either may be None: the other passes through),
    weighted 1/2 each or by `weights` (w_gray, w_depth), each >= 0."""
    if method not in _NORMALISE:
        raise ValueError(f"unknown fusion method {method!r} (expected one of {', '.join(METHODS)})")
    if q_gray is None and q_depth is None:
        raise ValueError("fuse: no stream given")
    if q_gray is None:
        return q_depth
    if q_depth is None:
        return q_gray
    norm = _NORMALISE[method]
    if weights is not None:
        w_gray, w_depth = (float(w) for w in weights)
        if not (w_gray >= 0 and w_depth >= 0):  # NaN included
            raise ValueError(f"fuse: weights must be >= 0, got {weights}")
        if w_gray + w_depth > 0:
            total = w_gray + w_depth
            return (w_gray / total) * norm(q_gray) + (w_depth / total) * norm(q_depth)
    return 0.5 * (norm(q_gray) + norm(q_depth))
