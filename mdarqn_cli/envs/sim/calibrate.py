"""Calibration of the simulated world against the real campaign (issue 3; FACTS.md, released histories).

Three fixed policies act on held-out seeds and we count their handshake ratio (successes / attempts):

- `cyclic`: wait, look, wave, handshake in turn, as the real robot did on days 1-3 (days 1-2 measured
  0.17 and 0.24): the world should give it 0.15-0.30;
- `oracle`: the oracle's best action: 0.8 or more, i.e. the world is learnable from its hidden state;
- `always_handshake`: far below the oracle, i.e. timing matters.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

from mdarqn_cli.constants import HANDSHAKE, N_ACTIONS
from mdarqn_cli.envs.sim.config import SimConfig

POLICIES: tuple[str, ...] = ("cyclic", "oracle", "always_handshake")
#: Held-out world seeds start here, far from the small seeds that tests and campaigns use.
HELD_OUT_BASE = 900_000


@dataclass(frozen=True)
class PolicyResult:
    """How one fixed policy fared."""

    policy: str
    steps: int
    attempts: int
    successes: int

    @property
    def ratio(self) -> float:
        """Handshake ratio: successful handshakes / handshake attempts (0 without attempts)."""
        return self.successes / self.attempts if self.attempts else 0.0

    def to_dict(self) -> dict:
        """Plain dict for --json output."""
        return {**asdict(self), "ratio": self.ratio}


def _chooser(policy: str) -> Callable[[int, dict], int]:
    if policy == "cyclic":
        return lambda t, info: t % N_ACTIONS
    if policy == "oracle":
        return lambda t, info: int(info["oracle"]["best"])
    if policy == "always_handshake":
        return lambda t, info: HANDSHAKE
    raise ValueError(f"unknown policy {policy!r} (known: {', '.join(POLICIES)})")


def held_out_seeds(n: int, seed: int = 0) -> list[int]:
    """The n held-out world seeds of calibration run `seed`."""
    return [HELD_OUT_BASE + 1000 * int(seed) + k for k in range(n)]


def handshake_ratio(policy: str, steps: int, seeds: Sequence[int], config: SimConfig | None = None,
                    failure_penalty: float = 0.1, render: bool = False) -> PolicyResult:
    """Run `policy` for `steps` decisions in all, split evenly over `seeds` (each world reset with its
    seed, then redrawn whenever a scene ends). Rendering is off by default: outcomes do not depend on it."""
    from mdarqn_cli.envs.sim.env import SocialInteractionEnv

    if steps < 1 or not seeds:
        raise ValueError("handshake_ratio needs at least one step and one seed")
    choose = _chooser(policy)
    env = SocialInteractionEnv(config, failure_penalty, render=render)
    attempts = successes = done = 0
    try:
        for k, seed in enumerate(seeds):
            quota = steps // len(seeds) + (1 if k < steps % len(seeds) else 0)
            _, info = env.reset(seed=int(seed))
            for t in range(quota):
                _, _, _, truncated, info = env.step(choose(t, info))
                outcome = info["outcome"]["handshake"]
                attempts += outcome is not None
                successes += outcome == "success"
                done += 1
                if truncated:
                    _, info = env.reset()
    finally:
        env.close()
    return PolicyResult(policy=policy, steps=done, attempts=attempts, successes=successes)


def calibrate(steps: int, seed: int = 0, n_seeds: int = 8, config: SimConfig | None = None,
              policies: Sequence[str] = POLICIES) -> list[PolicyResult]:
    """Each policy on the same held-out seeds."""
    seeds = held_out_seeds(n_seeds, seed)
    return [handshake_ratio(p, steps, seeds, config) for p in policies]
