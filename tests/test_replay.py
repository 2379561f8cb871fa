"""Replay memory (DESIGN.md section 4): experiences, capacity, uniform rows, crops shared by s and s'."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mdarqn_cli.data.augment import AugmentationPlan, make_plan
from mdarqn_cli.data.logs import InteractionLogWriter
from mdarqn_cli.data.replay import ReplayMemory
from mdarqn_cli.errors import DataError

YY, XX = np.mgrid[0:240, 0:320]
DEPTH_PATTERN = (XX * 100 + YY).astype(np.uint16)  # each pixel says where it is: 100 x + y


def write_log(path: Path, day: int, episodes: list[int], depth_only: bool = False,
              greedy: list[bool] | None = None) -> None:
    """One log; step i's grey frame k is the constant (8 i + k) mod 256, so s and s' are told apart. Every
    action is logged as exploratory unless `greedy` gives each step's flag."""
    with InteractionLogWriter(path, {"day": str(day)}) as w:
        for i, ep in enumerate(episodes):
            gray = np.stack([np.full((240, 320), (8 * i + k) % 256, np.uint8) for k in range(8)])
            depth = np.stack([DEPTH_PATTERN] * 8)
            w.write_step({"day": day, "step": i, "episode": ep, "action": i % 4,
                          "greedy": bool(greedy[i]) if greedy is not None else False,
                          "reward": float(i) / 10, "logged_only": False},
                         None if depth_only else gray, depth)


def centre_plan(n: int) -> AugmentationPlan:
    return make_plan(np.arange(n), augment=False, rng=np.random.default_rng(0))


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("replay")
    paths = {"a": d / "day1.mcap", "b": d / "day2.mcap", "depth": d / "depth.mcap"}
    write_log(paths["a"], 1, [0] * 6 + [1] * 4)  # experiences 0-4 and 6-8 (5 and 9 end an episode)
    write_log(paths["b"], 2, [0] * 5)  # experiences 0-3
    write_log(paths["depth"], 3, [0] * 3, depth_only=True)
    return paths


def test_experiences_never_cross_episode_or_day(logs: dict[str, Path]) -> None:
    mem = ReplayMemory(capacity=100)
    mem.add_day(logs["a"], centre_plan(10))
    steps = sorted(mem.rows(np.arange(len(mem)))["step"].tolist())
    assert len(mem) == 8 and steps == [0, 1, 2, 3, 4, 6, 7, 8]
    mem.add_day(logs["b"], centre_plan(5))
    info = mem.rows(np.arange(len(mem)))
    assert len(mem) == 12 and info["step"][info["log"] == 1].tolist() == [0, 1, 2, 3]


def test_capacity_keeps_most_recent_experiences(logs: dict[str, Path]) -> None:
    mem = ReplayMemory(capacity=6)
    mem.add_day(logs["a"], make_plan(np.arange(10), augment=True, rng=np.random.default_rng(1)))
    assert len(mem) == 12  # 6 experiences x 2 variants
    mem.add_day(logs["b"], make_plan(np.arange(5), augment=True, rng=np.random.default_rng(2)))
    info = mem.rows(np.arange(len(mem)))
    # The 6 newest: day 2's four, then day 1's last two (7, 8).
    kept = sorted(set(zip(info["log"].tolist(), info["step"].tolist(), strict=True)))
    assert kept == [(0, 7), (0, 8), (1, 0), (1, 1), (1, 2), (1, 3)] and len(mem) == 12


def test_sampling_is_uniform_and_seeded(logs: dict[str, Path]) -> None:
    mem = ReplayMemory()
    mem.add_day(logs["a"], centre_plan(10))
    a = mem.sample(8000, np.random.default_rng(5))
    assert np.array_equal(a, mem.sample(8000, np.random.default_rng(5)))
    counts = np.bincount(a, minlength=len(mem))
    assert counts.shape == (8,) and a.min() >= 0
    chi2 = float(((counts - 1000.0) ** 2 / 1000.0).sum())
    assert chi2 < 24.3  # chi-square, 7 degrees of freedom, p = 0.001


