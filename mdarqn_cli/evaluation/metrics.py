"""Table I metrics (paper VI): accuracy, TPR and FPR with handshake as the positive class."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mdarqn_cli.constants import HANDSHAKE, N_ACTIONS


def table1_metrics(chosen: Sequence[int], acceptable: Sequence[Sequence[int]]) -> dict[str, float | int | None]:
    """Accuracy = share of steps whose chosen action is acceptable; TPR = handshake chosen / steps where
    handshake is acceptable; FPR = handshake chosen / steps where it is not (None when undefined); actions:
    how often each action (wait, look, wave, handshake) was chosen."""
    chosen = np.asarray(chosen, dtype=np.int64)
    if chosen.shape[0] != len(acceptable):
        raise ValueError("chosen and acceptable differ in length")
    ok = np.array([int(c) in set(acc) for c, acc in zip(chosen, acceptable, strict=True)], dtype=bool)
    hs_ok = np.array([HANDSHAKE in set(acc) for acc in acceptable], dtype=bool)
    hs = chosen == HANDSHAKE
    pos, neg = int(hs_ok.sum()), int((~hs_ok).sum())
    return {
        "steps": int(chosen.shape[0]),
        "accuracy": float(ok.mean()) if ok.size else None,
        "tpr": float((hs & hs_ok).sum() / pos) if pos else None,
        "fpr": float((hs & ~hs_ok).sum() / neg) if neg else None,
        "positives": pos,
        "negatives": neg,
        "actions": np.bincount(chosen, minlength=N_ACTIONS)[:N_ACTIONS].tolist() if chosen.size else [0] * N_ACTIONS,
    }


def handshake_ratio(successes: int, attempts: int) -> float | None:
    """Successful handshakes / handshake attempts (paper VI); None when the policy never tried."""
    return successes / attempts if attempts else None
