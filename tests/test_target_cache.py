"""The learn stage's input path (issue 6): fused crop-and-scale, s' decoded once, target values cached.

Expectations are independent of the code under test: hand-computed pixel values, and the learner's own
uncached update (y recomputed from s' every time, the update as first written) as the reference.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mdarqn_cli.agent.agent import DualStreamAgent
from mdarqn_cli.agent.day import LearningDay, TargetCache, minibatch
from mdarqn_cli.agent.networks import MDQNStream
from mdarqn_cli.data.augment import make_plan, scale_into, to_network_input
from mdarqn_cli.data.replay import ReplayMemory
from tests.test_replay import write_log


def to_stream_batches(raw: dict[str, np.ndarray], streams: list[str], depth_max_mm: int) -> dict[str, dict]:
    """The learn stage's batches as first written (the reference): raw crops of s and s' scaled per stream."""
    a = torch.from_numpy(np.asarray(raw["a"], dtype=np.int64))
    r = torch.from_numpy(np.asarray(raw["r"], dtype=np.float32))
    return {m: {"s": torch.from_numpy(to_network_input(raw[f"s_{m}"], m, depth_max_mm)),
                "s_next": torch.from_numpy(to_network_input(raw[f"s_next_{m}"], m, depth_max_mm)),
                "a": a, "r": r} for m in streams}


def test_scale_into_hand_values() -> None:
    gray = np.array([[0, 51, 255]], np.uint8)
    depth = np.array([[0, 2000, 4000, 65535]], np.uint16)
    g, d = np.empty(gray.shape, np.float32), np.empty(depth.shape, np.float32)
    scale_into(g, gray, "gray", 4000)
    scale_into(d, depth, "depth", 4000)
    assert g.tolist() == [[0.0, np.float32(51) * np.float32(1 / 255), 1.0]]
    assert d.tolist() == [[0.0, 0.5, 1.0, 1.0]]  # beyond depth_max_mm saturates at 1
    with pytest.raises(ValueError):
        scale_into(g, gray, "rgb", 4000)


@pytest.fixture(scope="module")
def memory(tmp_path_factory: pytest.TempPathFactory) -> ReplayMemory:
    path = tmp_path_factory.mktemp("cache") / "day1.mcap"
    write_log(path, 1, [0] * 7 + [1] * 5)  # 10 experiences (steps 6 and 11 end an episode)
    mem = ReplayMemory(capacity=100)
    mem.add_day(path, make_plan(np.arange(12), augment=True, rng=np.random.default_rng(3)))
    yield mem
    mem.close()


def test_network_input_batch_equals_raw_crops_scaled(memory: ReplayMemory) -> None:
    rows = np.array([0, 5, 5, 11, 2])
    raw = memory.batch(rows)
    ref = to_stream_batches(raw, ["gray", "depth"], 4000)
    fast = memory.batch(rows, depth_max_mm=4000)
    for m in ("gray", "depth"):
        for part in ("s", "s_next"):
            assert fast[f"{part}_{m}"].dtype == np.float32
            assert np.array_equal(fast[f"{part}_{m}"], ref[m][part].numpy())
    only_s = memory.batch(rows, parts=("s",))
    assert set(only_s) == {"a", "r", "s_gray", "s_depth"}
    with pytest.raises(ValueError):
        memory.batch(rows, parts=("s_prev",))


def test_cache_computes_each_row_once_and_gives_the_uncached_update(memory: ReplayMemory) -> None:
    """Two agents from the same seed: one updated as first written (s' every time), one from the cache;
    the same losses and the same weights after repeated rows, and each row's target computed once."""
    torch.manual_seed(0)
    plain, cached = (DualStreamAgent(model="mdqn", seed=4, precision="fp32") for _ in range(2))
    cache = TargetCache(len(memory), ["gray", "depth"])
    calls: list[int] = []
    orig = cached.target_max_q
    cached.target_max_q = lambda m, s: (calls.append(s.shape[0]), orig(m, s))[1]  # count target passes
    rng = np.random.default_rng(7)
    for _ in range(6):
        rows = rng.integers(0, len(memory), 6)
        want = plain.update(to_stream_batches(memory.batch(rows), ["gray", "depth"], 4000))
        got = cached.update(minibatch(memory, cached, cache, rows, ["gray", "depth"], 4000))
        for m in ("gray", "depth"):
            assert got[m]["td_loss"] == pytest.approx(want[m]["td_loss"], rel=1e-5, abs=1e-6)
    for m in ("gray", "depth"):
        for p, q in zip(plain.learners[m].online.parameters(), cached.learners[m].online.parameters(),
                        strict=True):
            torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6)
    assert sum(calls) == 2 * int(cache.known.sum())  # two streams, each distinct row once
    assert int(cache.known.sum()) < 36  # 36 draws over 20 rows repeat some


