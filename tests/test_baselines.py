"""Baselines on hand-made label sets (DESIGN.md section 6): constant actions judged by the oracle's labels."""

from __future__ import annotations

import pytest

from mdarqn_cli.evaluation.baselines import baselines

W, L, H, S = 0, 1, 2, 3


def test_best_constant_and_always_wait_by_hand():
    # 5 steps: wait acceptable in 2, look in 3, wave in 1, handshake in 2
    sets = [[W, L], [L], [S], [W, S], [L, H]]
    b = baselines(sets)
    assert b["steps"] == 5
    assert b["always_wait"] == {"accuracy": 2 / 5, "tpr": 0.0, "fpr": 0.0}
    assert b["best_constant"] == {"action": "look", "accuracy": 3 / 5, "tpr": 0.0, "fpr": 0.0}
    # always handshake: chosen on all 2 positives (TPR 1) and on all 3 negatives (FPR 1)
    assert b["constant"]["handshake"] == {"accuracy": 2 / 5, "tpr": 1.0, "fpr": 1.0}
    assert b["constant"]["wave"]["accuracy"] == 1 / 5


def test_ties_go_to_the_earlier_action_and_undefined_rates_are_none():
    sets = [[W], [L]]  # wait and look tie at 1/2; handshake is never acceptable: TPR undefined
    b = baselines(sets)
    assert b["best_constant"]["action"] == "wait" and b["best_constant"]["accuracy"] == 0.5
    assert b["constant"]["handshake"] == {"accuracy": 0.0, "tpr": None, "fpr": 1.0}
    every = baselines([[S], [W, L, H, S]])  # handshake always acceptable: FPR undefined
    assert every["best_constant"]["action"] == "handshake"
    assert every["constant"]["handshake"] == {"accuracy": 1.0, "tpr": 1.0, "fpr": None}


def test_empty_test_set_is_refused():
    with pytest.raises(ValueError):
        baselines([])
