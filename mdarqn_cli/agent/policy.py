"""Epsilon-greedy action selection on the fused Q-values (paper V-D; DESIGN.md section 4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mdarqn_cli.config import EXPLORATIONS

__all__ = ["EXPLORATIONS", "EpsilonSchedule", "epsilon_greedy", "greedy_action", "turn_action"]

#: The first word of the seed of a turn's order under "shuffled" exploration (no other stream starts with it).
SHUFFLED_TURNS_BASE = 4_040_404


@dataclass(frozen=True)
class EpsilonSchedule:
    """epsilon(step) = start + (end - start) * min(step, anneal_steps) / anneal_steps.

    `step` counts interaction steps across the whole campaign (not per day): 1.0 at 0, 0.55 at 14,000,
    0.1 from 28,000 on.
    """

    start: float = 1.0
    end: float = 0.1
    anneal_steps: int = 28000

    def __call__(self, step: int) -> float:
        if step < 0:
            raise ValueError(f"epsilon schedule: negative step {step}")
        if self.anneal_steps <= 0:
            return float(self.end)
        frac = min(step, self.anneal_steps) / self.anneal_steps
        return float(self.start + (self.end - self.start) * frac)


def greedy_action(q: np.ndarray, rng: np.random.Generator) -> int:
    """argmax of q [4], ties broken uniformly at random (a draw from `rng` only when there is a tie)."""
    q = np.asarray(q, dtype=np.float64)
    best = np.flatnonzero(q == q.max())
    return int(best[0]) if best.size == 1 else int(rng.choice(best))


def epsilon_greedy(q_fused: np.ndarray, epsilon: float, rng: np.random.Generator,
                   cycle_step: int | None = None) -> tuple[int, bool]:
    """(action, greedy): with probability epsilon an exploratory action (greedy False), else the greedy action
    on q_fused [4] with random tie-breaking (greedy True). Always one uniform draw first. The exploratory action
    is uniformly random (a second draw), or with `cycle_step` given, action `cycle_step mod 4` (no second draw:
    `EXPLORATIONS`' "cyclic")."""
    q = np.asarray(q_fused).reshape(-1)
    if rng.random() < epsilon:
        if cycle_step is not None:
            return int(cycle_step) % q.shape[0], False
        return int(rng.integers(q.shape[0])), False
    return greedy_action(q, rng), True


def turn_action(exploration: str, t: int, key: tuple[int, ...] = ()) -> int | None:
    """The action an exploratory step t of the day takes when exploring in turns, or None for the paper's uniform
    draw (`EXPLORATIONS`). "cyclic": t mod 4 (wait, look, wave, handshake). "shuffled": position t mod 4 of turn
    t // 4's order, a permutation of the four actions seeded by (`SHUFFLED_TURNS_BASE`, *key, t // 4), so a turn's
    order is the same whichever worker or resumed process draws it, and the acting generator is never drawn."""
    if exploration == "cyclic":
        return t % 4
    if exploration == "shuffled":
        return int(np.random.default_rng([SHUFFLED_TURNS_BASE, *key, t // 4]).permutation(4)[t % 4])
    if exploration == "uniform":
        return None
    raise ValueError(f"exploration must be one of {EXPLORATIONS}, got {exploration!r}")
