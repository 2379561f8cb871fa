"""Table I metrics (paper VI): accuracy, TPR and FPR with handshake as the positive class; how well a network's
handshake values rank the steps where a handshake is acceptable (`handshake_ranking`), which shows a learnt cue
before the greedy policy acts on it (issue 11); the accuracy on each kind of label (`per_label`), which shows
which labels hold the accuracy down; whether the look and wave values tell where a gesture is right from where
only waiting is (`gesture_ranking`); and how many wrong choices are gestures the reward cannot tell from waiting
(`tied_choices`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mdarqn_cli.constants import ACTION_LETTERS, ACTIONS, HANDSHAKE, LOOK, N_ACTIONS, WAIT, WAVE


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


def handshake_auc(q: np.ndarray, acceptable: Sequence[Sequence[int]]) -> float | None:
    """Rank AUC of Q(s, handshake) - max_{a != handshake} Q(s, a) for handshake-acceptable steps; None when
    either class is empty. Ties count one half (the Mann-Whitney statistic)."""
    return rank_auc(handshake_margin(q), [HANDSHAKE in a for a in acceptable])


def rank_auc(scores: np.ndarray, positive: Sequence[bool]) -> float | None:
    """The chance that a positive's score exceeds a negative's, ties counting one half (the Mann-Whitney
    statistic over average ranks); None when either class is empty."""
    x = np.asarray(scores, dtype=np.float64)
    pos = np.asarray(positive, dtype=bool)
    if pos.shape != x.shape:
        raise ValueError("scores and positive differ in length")
    n_pos, n_neg = int(pos.sum()), int((~pos).sum())
    if n_pos == 0 or n_neg == 0:
        return None
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    sorted_m = x[order]
    i = 0
    while i < len(sorted_m):  # average ranks over ties
        j = i
        while j + 1 < len(sorted_m) and sorted_m[j + 1] == sorted_m[i]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2
        i = j + 1
    return float((ranks[pos].sum() - n_pos * (n_pos - 1) / 2) / (n_pos * n_neg))


def handshake_margin(q: np.ndarray) -> np.ndarray:
    """Q(s, handshake) - max_{a != handshake} Q(s, a) per row of q [N, 4]: > 0 exactly where the greedy action is
    the handshake (ties aside)."""
    q = np.asarray(q, dtype=np.float64)
    return q[:, HANDSHAKE] - np.delete(q, HANDSHAKE, axis=1).max(axis=1)


def handshake_ranking(q: np.ndarray, acceptable: Sequence[Sequence[int]]) -> dict[str, float | None]:
    """What Q-values [N, 4] have learnt of the handshake cue, whether or not the greedy policy offers a hand:

    - auc: `handshake_auc` (0.5: blind; 1: every acceptable step ranked above every other one);
    - margin_acceptable / margin_other: the median `handshake_margin` over the steps where a handshake is
      acceptable / is not (None where there are none). A learnt ranking whose margins are all below 0 offers no
      hand: TPR 0 beside an AUC well above 0.5 says the values separate ready people but sit below the greedy
      threshold, which the failure penalty sets (a handshake is worth more than waiting where its estimated
      success p satisfies p > penalty / (1 + penalty) on day 1).
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape[0] != len(acceptable):
        raise ValueError("q and acceptable differ in length")
    margin = handshake_margin(q)
    pos = np.array([HANDSHAKE in set(a) for a in acceptable], dtype=bool)
    return {"auc": handshake_auc(q, acceptable),
            "margin_acceptable": float(np.median(margin[pos])) if pos.any() else None,
            "margin_other": float(np.median(margin[~pos])) if (~pos).any() else None,
            "offer_precision": offer_precision(margin, pos)}