def test_batch_shares_crop_and_mirror_between_s_and_s_next(logs: dict[str, Path]) -> None:
    plan = AugmentationPlan(step=np.array([2, 2, 7]), x0=np.array([0, 122, 61]), y0=np.array([42, 0, 21]),
                            mirror=np.array([False, True, False]))
    mem = ReplayMemory()
    mem.add_day(logs["a"], plan)
    b = mem.batch(np.array([0, 1, 2, 1]))
    assert b["a"].tolist() == [2, 2, 3, 2] and b["a"].dtype == np.int64
    assert b["r"].dtype == np.float32 and np.allclose(b["r"], [0.2, 0.2, 0.7, 0.2])
    for key, dtype in (("s_gray", np.uint8), ("s_next_gray", np.uint8), ("s_depth", np.uint16),
                       ("s_next_depth", np.uint16)):
        assert b[key].shape == (4, 8, 198, 198) and b[key].dtype == dtype
    k = np.arange(8)
    assert np.all(b["s_gray"][0] == (8 * 2 + k)[:, None, None])
    assert np.all(b["s_next_gray"][0] == (8 * 3 + k)[:, None, None])
    assert np.all(b["s_next_gray"][2] == (8 * 8 + k)[:, None, None])
    c = np.arange(198)
    # Row 0: box (0, 42), not mirrored: pixel (r, c) came from (42 + r, c).
    assert np.array_equal(b["s_depth"][0, 5], 100 * c[None, :] + (42 + c)[:, None])
    # Row 1: box (122, 0), mirrored: column c came from 122 + 197 - c, in s and s' alike.
    want = 100 * (122 + 197 - c)[None, :] + c[:, None]
    assert np.array_equal(b["s_depth"][1, 0], want) and np.array_equal(b["s_next_depth"][1, 7], want)


def test_depth_only_logs_and_missing_modalities(logs: dict[str, Path]) -> None:
    mem = ReplayMemory()
    mem.add_day(logs["depth"], centre_plan(3))
    b = mem.batch(np.array([0, 1]), modalities=("depth",))
    assert set(b) == {"a", "r", "s_depth", "s_next_depth"}
    with pytest.raises(DataError, match="no gray frames"):
        mem.batch(np.array([0]))


def test_plan_outside_the_log_is_rejected(logs: dict[str, Path]) -> None:
    mem = ReplayMemory()
    with pytest.raises(DataError, match="outside the day's 5 steps"):
        mem.add_day(logs["b"], centre_plan(6))
    with pytest.raises(DataError, match="empty"):
        mem.sample(1, np.random.default_rng(0))


def test_handshake_outcomes_count_the_experiences_in_memory(tmp_path: Path) -> None:
    """Successful (+1) and failed handshakes among the experiences kept, hand-counted: a day's last step has no
    successor, so it is not an experience, and capacity drops the oldest."""
    actions = [3, 3, 0, 3, 1, 3, 3, 3]
    rewards = [1.0, -1.0, 0.0, 1.0, 0.0, -1.0, 1.0, 1.0]  # step 7 (a success) ends the day: no experience
    path = tmp_path / "hs.mcap"
    depth = np.stack([DEPTH_PATTERN] * 8)
    with InteractionLogWriter(path, {"day": "1"}) as w:
        for i, (a, r) in enumerate(zip(actions, rewards, strict=True)):
            w.write_step({"day": 1, "step": i, "episode": 0, "action": a, "greedy": False, "reward": r,
                          "logged_only": False}, None, depth)
    mem = ReplayMemory(capacity=100)
    mem.add_day(path, centre_plan(8))
    assert mem.handshake_outcomes() == (3, 2)  # steps 0, 3, 6 succeed; 1, 5 fail
    small = ReplayMemory(capacity=3)  # experiences 4, 5, 6 remain
    small.add_day(path, make_plan(np.arange(8), augment=True, rng=np.random.default_rng(0)))
    assert small.handshake_outcomes() == (1, 1) and small.n_experiences == 3 and len(small) == 6
