"""`learn.n_step` (a named deviation, issue 11): n-step returns in eq. 1's target.

Expectations are hand-computed from the test log's rewards (step i's reward is i / 10, its action i mod 4) and
from the n-step return's definition, y = sum_{k<m} gamma^k r'_{i+k} + gamma^m max_a' Q_target(s_{i+m}), with m
stopping at the end of an episode; the one-step path stays the paper's eq. 1 bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mdarqn_cli.agent.agent import DualStreamAgent
from mdarqn_cli.agent.day import LearningDay, TargetCache, minibatch
from mdarqn_cli.agent.learner import StreamLearner, n_step_return
from mdarqn_cli.agent.networks import MDQNStream
from mdarqn_cli.data.augment import make_plan
from mdarqn_cli.data.replay import ReplayMemory
from tests.test_learner import BiasQ
from tests.test_replay import write_log


@pytest.fixture(scope="module")
def memory(tmp_path_factory: pytest.TempPathFactory) -> ReplayMemory:
    path = tmp_path_factory.mktemp("nstep") / "day1.mcap"
    write_log(path, 1, [0] * 7 + [1] * 5)  # experiences 0-5 and 7-10 (steps 6 and 11 end an episode)
    mem = ReplayMemory(capacity=100)
    mem.add_day(path, make_plan(np.arange(12), augment=False, rng=np.random.default_rng(0)))
    yield mem
    mem.close()


def _row(memory: ReplayMemory, step: int) -> int:
    return int(np.flatnonzero(memory.rows(np.arange(len(memory)))["step"] == step)[0])


def test_the_next_steps_stop_at_the_episode_end(memory: ReplayMemory) -> None:
    rows = np.array([_row(memory, s) for s in (0, 4, 5, 9)])
    got = memory.n_step(rows, 3)
    # step 0: steps 0, 1, 2; step 4: 4, 5 (5 is the episode's last experience: s' = step 6); step 5: itself only;
    # step 9: 9, 10 (s' = step 11, the episode's last step)
    assert got["n_steps"].tolist() == [3, 2, 1, 2]
    np.testing.assert_array_equal(got["r_seq"], np.array([[0.0, 0.1, 0.2], [0.4, 0.5, 0.0], [0.5, 0.0, 0.0],
                                                          [0.9, 1.0, 0.0]], np.float32))
    assert got["a_seq"].tolist() == [[0, 1, 2], [0, 1, 0], [1, 0, 0], [1, 2, 0]]
    # the batch's s' is the state the return bootstraps from, step i + m: its first grey frame is 8 (i + m) mod 256
    b = memory.batch(rows, ("gray",), parts=("s_next",), n_step=3)
    assert b["s_next_gray"][:, 0, 0, 0].tolist() == [24, 48, 48, 88]
    assert memory.batch(rows, ("gray",), parts=("s_next",))["s_next_gray"][:, 0, 0, 0].tolist() == [8, 40, 48, 80]
    with pytest.raises(ValueError):
        memory.n_step(rows, 0)


#: One episode of 8 steps (experiences 0-6); steps 0, 3 and 7 explored, the others greedy.
CUT_GREEDY = [False, True, True, False, True, True, True, False]


@pytest.fixture(scope="module")
def cut_memory(tmp_path_factory: pytest.TempPathFactory) -> ReplayMemory:
    path = tmp_path_factory.mktemp("nstepcut") / "day1.mcap"
    write_log(path, 1, [0] * 8, greedy=CUT_GREEDY)
    mem = ReplayMemory(capacity=100)
    mem.add_day(path, make_plan(np.arange(8), augment=False, rng=np.random.default_rng(0)))
    yield mem
    mem.close()


def test_the_cut_stops_before_an_exploratory_step(cut_memory: ReplayMemory) -> None:
    """`learn.n_step_cut` exploratory (Watkins's cut), n = 3, by hand: step 0 sums steps 0-2 (1 and 2 greedy);
    step 1 stops before step 3 (explored): m = 2; step 2 likewise: m = 1; step 3 sums 3-5 (its own action may be
    exploratory); step 5 stops at the episode's end (m = 2); step 6 is its last experience (m = 1). Without the
    cut steps 1 and 2 sum three steps."""
    rows = np.array([_row(cut_memory, s) for s in (0, 1, 2, 3, 5, 6)])
    assert cut_memory.n_step(rows, 3, "exploratory")["n_steps"].tolist() == [3, 2, 1, 3, 2, 1]
    assert cut_memory.n_step(rows, 3)["n_steps"].tolist() == [3, 3, 3, 3, 2, 1]
    np.testing.assert_array_equal(cut_memory.n_step(rows[1:3], 3, "exploratory")["r_seq"],
                                  np.array([[0.1, 0.2, 0.0], [0.2, 0.0, 0.0]], np.float32))
    # s' is step i + m: grey frame 8 (i + m) for steps 1 and 2 is step 3's, 24
    b = cut_memory.batch(rows[1:3], ("gray",), parts=("s_next",), n_step=3, n_step_cut="exploratory")
    assert b["s_next_gray"][:, 0, 0, 0].tolist() == [24, 24]
    with pytest.raises(ValueError, match="cut"):
        cut_memory.n_step(rows, 3, "greedy")


def test_a_day_with_the_cut_learns_from_other_targets(cut_memory: ReplayMemory) -> None:
    """The same seeded day with and without the cut: the losses differ (steps 1 and 2's returns do), and each
    update's cached bootstrap values are the target's max over the cut return's s_{i+m}."""
    def day(cut: str) -> tuple[LearningDay, list[float]]:
        agent = DualStreamAgent(model="mdqn", seed=4, precision="fp32", streams=("depth",))
        d = LearningDay(agent, cut_memory, passes=3, mini_buffer=7, minibatch=7, rng=np.random.default_rng(2),
                        depth_max_mm=4000, prefetch=False, n_step=3, n_step_cut=cut)
        return d, [out["depth"]["td_loss"] for out in d.run()]

    cut, cut_losses = day("exploratory")
    _, plain_losses = day("none")
    assert cut_losses != plain_losses
    ref = MDQNStream()
    ref.load_state_dict(cut.agent.learners["depth"].target.state_dict())
    rows = np.arange(len(cut_memory))
    nxt = cut_memory.batch(rows, ("depth",), parts=("s_next",), depth_max_mm=4000, n_step=3, n_step_cut="exploratory")
    with torch.no_grad():
        want = ref(torch.from_numpy(nxt["s_next_depth"])).q.max(dim=-1).values.numpy()
    np.testing.assert_allclose(cut.cache.get("depth", rows), want, rtol=1e-6, atol=1e-7)
    with pytest.raises(ValueError, match="n_step_cut"):
        LearningDay(cut.agent, cut_memory, passes=1, mini_buffer=2, minibatch=1, rng=np.random.default_rng(0),
                    depth_max_mm=4000, n_step=3, n_step_cut="all")


def test_n_step_return_by_hand() -> None:
    # gamma 0.5, cost 0.25 on looks and waves. Row 1: rewards 1, 0, 2 after wait, look, handshake, m = 3:
    # G = 1 + 0.5 (0 - 0.25) + 0.25 x 2 = 1.375, discount 0.125. Row 2: m = 1, a wave with reward 0: G = -0.25,
    # discount 0.5 (entries past m are ignored).
    r = torch.tensor([[1.0, 0.0, 2.0], [0.0, 9.0, 9.0]])
    a = torch.tensor([[0, 1, 3], [2, 3, 3]])
    g, discount = n_step_return(r, a, torch.tensor([3, 1]), 0.5, 0.25)
    torch.testing.assert_close(g, torch.tensor([1.375, -0.25]))
    torch.testing.assert_close(discount, torch.tensor([0.125, 0.5]))


def test_the_learner_regresses_on_the_n_step_target() -> None:
    """BiasQ at 0 except max_a' Q_target = 2 at both steps: y = G + gamma^m x 2; with gamma 0.5, the rows of
    `test_n_step_return_by_hand`: y = 1.375 + 0.25 = 1.625 and -0.25 + 1 = 0.75, summed Huber over 2 time steps
    2 x ((1.625 - 0.5) + 0.5 x 0.75^2) = 2.8125."""
    learner = StreamLearner(BiasQ([[0.0] * 4, [0.0] * 4]), gamma=0.5, gesture_cost=0.25)
    batch = {"s": torch.zeros(2, 1), "a": torch.tensor([0, 2]), "r": torch.tensor([1.0, 0.0]),
             "q_next_max": torch.full((2, 2), 2.0), "r_seq": torch.tensor([[1.0, 0.0, 2.0], [0.0, 9.0, 9.0]]),
             "a_seq": torch.tensor([[0, 1, 3], [2, 3, 3]]), "n_steps": torch.tensor([3, 1])}
    assert learner.update(batch)["td_loss"] == pytest.approx(2.8125)


def test_a_day_with_n_step_bootstraps_from_step_i_plus_m(memory: ReplayMemory) -> None:
    """A learning day with n = 3: each update's cached bootstrap values are the target network's max over
    s_{i+m} (recomputed here from the frames of step i + m), and the losses differ from the one-step day's."""
    agent = DualStreamAgent(model="mdqn", seed=4, precision="fp32", streams=("depth",))
    day = LearningDay(agent, memory, passes=2, mini_buffer=10, minibatch=5, rng=np.random.default_rng(2),
                      depth_max_mm=4000, prefetch=True, n_step=3)
    ref = MDQNStream()
    ref.load_state_dict(agent.learners["depth"].target.state_dict())
    losses = []
    for out in day.run():
        k = (out["update"] - 1) % day.per_pass
        rows = day.rows[k * 5:(k + 1) * 5]
        nxt = memory.batch(rows, ("depth",), parts=("s_next",), depth_max_mm=4000, n_step=3)
        with torch.no_grad():
            want = ref(torch.from_numpy(nxt["s_next_depth"])).q.max(dim=-1).values.numpy()
        np.testing.assert_allclose(day.cache.get("depth", rows), want, rtol=1e-6, atol=1e-7)
        losses.append(out["depth"]["td_loss"])
    one = DualStreamAgent(model="mdqn", seed=4, precision="fp32", streams=("depth",))
    plain = LearningDay(one, memory, passes=2, mini_buffer=10, minibatch=5, rng=np.random.default_rng(2),
                        depth_max_mm=4000, prefetch=True)
    assert [out["depth"]["td_loss"] for out in plain.run()] != losses
    with pytest.raises(ValueError):
        LearningDay(agent, memory, passes=1, mini_buffer=2, minibatch=1, rng=np.random.default_rng(0),
                    depth_max_mm=4000, n_step=0)


def test_n_step_one_is_the_papers_update(memory: ReplayMemory) -> None:
    """`minibatch(..., n_step=1)` carries no n-step arrays, so the update is eq. 1's as before."""
    agent = DualStreamAgent(model="mdqn", seed=1)
    b = minibatch(memory, agent, TargetCache(len(memory), ["gray", "depth"]), np.array([0, 1]), ["gray", "depth"],
                  4000, n_step=1)
    assert "r_seq" not in b["gray"]


def test_the_key_is_validated_fingerprinted_and_named() -> None:
    from mdarqn_cli.config import ConfigError, resolve
    from mdarqn_cli.protocol.stages.learn import config_slice

    assert "n_step" not in config_slice(resolve(None), 1)["learn"]  # campaigns before the key keep their print
    assert config_slice(resolve(None, overrides=["learn.n_step=4"]), 1)["learn"]["n_step"] == 4
    with pytest.raises(ConfigError, match="learn.n_step"):
        resolve(None, overrides=["learn.n_step=0"])
    assert "n_step_cut" not in config_slice(resolve(None, overrides=["learn.n_step=4"]), 1)["learn"]
    cut = resolve(None, overrides=["learn.n_step=4", "learn.n_step_cut=exploratory"])
    assert config_slice(cut, 1)["learn"]["n_step_cut"] == "exploratory"
    with pytest.raises(ConfigError, match="learn.n_step_cut"):
        resolve(None, overrides=["learn.n_step_cut=greedy"])


def test_reward_probe_entries_by_hand() -> None:
    """The perfect-perception learner's n-step entries: (s, a, G, s_{i+m}, gamma^m), m stopping where the scene
    does not continue; n = 1 keeps eq. 1's (s, a, r, s')."""
    from mdarqn_cli.evaluation.reward_probe import fitted_q, n_step_entries

    steps = [((1,), 1, 0.0, (2,), True), ((2,), 3, 1.0, (3,), False), ((4,), 0, 0.5, (5,), True),
             ((5,), 0, 0.25, (6,), True)]
    assert n_step_entries(steps, 1, 0.5) == [s[:4] for s in steps]
    assert n_step_entries(steps, 3, 0.5) == [((1,), 1, 0.5, (3,), 0.25), ((2,), 3, 1.0, (3,), 0.5),
                                            ((4,), 0, 0.625, (6,), 0.25), ((5,), 0, 0.25, (6,), 0.5)]
    # fitted Q uses each entry's own discount: Q(1, L) = 0.5 + 0.25 x max target(3) = 0.5 + 0.25 x 4 = 1.5
    q = fitted_q(n_step_entries(steps, 3, 0.5), {(3,): np.array([4.0, 0.0, 0.0, 0.0])}, gamma=0.5)
    assert q[(1,)][1] == pytest.approx(1.5)
    # cut before an exploratory step (the last one here): step 2's return stops at itself, the others are as above
    cut = n_step_entries(steps, 3, 0.5, greedy=[False, True, True, False])
    assert cut == [((1,), 1, 0.5, (3,), 0.25), ((2,), 3, 1.0, (3,), 0.5), ((4,), 0, 0.5, (5,), 0.5),
                   ((5,), 0, 0.25, (6,), 0.5)]


def test_reward_probe_explores_in_turn_as_the_campaign() -> None:
    """With `policy.exploration` cyclic and epsilon 1 every collected step is exploratory and takes action t mod 4,
    t the day's step index: exactly one handshake per 4 steps (9 of 38: t = 3, 7, ..., 35), on every day."""
    from mdarqn_cli.config import resolve
    from mdarqn_cli.evaluation.reward_probe import run_once

    sets = ["days=2", "collect.steps_per_day=[38]", "evaluate.test_steps=8", "evaluate.live_steps=4",
            "policy.epsilon_end=1.0", "collect.episode_steps=25"]
    cyclic = run_once(resolve("learncheck", overrides=[*sets, "policy.exploration=cyclic"]), test_steps=8)
    assert [d["collected_offered"] for d in cyclic["days"]] == [9, 9]
    uniform = run_once(resolve("learncheck", overrides=sets), test_steps=8)
    assert [d["collected_offered"] for d in uniform["days"]] != [9, 9]  # a uniform draw (seeded): 10 and 11 here