def gesture_ranking(q: np.ndarray, acceptable: Sequence[Sequence[int]]) -> dict[str, dict[str, float | None]]:
    """What Q-values [N, 4] have learnt of the gesture labels (issue 11), as `handshake_ranking` asks of the handshake:
    for look and for wave, the gesture's lead over waiting, Q(s, a) - Q(s, wait), on the steps where the gesture is
    acceptable against the steps where only waiting is:

    - auc: `rank_auc` of the lead, those two kinds of steps (0.5: the values cannot tell them apart; None where
      either is absent; the other steps are left out);
    - lead_acceptable / lead_wait_only: the median lead over each kind (None where there are none);
    - lead_spread: the standard deviation of the lead over all N steps (None for N = 0). A stream whose gesture values
      are waiting's shifted by a constant everywhere (less a gesture cost, say) has a spread far below that
      constant: whatever order its tiny variations give the AUC, the greedy choice among wait, look and wave is
      that constant's sign at every step, and nothing of what a gesture earns has been learnt.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[0] != len(acceptable):
        raise ValueError("q and acceptable differ in length")
    wait_only = np.array([set(a) == {WAIT} for a in acceptable], dtype=bool)
    out: dict[str, dict[str, float | None]] = {}
    for name, a in (("look", LOOK), ("wave", WAVE)):
        lead = q[:, a] - q[:, WAIT]
        right = np.array([a in set(acc) for acc in acceptable], dtype=bool)
        kinds = right | wait_only
        out[name] = {"auc": rank_auc(lead[kinds], right[kinds]),
                     "lead_acceptable": float(np.median(lead[right])) if right.any() else None,
                     "lead_wait_only": float(np.median(lead[wait_only])) if wait_only.any() else None,
                     "lead_spread": float(lead.std()) if lead.size else None}
    return out


#: The share of the handshake-acceptable steps at which `offer_precision` lets a ranking offer a hand: the demo's
#: TPR target (issue 11).
OFFER_TPR = 0.5


def offer_precision(margin: np.ndarray, positive: Sequence[bool], tpr: float = OFFER_TPR) -> float | None:
    """How right a ranking's hands would be if it offered them at TPR `tpr`: the threshold is the margin of the
    ceil(tpr * P)-th highest of the P positive steps, and the result is the share of positives among all steps whose
    margin reaches it (ties at the threshold are all offered). None when either class is empty.

    This is what decides whether the cue can be acted on: a hand offered pays only where enough of the offers meet a
    ready person (`break_even_precision`), whatever the greedy threshold."""
    x = np.asarray(margin, dtype=np.float64)
    pos = np.asarray(positive, dtype=bool)
    if pos.shape != x.shape:
        raise ValueError("margin and positive differ in length")
    if not 0.0 < tpr <= 1.0:
        raise ValueError(f"tpr must be in (0, 1], got {tpr}")
    n_pos = int(pos.sum())
    if n_pos == 0 or n_pos == len(x):
        return None
    k = int(np.ceil(tpr * n_pos))
    threshold = np.sort(x[pos])[::-1][k - 1]
    offered = x >= threshold
    return float(pos[offered].sum() / offered.sum())


def break_even_precision(penalty: float, p_ready: float, p_other: float) -> float | None:
    """The share of offers that must meet a ready person for a handshake to pay in immediate reward: with success
    p = prec * p_ready + (1 - prec) * p_other, the expected reward p - (1 - p) * penalty (paper V-C: +1, -penalty)
    is 0 at p = penalty / (1 + penalty), so prec = (penalty / (1 + penalty) - p_other) / (p_ready - p_other).
    0 where every hand pays (penalty / (1 + penalty) <= p_other); None where none does (>= p_ready)."""
    if penalty < 0 or not 0.0 <= p_other < p_ready <= 1.0:
        raise ValueError(f"break_even_precision: need penalty >= 0 and 0 <= p_other < p_ready <= 1, got {penalty}, "
                         f"{p_other}, {p_ready}")
    p = penalty / (1.0 + penalty)
    if p >= p_ready:
        return None
    return max(0.0, (p - p_other) / (p_ready - p_other))


def label_key(acceptable: Sequence[int], best: int) -> str:
    """A step's label as text: the acceptable actions' letters (W wait, L look, H wave, S handshake) in action
    order, a colon, and the best action's letter: "W+L:W" (wait or look, wait best)."""
    acc = sorted({int(a) for a in acceptable})
    if int(best) not in acc:
        raise ValueError(f"the best action {best} is not among the acceptable {acc}")
    return "+".join(ACTION_LETTERS[a] for a in acc) + ":" + ACTION_LETTERS[int(best)]


def label_words(key: str) -> str:
    """`label_key` in words, for a sentence: "W+L:W" -> "wait or look (wait best)"; "W:W" -> "only wait"."""
    acc, best = key.split(":")
    names = [ACTIONS[ACTION_LETTERS.index(x)] for x in acc.split("+")]
    if len(names) == 1:
        return f"only {names[0]}"
    return f"{' or '.join(names)} ({ACTIONS[ACTION_LETTERS.index(best)]} best)"


def per_label(chosen: Sequence[int], acceptable: Sequence[Sequence[int]],
              best: Sequence[int]) -> dict[str, dict[str, float | int | list[int]]]:
    """Per kind of label (`label_key`, in the order first met): its steps, the accuracy of `chosen` there (the
    share whose choice is acceptable) and the counts of each action chosen (wait, look, wave, handshake). The
    accuracy is the steps-weighted mean of the labels' accuracies, so the label with the most wrong steps is what
    holds it down most."""
    chosen = [int(c) for c in chosen]
    if not len(chosen) == len(acceptable) == len(best):
        raise ValueError("chosen, acceptable and best differ in length")
    groups: dict[str, list[int]] = {}
    for i, (acc, b) in enumerate(zip(acceptable, best, strict=True)):
        groups.setdefault(label_key(acc, b), []).append(i)
    out: dict[str, dict[str, float | int | list[int]]] = {}
    for key, idx in groups.items():
        acc_set = set(acceptable[idx[0]])
        counts = [0] * N_ACTIONS
        for i in idx:
            counts[chosen[i]] += 1
        out[key] = {"steps": len(idx), "accuracy": sum(counts[a] for a in acc_set) / len(idx), "actions": counts}
    return out


def untied(ties: Sequence[Sequence[int] | None]) -> list[bool]:
    """Per test step, whether no gesture ties with waiting there (`tied_choices`): the steps where the reward can
    tell every acceptable choice from every other."""
    return [not (set(t or ()) - {WAIT}) for t in ties]


def tied_choices(chosen: Sequence[int], acceptable: Sequence[Sequence[int]],
                 ties: Sequence[Sequence[int] | None]) -> dict[str, int | float | None]:
    """Wrong choices the reward cannot tell from right ones: `ties` holds per test step the actions whose next
    frames are those after waiting where only waiting is right (the test set's `extra.reward_ties`, wait first),
    None elsewhere. Returns the steps with a gesture among them (`steps`), how many of them `chosen` answered with
    such a gesture (`chosen`: wrong by the label, yet given waiting's reward and next state), and the accuracy of
    `chosen` on the other steps (`untied_steps`, `untied_accuracy`: where the reward can teach the label)."""
    chosen = [int(c) for c in chosen]
    if not len(chosen) == len(acceptable) == len(ties):
        raise ValueError("chosen, acceptable and ties differ in length")
    free = untied(ties)
    hits = sum(c in set(t or ()) - {WAIT} for c, t in zip(chosen, ties, strict=True))
    right = sum(c in acc for c, acc, f in zip(chosen, acceptable, free, strict=True) if f)
    n = sum(free)
    return {"steps": len(chosen) - n, "chosen": hits, "untied_steps": n,
            "untied_accuracy": right / n if n else None}
