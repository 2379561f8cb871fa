"""Is the learner learning? The report's signs of it, per day and stream (issue 11).

From each update's line of learn/metrics.jsonl (`agent.learner.learning_signs`, `update_ratios`) and each
evaluated day's greedy actions on the test set:

- Q spread across the minibatch's states against the spread across actions. A network that does not yet
  look at its input gives every state the same Q (state spread ~ 0) while its actions differ by the head's
  biases: the policy is one constant action, whatever the frames show. "blind" marks a day whose state
  spread is below a tenth of its action spread.
- the attention's entropy against uniform (ln 49 = 3.89 nats): attention that never leaves uniform has not
  learned where to look.
- per-layer update/weight ratios ||dw|| / ||w|| (median over the day's updates): around 1e-3 a layer learns,
  at 1e-7 it is frozen.
- MDARQN: the share of the LSTM's gate pre-activations beyond +-4 (saturated) and the mean |z_t| fed to it.
  Grown trunk features drive the gates into saturation, where h_t can stop depending on the frames. It is a
  sign to read beside the Q spread, not a verdict on its own (README "Does the agent learn?": on 38
  stream-days of six campaigns every test-set Q spread across states above 0.06 came from a stream-day with
  at most 27 % of its gates saturated, while a network trained supervised on the oracle's labels tells states
  apart at 60 %).
- the share of each greedy action on the test set: one action everywhere is a constant policy.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from mdarqn_cli.report.tables import NA, Table, fmt

UNIFORM_ENTROPY = math.log(49)
#: A day whose median gate saturation exceeds this share is marked "LSTM saturated".
SATURATED_SHARE = 0.3
LETTERS = ("W", "L", "H", "S")


def day_signs(curve: list[dict[str, Any]], stream: str) -> dict[str, Any] | None:
    """Day medians of one stream's learning signs (None when the day logged none)."""
    rows = [r[stream] for r in curve if isinstance(r.get(stream), dict) and "q_state_spread" in r[stream]]
    if not rows:
        return None
    med = lambda k: float(np.median([r[k] for r in rows if k in r])) if any(k in r for r in rows) else None  # noqa: E731
    ratios: dict[str, float] = {}
    for layer in rows[0].get("update_ratio", {}):
        ratios[layer] = float(np.median([r["update_ratio"][layer] for r in rows if layer in r.get("update_ratio", {})]))
    state, action = med("q_state_spread"), med("q_action_spread")
    saturation = med("lstm_saturation")
    return {"q_state_spread": state, "q_action_spread": action, "attention_entropy": med("attention_entropy"),
            "lstm_saturation": saturation, "feature_scale": med("feature_scale"), "update_ratio": ratios,
            "blind": bool(state is not None and action and state < 0.1 * action),
            "saturated": bool(saturation is not None and saturation > SATURATED_SHARE)}


def _percent(share: float | None) -> str:
    return NA if share is None else f"{100 * share:.0f} %"


def greedy_share(evaluate: dict[str, Any] | None) -> list[float] | None:
    """Shares of wait, look, wave, handshake among the greedy fused actions on the test set."""
    actions = ((evaluate or {}).get("test", {}).get("fused", {}) or {}).get("actions")
    if not actions or not sum(actions):
        return None
    return [a / sum(actions) for a in actions]


def signs_table(run) -> Table:  # noqa: ANN001 (report.rundata.RunData)
    """Per day and stream: the learning signs of the module docstring."""
    cols = ["Day", "Stream", "Q spread: states", "actions", "Attn entropy", "LSTM gates saturated", "|z|",
            "Median layer dw/w", "Frozen layers", "Test actions W/L/H/S", "Sign"]
    rows = []
    for rec in run.days:
        share = greedy_share(rec.evaluate)
        share_text = "/".join(f"{100 * s:.0f}" for s in share) + " %" if share else ""
        for m in run.streams:
            s = day_signs(rec.learn_curve or [], m)
            if s is None:
                continue
            ratios = s["update_ratio"]
            frozen = [k for k, v in ratios.items() if v < 1e-6]
            verdict = "blind (constant Q)" if s["blind"] else "states differ"
            if s["saturated"]:
                verdict += "; LSTM saturated"
            if share and max(share) > 0.95:
                verdict += f"; one action ({LETTERS[int(np.argmax(share))]})"
            median_ratio = float(np.median(list(ratios.values()))) if ratios else None
            rows.append([str(rec.day), m, fmt(s["q_state_spread"], 5), fmt(s["q_action_spread"], 5),
                         fmt(s["attention_entropy"], 3), _percent(s["lstm_saturation"]), fmt(s["feature_scale"], 3),
                         fmt(median_ratio, 8), ", ".join(frozen) or "none",
                         share_text, verdict])
    note = ("Q spread: standard deviation of step-8 Q across the minibatch's states (averaged over actions) and "
            "across the 4 actions (averaged over states), day medians. Attention entropy in nats: uniform is "
            f"ln 49 = {UNIFORM_ENTROPY:.2f}. LSTM gates saturated: share of gate pre-activations beyond +-4 "
            f"(marked above {100 * SATURATED_SHARE:.0f} %); |z|: mean size of the glimpse fed to the LSTM. "
            "dw/w: ||update|| / ||weights|| per layer; frozen: below 1e-6. Test "
            "actions: shares of W wait, L look, H wave, S handshake among the greedy fused actions on the test set.")
    return Table("Signs of learning", cols, rows, note)


def signs_figure(run, path: Path) -> Path | None:  # noqa: ANN001
    """Four panels per day: state/action Q spread ratio, attention entropy against uniform, LSTM gate
    saturation, layer dw/w."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    per = {m: [(rec.day, day_signs(rec.learn_curve or [], m)) for rec in run.days] for m in run.streams}
    if not any(s for v in per.values() for _, s in v):
        return None
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    for m, days in per.items():
        pts = [(d, s) for d, s in days if s]
        x = [d for d, _ in pts]
        axes[0].plot(x, [s["q_state_spread"] / max(s["q_action_spread"] or 1e-12, 1e-12) for _, s in pts], "o-",
                     label=m)
        if any(s["attention_entropy"] is not None for _, s in pts):
            axes[1].plot(x, [s["attention_entropy"] for _, s in pts], "o-", label=m)
        if any(s["lstm_saturation"] is not None for _, s in pts):
            axes[2].plot(x, [s["lstm_saturation"] if s["lstm_saturation"] is not None else float("nan")
                             for _, s in pts], "o-", label=m)
        layers = sorted({k for _, s in pts for k in s["update_ratio"]})
        for layer in layers:
            axes[3].plot(x, [s["update_ratio"].get(layer, float("nan")) for _, s in pts], ".-",
                         label=f"{m} {layer}", linewidth=0.8)
    axes[0].axhline(0.1, color="grey", linestyle=":", label="blind below 0.1")
    axes[0].set_title("Q spread across states / across actions")
    axes[0].set_yscale("log")
    axes[1].axhline(UNIFORM_ENTROPY, color="grey", linestyle=":", label="uniform (ln 49)")
    axes[1].set_title("Attention entropy (nats)")
    axes[2].axhline(SATURATED_SHARE, color="grey", linestyle=":", label="marked above")
    axes[2].set_ylim(0, 1)
    axes[2].set_title("LSTM gates saturated (share)")
    axes[3].set_yscale("log")
    axes[3].set_title("Update / weight ratio per layer")
    for ax in axes:
        ax.set_xlabel("day")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
