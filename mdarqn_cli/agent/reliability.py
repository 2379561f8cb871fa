"""How far each stream can be trusted in the fusion: the `agent.fusion_weights: handshake_auc` deviation.

The paper fuses the two streams' normalised Q-values with weight 1/2 each (section IV; DESIGN.md section 4).
Where one stream has not learnt the handshake cue, its Q(s, handshake) is the same low value in every state,
and that constant outweighs the other stream's offers: on learncheck at 2,000 steps a day the depth stream alone
offered a hand at 80 % of the held-out ready steps and the fused policy at none (README "A blind stream's
veto"). The robot can see which stream is blind without any label: its own memory holds the handshakes it
offered and whether each was taken (the reward, paper V-C). At the end of a learn day each stream's online
network scores them: the AUC of its step-8 Q(s, handshake) on the centre crop, successes against failures
(0.5: blind), and its fusion weight is max(0, 2 AUC - 1), the Gini coefficient of that ranking (0 for a blind
stream, 1 for a perfect one). Fixed before it was measured and not tuned: no test step is read.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mdarqn_cli.constants import HANDSHAKE
from mdarqn_cli.evaluation.metrics import rank_auc


def weight_from_auc(auc: float | None) -> float:
    """max(0, 2 AUC - 1); 0 where the AUC is undefined (no success or no failure in memory)."""
    return 0.0 if auc is None else max(0.0, 2.0 * float(auc) - 1.0)


def stream_reliability(agent, memory, depth_max_mm: int, batch_size: int = 25) -> dict[str, dict[str, Any]]:
    """Each stream's {"auc", "weight", "handshakes", "successes"} on the memory's handshake experiences
    (`ReplayMemory.handshakes`), scored by the agent's online networks on centre crops (`agent.q_values`)."""
    rows = memory.handshakes()
    scores: dict[str, list[np.ndarray]] = {s: [] for s in agent.streams}
    for lo in range(0, len(rows), batch_size):
        chunk = rows[lo:lo + batch_size]
        obs = {s: np.stack([memory.frames(k, i, s) for k, i, _ in chunk]) for s in agent.streams}
        _, q, _ = agent.q_values(obs, depth_max_mm=depth_max_mm)
        for s in agent.streams:
            scores[s].append(q[s][:, HANDSHAKE])
    ok = [succeeded for _, _, succeeded in rows]
    out = {}
    for s in agent.streams:
        auc = rank_auc(np.concatenate(scores[s]), ok) if rows else None
        out[s] = {"auc": auc, "weight": weight_from_auc(auc), "handshakes": len(rows), "successes": int(sum(ok))}
    return out