def test_cache_round_trips_and_rejects_another_memory(memory: ReplayMemory) -> None:
    cache = TargetCache(len(memory), ["gray"])
    cache.fill(np.array([1, 3]), "gray", np.array([[1.0, 2.0], [3.0, 4.0]], np.float32))
    cache.mark(np.array([1, 3]))
    back = TargetCache(len(memory), ["gray"])
    back.load(cache.tensors())
    assert back.missing(np.array([3, 1, 2, 2])).tolist() == [2]
    assert back.get("gray", np.array([3, 1])).tolist() == [[3.0, 4.0], [1.0, 2.0]]
    with pytest.raises(ValueError):
        TargetCache(len(memory) + 1, ["gray"]).load(cache.tensors())
    older = TargetCache(len(memory), ["gray"])  # a checkpoint written before the cache existed: start empty
    older.load({})
    assert not older.known.any()


def test_gamma_zero_needs_no_successor(memory: ReplayMemory) -> None:
    agent = DualStreamAgent(model="mdqn", gamma=0.0, seed=1)
    cache = TargetCache(len(memory), ["gray", "depth"])
    batch = minibatch(memory, agent, cache, np.array([0, 1]), ["gray", "depth"], 4000)
    assert "q_next_max" not in batch["gray"] and not cache.known.any()
    agent.update(batch)


def _day(memory: ReplayMemory, prefetch: bool) -> tuple[list[float], dict[str, torch.Tensor], int]:
    agent = DualStreamAgent(model="mdqn", seed=9, precision="fp32")
    day = LearningDay(agent, memory, passes=3, mini_buffer=10, minibatch=5, rng=np.random.default_rng(11),
                      depth_max_mm=4000, prefetch=prefetch)
    losses = [out["gray"]["td_loss"] for out in day.run()]
    return losses, agent.state(), int(day.cache.known.sum())


def test_prefetch_changes_nothing(memory: ReplayMemory) -> None:
    """The day's loop with the prefetch thread and without: the same losses and bit-identical state."""
    a, b = _day(memory, True), _day(memory, False)
    assert len(a[0]) == 6 and a[0] == b[0] and a[2] == b[2]
    assert a[1].keys() == b[1].keys() and all(torch.equal(a[1][k], b[1][k]) for k in a[1])


def test_a_checkpoint_of_another_memory_is_refused_in_one_line(memory: ReplayMemory, tmp_path) -> None:
    from mdarqn_cli.errors import DataError
    from mdarqn_cli.protocol.stages.learn import restore_checkpoint, save_checkpoint

    day = LearningDay(DualStreamAgent(model="mdqn", seed=2), memory, passes=2, mini_buffer=4, minibatch=2,
                      rng=np.random.default_rng(1), depth_max_mm=4000)
    minibatch(memory, day.agent, day.cache, np.array([0, 3]), ["gray", "depth"], 4000)
    day.updates, day.rows = 3, np.array([0, 3])
    path = tmp_path / "work" / "checkpoint.safetensors"
    path.parent.mkdir()
    save_checkpoint(path, day, 17)
    back = LearningDay(DualStreamAgent(model="mdqn", seed=2), memory, passes=2, mini_buffer=4, minibatch=2,
                       rng=np.random.default_rng(5), depth_max_mm=4000)
    assert restore_checkpoint(path, back) == 17
    assert back.updates == 3 and back.rows.tolist() == [0, 3] and back.cache.known.tolist() == day.cache.known.tolist()
    assert back.rng.bit_generator.state == day.rng.bit_generator.state
    smaller = LearningDay(DualStreamAgent(model="mdqn", seed=2), memory, passes=2, mini_buffer=4, minibatch=2,
                          rng=np.random.default_rng(5), depth_max_mm=4000)
    smaller.cache = TargetCache(len(memory) - 1, ["gray", "depth"])
    with pytest.raises(DataError, match="not this day's"):
        restore_checkpoint(path, smaller)


