"""Fusion of the two streams' Q-values (DESIGN.md section 4) on hand-computed cases."""

from __future__ import annotations

import math

import pytest
import torch

from mdarqn_cli.agent.fusion import SUM_EPS, fuse


def t(*rows: list[float]) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.float32)


def close(a: torch.Tensor, b: list[list[float]], tol: float = 1e-6) -> None:
    torch.testing.assert_close(a, torch.tensor(b, dtype=torch.float32), rtol=0, atol=tol)


def test_sum_of_positive_values_is_the_authors_division():
    # [1,1,1,1]/4 = .25 each; [1,2,3,4]/10 = .1,.2,.3,.4; mean: .175, .225, .275, .325.
    close(fuse(t([1, 1, 1, 1]), t([1, 2, 3, 4])), [[0.175, 0.225, 0.275, 0.325]])


def test_sum_mixed_sign_is_shifted_to_positive_first():
    e = SUM_EPS
    # [-1, 0, 1, 2] - (-1) + e = [e, 1+e, 2+e, 3+e], sum 6 + 4e.
    want = [e / (6 + 4 * e), (1 + e) / (6 + 4 * e), (2 + e) / (6 + 4 * e), (3 + e) / (6 + 4 * e)]
    close(fuse(t([-1, 0, 1, 2]), t([-1, 0, 1, 2])), [want])
    # Against a uniform stream: mean of the above and 0.25.
    close(fuse(t([-1, 0, 1, 2]), t([5, 5, 5, 5])), [[(w + 0.25) / 2 for w in want]])


def test_sum_zero_sum_and_all_zero_rows():
    # [-1, 1, -1, 1] sums to 0: shifted to [e, 2+e, e, 2+e] / (4 + 4e) ~ [0, .5, 0, .5].
    e = SUM_EPS
    fused = fuse(t([-1, 1, -1, 1]), t([0, 0, 0, 0]))
    a, b = e / (4 + 4 * e), (2 + e) / (4 + 4 * e)
    close(fused, [[(a + 0.25) / 2, (b + 0.25) / 2, (a + 0.25) / 2, (b + 0.25) / 2]])
    assert torch.isfinite(fused).all()


def test_sum_keeps_each_stream_order_and_rows_sum_to_one():
    rows = t([-3, -2, -5, -1], [0.5, -0.5, 2, 0], [1e-9, 2e-9, 3e-9, 4e-9], [7, 7, 7, 7])
    fused_alone = fuse(rows, rows)  # both streams equal: fused is the normalised row itself
    torch.testing.assert_close(fused_alone.sum(dim=1), torch.ones(4))
    for r, f in zip(rows, fused_alone, strict=True):
        order_q = sorted(range(4), key=lambda i: (float(r[i]), i))
        order_f = sorted(range(4), key=lambda i: (float(f[i]), i))
        assert order_q == order_f


def test_softmax_by_hand():
    # softmax([0, 0, 0, ln 3]) = [1, 1, 1, 3] / 6; softmax of a constant row = 1/4.
    fused = fuse(t([0, 0, 0, math.log(3)]), t([2, 2, 2, 2]), method="softmax")
    close(fused, [[(1 / 6 + 0.25) / 2] * 3 + [(3 / 6 + 0.25) / 2]])


def test_minmax_by_hand_and_flat_row():
    # (q - 1) / (5 - 1) = [0, .25, .5, 1]; a flat row contributes zeros.
    close(fuse(t([1, 2, 3, 5]), t([4, 4, 4, 4]), method="minmax"), [[0, 0.125, 0.25, 0.5]])


def test_single_stream_passes_through():
    q = t([-1, 2, 0.5, 3])
    assert torch.equal(fuse(q, None), q)
    assert torch.equal(fuse(None, q, method="softmax"), q)


def test_errors():
    with pytest.raises(ValueError, match="fusion method"):
        fuse(t([1, 2, 3, 4]), t([1, 2, 3, 4]), method="max")
    with pytest.raises(ValueError, match="no stream"):
        fuse(None, None)
