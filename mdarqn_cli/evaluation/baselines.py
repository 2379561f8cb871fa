"""What a policy that ignores the images scores on a test set (DESIGN.md section 6): the reference points
beside every accuracy. A constant action `a` is acceptable wherever `a` is in the step's acceptable set;
with handshake as the positive class its TPR and FPR are both 1 for handshake and both 0 otherwise."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mdarqn_cli.constants import ACTIONS, WAIT
from mdarqn_cli.evaluation.metrics import table1_metrics


def constant_action(action: int, acceptable_sets: Sequence[Sequence[int]]) -> dict[str, float | None]:
    """Accuracy, TPR and FPR of always choosing `action` (Table I's definitions)."""
    m = table1_metrics([action] * len(acceptable_sets), acceptable_sets)
    return {"accuracy": m["accuracy"], "tpr": m["tpr"], "fpr": m["fpr"]}


def baselines(acceptable_sets: Sequence[Sequence[int]]) -> dict[str, Any]:
    """Every constant action's figures, the best of them (highest accuracy; ties go to the earlier action
    in W, L, H, S order) and always-wait, on one test set's oracle labels (one acceptable set per step)."""
    if not acceptable_sets:
        raise ValueError("baselines of an empty test set")
    per = {name: constant_action(a, acceptable_sets) for a, name in enumerate(ACTIONS)}
    best = max(range(len(ACTIONS)), key=lambda a: (per[ACTIONS[a]]["accuracy"], -a))
    return {"steps": len(acceptable_sets), "constant": per,
            "best_constant": {"action": ACTIONS[best], **per[ACTIONS[best]]},
            "always_wait": per[ACTIONS[WAIT]]}


def test_set_baselines(log: str | Path) -> dict[str, Any] | None:
    """`baselines` of a campaign's test set log (`run/testset/testset.mcap`); None when it is absent. Where the log
    records the reward's ties (testset FORMAT 3), `untied` holds the same on the steps without one (None if none)."""
    p = Path(log)
    if not p.is_file():
        return None
    from mdarqn_cli.data.logs import InteractionLogReader

    records = InteractionLogReader(p).records()
    if not records:
        return None
    acceptable = [list(r["oracle"]["acceptable"]) for r in records]
    out = baselines(acceptable)
    if all("reward_ties" in (r.get("extra") or {}) for r in records):  # test sets made before they were lack them
        from mdarqn_cli.evaluation.metrics import untied

        free = [acc for acc, f in zip(acceptable, untied([r["extra"]["reward_ties"] for r in records]), strict=True)
                if f]
        out["untied"] = baselines(free) if free else None
    return out