def _online(agent: DualStreamAgent) -> dict[str, torch.Tensor]:
    return {f"{m}.{k}": v.detach().clone() for m, lr in agent.learners.items()
            for k, v in lr.online.state_dict().items()}


def _target(agent: DualStreamAgent) -> dict[str, torch.Tensor]:
    return {f"{m}.{k}": v.detach().clone() for m, lr in agent.learners.items()
            for k, v in lr.target.state_dict().items()}


def _same(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("every", [3])
def test_target_sync_within_the_day_copies_the_online_weights_every_n_updates(memory: ReplayMemory,
                                                                              every: int) -> None:
    """`learn.target_sync_every` (issue 11's deviation): while update u + 1 runs, the target holds the online
    weights as they were after update every * floor(u / every) (before the first copy: the day's initial
    weights), and each update's y uses exactly that target."""
    agent = DualStreamAgent(model="mdqn", seed=4, precision="fp32", streams=("depth",))
    day = LearningDay(agent, memory, passes=2, mini_buffer=10, minibatch=5, rng=np.random.default_rng(2),
                      depth_max_mm=4000, prefetch=False, target_sync_every=every)  # with 3: a copy mid-pass
    after = [_online(agent)]  # after[u]: the online weights after u updates
    for out in day.run():
        u = out["update"] - 1  # the update just done ran with the target of that moment
        copied = after[every * (u // every)]
        assert _same(_target(agent), copied), f"update {u + 1}"
        # Its targets, recomputed by hand from that network: r + gamma max_a' Q(s', a') of the rows just used.
        k = u % day.per_pass
        rows = day.rows[k * 5:(k + 1) * 5]
        ref = MDQNStream()
        ref.load_state_dict({n: copied[f"depth.{n}"] for n in ref.state_dict()})
        nxt = memory.batch(rows, ("depth",), parts=("s_next",), depth_max_mm=4000)
        with torch.no_grad():
            want = ref(torch.from_numpy(nxt["s_next_depth"])).q.max(dim=-1).values.numpy()
        np.testing.assert_allclose(day.cache.get("depth", rows), want, rtol=1e-6, atol=1e-7)
        after.append(_online(agent))
    assert day.updates == 4


def test_a_resume_at_a_sync_point_is_bit_identical(memory: ReplayMemory) -> None:
    """Stopped right after an update that a copy follows, saved, restored into a fresh day: the rest of the
    day matches the uninterrupted one bit for bit (the copy is repeated from the restored online weights)."""
    def fresh() -> LearningDay:
        agent = DualStreamAgent(model="mdqn", seed=6, precision="fp32", streams=("gray",))
        return LearningDay(agent, memory, passes=2, mini_buffer=10, minibatch=5, rng=np.random.default_rng(8),
                           depth_max_mm=4000, prefetch=False, target_sync_every=2)

    whole = fresh()
    losses = [out["gray"]["td_loss"] for out in whole.run()]
    for stop in (2,):  # update 2 is followed by a copy
        first = fresh()
        run = first.run()
        head = [next(run)["gray"]["td_loss"] for _ in range(stop)]
        run.close()
        saved = {k: v.clone() for k, v in first.state().items()}
        second = fresh()
        second.load_state(saved)
        tail = [out["gray"]["td_loss"] for out in second.run()]
        assert head + tail == losses
        assert _same(second.agent.state(), whole.agent.state())


def test_target_sync_every_is_validated_and_leaves_the_papers_fingerprint(tmp_path) -> None:
    from mdarqn_cli.config import ConfigError, resolve
    from mdarqn_cli.protocol.stages.learn import config_slice

    assert "target_sync_every" not in config_slice(resolve(None), 1)["learn"]  # campaigns before the key
    assert config_slice(resolve(None, overrides=["learn.target_sync_every=40"]), 1)["learn"]["target_sync_every"] == 40
    with pytest.raises(ConfigError, match="learn.target_sync_every"):
        resolve(None, overrides=["learn.target_sync_every=-1"])
    with pytest.raises(ValueError):
        LearningDay(DualStreamAgent(model="mdqn", seed=1), None, passes=1, mini_buffer=2, minibatch=1,
                    rng=np.random.default_rng(0), depth_max_mm=4000, target_sync_every=-1)
